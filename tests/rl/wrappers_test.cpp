#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <optional>
#include <string>

#include "test_envs.hpp"

import sac.rl;

namespace wrappers_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
// Echoes the action it was given as its observation; reward 0, or NaN when action[0] is 0.5, 1e39
// (beyond float) when it is 0.25 and 3e38 when it is 0.125.
struct Echo {
  static constexpr int observation_size = 2;
  static constexpr int action_size = 2;
  using ObservationType = sac::rl::Observation<2>;
  using ActionType = sac::rl::Action<2>;
  ObservationType reset(std::uint64_t) { return ObservationType::Zero(); }
  sac::Expected<sac::rl::Step<2>> step(const ActionType& a) {
    const double r = a[0] == 0.5f ? std::numeric_limits<double>::quiet_NaN() : a[0] == 0.25f ? 1e39 : a[0] == 0.125f ? 3e38 : 0.0;
    return sac::rl::Step<2>{a, r, false, false};
  }
  ActionType action_low() const { return ActionType(-2.0f, 0.0f); }
  ActionType action_high() const { return ActionType(2.0f, 10.0f); }
};
// What a check named, or "(nothing)".
std::string named(const std::optional<std::string>& what) { return what.value_or("(nothing)"); }
}  // namespace

TEST_CASE("TimeLimit truncates on the max_steps-th step and resets its count") {
  sac::rl::TimeLimit<Echo> env(Echo{}, 3);
  (void)env.reset(0);
  const Echo::ActionType a = Echo::ActionType::Zero();
  CHECK_FALSE(env.step(a)->truncated);
  CHECK_FALSE(env.step(a)->truncated);
  const auto third = env.step(a);
  CHECK(third->truncated);
  CHECK_FALSE(third->terminated);
  (void)env.reset(1);
  CHECK_FALSE(env.step(a)->truncated);
}

TEST_CASE("RescaleAction maps [-1, 1] onto asymmetric bounds and back") {
  sac::rl::RescaleAction<Echo> env(Echo{});
  CHECK(env.action_low() == Echo::ActionType(-1.0f, -1.0f));
  const auto lo = env.step(Echo::ActionType(-1.0f, -1.0f));
  CHECK(lo->observation == Echo::ActionType(-2.0f, 0.0f));
  const auto hi = env.step(Echo::ActionType(1.0f, 1.0f));
  CHECK(hi->observation == Echo::ActionType(2.0f, 10.0f));
  const auto mid = env.step(Echo::ActionType(0.0f, 0.5f));
  CHECK(mid->observation[0] == 0.0f);
  CHECK(mid->observation[1] == 7.5f);
  const Echo::ActionType back = sac::rl::unscale_action<2>(mid->observation, Echo{}.action_low(), Echo{}.action_high());
  CHECK(back[0] == 0.0f);
  CHECK(back[1] == 0.5f);
}

TEST_CASE("unusable_action_bounds names the first dimension whose bounds cannot be rescaled to, and takes every usable box") {
  using A2 = sac::rl::Action<2>;
  constexpr float inf = std::numeric_limits<float>::infinity(), big = std::numeric_limits<float>::max();
  CHECK_FALSE(sac::rl::unusable_action_bounds<2>(A2(-1.0f, -2.0f), A2(1.0f, 10.0f)).has_value());
  CHECK_FALSE(sac::rl::unusable_action_bounds<2>(A2(-1e38f, 0.0f), A2(1e38f, 1e-30f)).has_value());
  const std::string rule = ": each bound must be finite, with low < high and high - low finite";
  CHECK(named(sac::rl::unusable_action_bounds<2>(A2(-1.0f, -inf), A2(1.0f, inf))) ==
        "action_low[1] = -inf, action_high[1] = inf" + rule + " (the policy's actions in [-1, 1] are rescaled to them)");
  CHECK(named(sac::rl::unusable_action_bounds<2>(A2(1.0f, 0.0f), A2(-1.0f, 1.0f))).rfind("action_low[0] = 1, action_high[0] = -1" + rule, 0) == 0);
  CHECK(named(sac::rl::unusable_action_bounds<2>(A2(0.0f, 2.0f), A2(1.0f, 2.0f))).rfind("action_low[1] = 2, action_high[1] = 2", 0) == 0);
  CHECK(named(sac::rl::unusable_action_bounds<2>(A2(std::nanf(""), 0.0f), A2(1.0f, 1.0f))).rfind("action_low[0] = nan", 0) == 0);
  // Finite bounds whose span overflows float: every rescaled action was Inf or NaN.
  CHECK(named(sac::rl::unusable_action_bounds<2>(A2(-big, 0.0f), A2(big, 1.0f))).rfind("action_low[0] = -3.40282e+38", 0) == 0);
}

