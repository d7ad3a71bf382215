#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <type_traits>

#include "../support/contract_throw.hpp"
#include "../support/invalid_options.hpp"

import sac.envs.box2d;

static_assert(sac::rl::Environment<sac::envs::Box2dPendulum>);
static_assert(sac::rl::Environment<sac::envs::Box2dReacher>);
static_assert(!std::is_copy_constructible_v<sac::envs::Box2dWorld>, "a b2World must not be copied");
static_assert(std::is_nothrow_move_constructible_v<sac::envs::Box2dWorld>);

TEST_CASE("Box2dPendulum follows the analytic pendulum closely over a short swing") {
  sac::envs::Box2dPendulum box;
  sac::envs::Pendulum analytic;
  (void)box.reset_to(0.3, 0.0);
  (void)analytic.reset_to(0.3, 0.0);
  for (int t = 0; t < 10; ++t) {
    const auto a = box.step(sac::rl::Action<1>(0.5f)).value();
    const auto b = analytic.step(sac::rl::Action<1>(0.5f)).value();
    CHECK(a.reward == doctest::Approx(b.reward).epsilon(0.05));
  }
  CHECK(box.theta() > 0.3);  // it falls away from upright, as the analytic one does
  CHECK(box.theta() == doctest::Approx(analytic.theta()).epsilon(0.05));
  CHECK(box.theta_dot() == doctest::Approx(analytic.theta_dot()).epsilon(0.05));
}

TEST_CASE("Box2dPendulum clamps the speed, truncates at 200 and refuses NaN") {
  sac::envs::Box2dPendulum env;
  (void)env.reset(1);
  sac::rl::Step<3> s;
  for (int t = 0; t < 200; ++t) {
    s = env.step(sac::rl::Action<1>(2.0f)).value();
    REQUIRE(std::abs(s.observation[2]) <= 8.0f);
    REQUIRE_FALSE(s.terminated);
  }
  CHECK(s.truncated);
  CHECK_FALSE(env.step(sac::rl::Action<1>(std::numeric_limits<float>::quiet_NaN())).has_value());
}

TEST_CASE("Box2dReacher: observation layout, torque moves the arm, 50-step episodes") {
  sac::envs::Box2dReacher env;
  const auto o = env.reset(3);
  CHECK(o[0] * o[0] + o[2] * o[2] == doctest::Approx(1.0f));  // cos^2 q1 + sin^2 q1
  CHECK(std::hypot(o[4], o[5]) < 0.2f);                         // the target lies in the disc
  const double d0 = env.distance();
  CHECK(std::hypot(o[8], o[9]) == doctest::Approx(d0).epsilon(1e-5));
  sac::rl::Step<10> s;
  for (int t = 0; t < 50; ++t) s = env.step(sac::rl::Action<2>(1.0f, 0.0f)).value();
  CHECK(s.truncated);
  CHECK(s.observation[6] > 0.0f);  // the shoulder turns under a positive torque
  CHECK(s.reward < -1.0 + 1e-9);   // the control cost |a|^2 = 1 is charged
}

TEST_CASE("Box2dPendulumDef: each invalid setting is refused by validate() and create(), naming it; the constructor checks it") {
  using Def = sac::envs::Box2dPendulumDef;
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  sac::test::check_invalid_options<Def>({{"length", [](Def& d) { d.length = 0; }},
                                         {"width", [](Def& d) { d.width = -0.05f; }},
                                         {"mass", [&](Def& d) { d.mass = nan; }},
                                         {"gravity", [&](Def& d) { d.gravity = inf; }},
                                         {"max_speed", [](Def& d) { d.max_speed = 0; }},
                                         {"max_torque", [&](Def& d) { d.max_torque = -inf; }},
                                         {"dt", [](Def& d) { d.dt = 0; }},
                                         {"velocity_iterations", [](Def& d) { d.velocity_iterations = 0; }},
                                         {"position_iterations", [](Def& d) { d.position_iterations = -1; }},
                                         {"max_episode_steps", [](Def& d) { d.max_episode_steps = 0; }}},
                                        [](const Def& d) { return sac::envs::Box2dPendulum::create(d); });
  auto made = sac::envs::Box2dPendulum::create();
  REQUIRE(made.has_value());
  const sac::rl::Observation<3> o = made->reset_to(0.0, 1.0);
  CHECK(o[0] == 1.0f);  // upright
  CHECK(made->step(sac::rl::Action<1>(0.0f)).has_value());  // the moved task steps its own world
  sac::test::ThrowOnContract throwing;
  Def bad;
  bad.width = 0;  // a box of no area: Box2D gave the pole no inertia
  CHECK_THROWS_AS(sac::envs::Box2dPendulum{bad}, sac::test::ContractBroken);
  sac::envs::Box2dPendulum env;
  CHECK_THROWS_AS((void)env.reset_to(std::nan(""), 0.0), sac::test::ContractBroken);
}

TEST_CASE("Box2dReacherDef: each invalid setting is refused by validate() and create(), naming it; the constructor checks it") {
  using Def = sac::envs::Box2dReacherDef;
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  sac::test::check_invalid_options<Def>({{"link1", [](Def& d) { d.link1 = 0; }},
                                         {"link2", [&](Def& d) { d.link2 = nan; }},
                                         {"width", [](Def& d) { d.width = -0.02f; }},
                                         {"density", [](Def& d) { d.density = 0; }},
                                         {"torque_scale", [&](Def& d) { d.torque_scale = inf; }},
                                         {"angular_damping", [](Def& d) { d.angular_damping = -1; }},
                                         {"dt", [&](Def& d) { d.dt = nan; }},
                                         {"substeps", [](Def& d) { d.substeps = 0; }},
                                         {"target_radius", [](Def& d) { d.target_radius = 0; }},
                                         {"max_episode_steps", [](Def& d) { d.max_episode_steps = 0; }}},
                                        [](const Def& d) { return sac::envs::Box2dReacher::create(d); });
  Def undamped;
  undamped.angular_damping = 0;  // valid: a frictionless arm
  auto made = sac::envs::Box2dReacher::create(undamped);
  REQUIRE(made.has_value());
  (void)made->reset(3);
  CHECK(made->step(sac::rl::Action<2>(1.0f, -1.0f)).has_value());
  sac::test::ThrowOnContract throwing;
  Def bad;
  bad.target_radius = 0;  // reset drew targets until one fell inside a disc of radius 0: forever
  CHECK_THROWS_AS(sac::envs::Box2dReacher{bad}, sac::test::ContractBroken);
}
