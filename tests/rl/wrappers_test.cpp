#include <Eigen/Core>
#include <doctest/doctest.h>

#include <limits>
#include <string>

#include "test_envs.hpp"

import sac.rl;

namespace wrappers_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
// Echoes the action it was given as its observation; reward 0, or NaN when the action is 0.5.
struct Echo {
  static constexpr int observation_size = 2;
  static constexpr int action_size = 2;
  using ObservationType = sac::rl::Observation<2>;
  using ActionType = sac::rl::Action<2>;
  ObservationType reset(std::uint64_t) { return ObservationType::Zero(); }
  sac::Expected<sac::rl::Step<2>> step(const ActionType& a) {
    const double r = a[0] == 0.5f ? std::numeric_limits<double>::quiet_NaN() : 0.0;
    return sac::rl::Step<2>{a, r, false, false};
  }
  ActionType action_low() const { return ActionType(-2.0f, 0.0f); }
  ActionType action_high() const { return ActionType(2.0f, 10.0f); }
};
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
}

}  // namespace wrappers_test
