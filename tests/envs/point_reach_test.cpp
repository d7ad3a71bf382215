#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "../support/contract_throw.hpp"
#include "../support/invalid_options.hpp"
#include "../support/saved_state.hpp"

import sac.envs;

TEST_CASE("PointReach: pos += 0.1 a, reward -distance, terminated within 0.05 of (0.5, 0.5)") {
  sac::envs::PointReach env;
  sac::rl::Observation<4> o = env.reset(1);
  CHECK(o[2] == 0.5f);
  CHECK(o[3] == 0.5f);
  CHECK(std::abs(o[0]) <= 1.0f);
  bool reached = false;
  int steps = 0;
  while (!reached && steps < 100) {
    // Head straight for the target at full speed.
    const float ax = std::clamp((0.5f - o[0]) / 0.1f, -1.0f, 1.0f);
    const float ay = std::clamp((0.5f - o[1]) / 0.1f, -1.0f, 1.0f);
    const auto s = env.step(sac::rl::Action<2>(ax, ay)).value();
    CHECK(s.observation[0] == doctest::Approx(o[0] + 0.1f * ax).epsilon(1e-6));
    const double d = std::hypot(double(s.observation[0]) - 0.5, double(s.observation[1]) - 0.5);
    CHECK(s.reward == doctest::Approx(-d).epsilon(1e-6));
    CHECK(s.terminated == (d < 0.05));
    reached = s.terminated;
    o = s.observation;
    ++steps;
  }
  CHECK(reached);
  CHECK(steps <= 16);  // at most sqrt(2) * 1.5 / 0.1 steps away, rounded up
}

TEST_CASE("PointReach clips the action and the position, and truncates at the time limit") {
  sac::envs::PointReach env({.max_episode_steps = 30});
  const sac::rl::Observation<4> o = env.reset(2);
  sac::rl::Step<4> s;
  for (int t = 0; t < 5; ++t) s = env.step(sac::rl::Action<2>(-7.0f, 0.0f)).value();  // -7 clips to -1
  CHECK(s.observation[0] == doctest::Approx(std::max(o[0] - 0.5f, -1.0f)).epsilon(1e-6));
  for (int t = 5; t < 30; ++t) s = env.step(sac::rl::Action<2>(-1.0f, 0.0f)).value();
  CHECK(s.observation[0] == -1.0f);  // the position stays in [-1, 1]
  CHECK(s.truncated);
  CHECK_FALSE(s.terminated);
}

TEST_CASE("PointReach's saved state loads back exactly; a step count that is not whole or past the limit is refused") {
  sac::envs::PointReach a;
  (void)a.reset(5);
  for (int i = 0; i < 7; ++i) (void)a.step(sac::rl::Action<2>(0.3f, -0.2f));
  sac::envs::PointReach b;
  (void)b.reset(9);
  sac::test::check_saved_state(b, a.save_state(), 2, sac::rl::Action<2>(-0.5f, 0.5f), {1e300, -1.0, 0.5, 101.0});
}

TEST_CASE("PointReachDef: each invalid setting is refused by validate() and create(), naming it; the constructor checks it") {
  using Def = sac::envs::PointReachDef;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  sac::test::check_invalid_options<Def>({{"target_x", [&](Def& d) { d.target_x = nan; }},
                                         {"target_y", [&](Def& d) { d.target_y = inf; }},
                                         {"step_scale", [](Def& d) { d.step_scale = 0; }},
                                         {"success_radius", [](Def& d) { d.success_radius = -0.05; }},
                                         {"max_episode_steps", [](Def& d) { d.max_episode_steps = -1; }}},
                                        [](const Def& d) { return sac::envs::PointReach::create(d); });
  sac::test::ThrowOnContract throwing;
  Def bad;
  bad.step_scale = nan;
  CHECK_THROWS_AS(sac::envs::PointReach{bad}, sac::test::ContractBroken);
}
