#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "../support/contract_throw.hpp"
#include "../support/invalid_options.hpp"
#include "../support/saved_state.hpp"

import sac.envs;

// Reference numbers computed by hand from Gymnasium's equations (double precision):
//   newthdot = thdot + (3 g / (2 l) sin th + 3 / (m l^2) u) dt, clipped to [-8, 8]
//   newth = th + newthdot dt;  reward = -(angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2)
TEST_CASE("Pendulum steps by Gymnasium's equations") {
  sac::envs::Pendulum env;
  (void)env.reset_to(1.0, 0.5);
  // 0.5 + (15 sin 1 + 3 * 1.5) * 0.05 = 1.3561032386059226; th = 1 + 1.356... * 0.05
  const auto s = env.step(sac::rl::Action<1>(1.5f)).value();
  CHECK(env.theta_dot() == 1.3561032386059226);
  CHECK(env.theta() == 1.0678051619302962);
  CHECK(s.reward == -1.02725);  // -(1 + 0.1 * 0.25 + 0.001 * 2.25)
  CHECK(s.observation[0] == float(std::cos(1.0678051619302962)));
  CHECK(s.observation[1] == float(std::sin(1.0678051619302962)));
  CHECK(s.observation[2] == float(1.3561032386059226));
  CHECK_FALSE(s.terminated);
  CHECK_FALSE(s.truncated);
}

TEST_CASE("Pendulum clips the torque to [-2, 2] and the speed to [-8, 8]") {
  sac::envs::Pendulum env;
  (void)env.reset_to(3.0, 7.9);
  // u = 3 clips to 2: 7.9 + (15 sin 3 + 6) * 0.05 = 8.3058... clips to 8; th = 3 + 8 * 0.05
  const auto s = env.step(sac::rl::Action<1>(3.0f)).value();
  CHECK(env.last_torque() == 2.0);
  CHECK(env.theta_dot() == 8.0);
  CHECK(env.theta() == 3.4);
  // angle_normalize(3) = 3: -(9 + 0.1 * 62.41 + 0.001 * 4)
  CHECK(s.reward == doctest::Approx(-15.245).epsilon(1e-15));
}

TEST_CASE("angle_normalize follows numpy's floored modulo") {
  CHECK(sac::envs::angle_normalize(-4.0) == 2.2831853071795862);
  CHECK(sac::envs::angle_normalize(0.5) == doctest::Approx(0.5).epsilon(1e-15));
  CHECK(sac::envs::angle_normalize(3 * std::numbers::pi) == doctest::Approx(-std::numbers::pi));
}

TEST_CASE("Pendulum truncates at step 200 and never terminates") {
  sac::envs::Pendulum env;
  (void)env.reset(3);
  for (int t = 1; t <= 200; ++t) {
    const auto s = env.step(sac::rl::Action<1>(0.3f)).value();
    REQUIRE_FALSE(s.terminated);
    REQUIRE(s.truncated == (t == 200));
  }
}

TEST_CASE("Pendulum reset draws th in [-pi, pi) and thdot in [-1, 1) from the seed") {
  sac::envs::Pendulum a, b;
  double lo = 10, hi = -10;
  for (std::uint64_t seed = 0; seed < 500; ++seed) {
    (void)a.reset(seed);
    REQUIRE(a.theta() >= -std::numbers::pi);
    REQUIRE(a.theta() < std::numbers::pi);
    REQUIRE(std::abs(a.theta_dot()) <= 1.0);
    lo = std::min(lo, a.theta());
    hi = std::max(hi, a.theta());
  }
  CHECK(lo < -3.0);
  CHECK(hi > 3.0);
  (void)a.reset(7);
  (void)b.reset(7);
  CHECK(a.theta() == b.theta());
  (void)b.reset(8);
  CHECK(a.theta() != b.theta());
}

TEST_CASE("a NaN or Inf torque is an error, and the state is unchanged") {
  sac::envs::Pendulum env;
  (void)env.reset_to(0.2, 0.1);
  const auto bad = env.step(sac::rl::Action<1>(std::numeric_limits<float>::quiet_NaN()));
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().code == sac::ErrorCode::non_finite);
  CHECK_FALSE(env.step(sac::rl::Action<1>(std::numeric_limits<float>::infinity())).has_value());
  CHECK(env.theta() == 0.2);
}

TEST_CASE("Pendulum's saved state loads back exactly; a step count that is not whole or past the limit is refused") {
  sac::envs::Pendulum a;
  (void)a.reset(5);
  for (int i = 0; i < 37; ++i) (void)a.step(sac::rl::Action<1>(0.3f));
  sac::envs::Pendulum b;
  (void)b.reset(9);
  sac::test::check_saved_state(b, a.save_state(), 3, sac::rl::Action<1>(-1.0f), {1e300, -1.0, 2.5, 201.0});
  CHECK(b.load_state(a.save_state()).has_value());  // and from there both take the same step
  CHECK(b.step(sac::rl::Action<1>(-1.0f))->observation == a.step(sac::rl::Action<1>(-1.0f))->observation);
}

TEST_CASE("PendulumDef: each invalid constant is refused by validate() and create(), naming it; the constructor checks it") {
  using Def = sac::envs::PendulumDef;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  sac::test::check_invalid_options<Def>({{"max_speed", [](Def& d) { d.max_speed = 0; }},
                                         {"max_torque", [&](Def& d) { d.max_torque = -2; }},
                                         {"dt", [&](Def& d) { d.dt = nan; }},
                                         {"g", [&](Def& d) { d.g = inf; }},
                                         {"m", [](Def& d) { d.m = 0; }},
                                         {"l", [&](Def& d) { d.l = -inf; }},
                                         {"max_episode_steps", [](Def& d) { d.max_episode_steps = 0; }}},
                                        [](const Def& d) { return sac::envs::Pendulum::create(d); });
  Def zero_g;
  zero_g.g = 0;  // a pendulum in free fall, or on a table: valid
  CHECK(sac::envs::Pendulum::create(zero_g).has_value());
  sac::test::ThrowOnContract throwing;
  Def bad;
  bad.m = 0;  // 3 / (m l^2) was Inf: the state went NaN at the first step with u = 0
  CHECK_THROWS_AS(sac::envs::Pendulum{bad}, sac::test::ContractBroken);
  sac::envs::Pendulum env;
  CHECK_THROWS_AS((void)env.reset_to(nan, 0.0), sac::test::ContractBroken);
  CHECK_THROWS_AS((void)env.reset_to(0.0, inf), sac::test::ContractBroken);
}