TEST_CASE("FiniteGuard turns NaN/Inf into an error naming the step and the field") {
  sac::rl::FiniteGuard<Echo> env(Echo{});
  (void)env.reset(0);
  CHECK(env.step(Echo::ActionType(0.0f, 1.0f)).has_value());
  const auto bad_obs = env.step(Echo::ActionType(0.0f, std::numeric_limits<float>::infinity()));
  REQUIRE_FALSE(bad_obs.has_value());
  CHECK(bad_obs.error().code == sac::ErrorCode::non_finite);
  CHECK(bad_obs.error().detail == "step 1: action[1] is Inf");
  const auto bad_reward = env.step(Echo::ActionType(0.5f, 0.0f));
  REQUIRE_FALSE(bad_reward.has_value());
  CHECK(bad_reward.error().detail == "step 2: reward is NaN");
  const auto huge_reward = env.step(Echo::ActionType(0.25f, 0.0f));
  REQUIRE_FALSE(huge_reward.has_value());
  CHECK(huge_reward.error().detail == "step 3: reward 1e+39 is beyond float's range");
  const auto large_reward = env.step(Echo::ActionType(0.125f, 0.0f));
  REQUIRE(large_reward.has_value());
  CHECK(large_reward->reward == 3e38);
}

TEST_CASE("the loops' checks name the first field that cannot be learnt from, and nothing else") {
  using sac::rl::non_finite_entry;
  using sac::rl::unlearnable_reward;
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  CHECK_FALSE(non_finite_entry<3>(Eigen::Vector3f(1, -2, 3e38f), "observation").has_value());
  CHECK(named(non_finite_entry<3>(Eigen::Vector3f(1, inf, nan), "observation")) == "observation[1] is Inf");
  CHECK(named(non_finite_entry<3>(Eigen::Vector3f(nan, inf, 0), "action")) == "action[0] is NaN");
  CHECK_FALSE(sac::rl::non_finite_value({{"critic_loss", 1.0}, {"alpha", 0.0}}).has_value());
  CHECK(named(sac::rl::non_finite_value({{"critic_loss", 1.0}, {"alpha", double(inf)}, {"mean_q", double(nan)}})) == "alpha is Inf");
  CHECK_FALSE(unlearnable_reward(-3.4e38).has_value());
  CHECK_FALSE(unlearnable_reward(0.0).has_value());
  CHECK(named(unlearnable_reward(-3.5e38)) == "reward -3.5e+38 is beyond float's range");
  CHECK(named(unlearnable_reward(-std::numeric_limits<double>::infinity())) == "reward is Inf");
  CHECK(named(unlearnable_reward(std::numeric_limits<double>::quiet_NaN())) == "reward is NaN");
  sac::rl::Step<2> s{Eigen::Vector2f(0, nan), nan, false, false};
  CHECK(named(sac::rl::unlearnable_step<2>(s)) == "the task's observation[1] is NaN");  // the observation first
  s.observation[1] = 0;
  CHECK(named(sac::rl::unlearnable_step<2>(s)) == "the task's reward is NaN");
  s.reward = 1;
  CHECK_FALSE(sac::rl::unlearnable_step<2>(s).has_value());
}

}  // namespace wrappers_test
