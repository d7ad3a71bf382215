// Positive and negative static_asserts for the Environment concept: this file compiles only if
// every assertion holds (the doctest case keeps it in the suite).
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cstdint>

#include "test_envs.hpp"

import sac.rl;

namespace environment_static_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::rl::Action;
using sac::rl::Observation;
using sac::rl::Step;

struct NoReset {
  static constexpr int observation_size = 2;
  static constexpr int action_size = 1;
  using ObservationType = Observation<2>;
  using ActionType = Action<1>;
  sac::Expected<Step<2>> step(const ActionType&);
  ActionType action_low() const;
  ActionType action_high() const;
};

struct WrongActionType {  // action_size says 2, ActionType holds 1
  static constexpr int observation_size = 2;
  static constexpr int action_size = 2;
  using ObservationType = Observation<2>;
  using ActionType = Action<1>;
  ObservationType reset(std::uint64_t);
  sac::Expected<Step<2>> step(const ActionType&);
  ActionType action_low() const;
  ActionType action_high() const;
};

struct StepWithoutExpected {  // step returns a bare Step: errors would be lost
  static constexpr int observation_size = 2;
  static constexpr int action_size = 1;
  using ObservationType = Observation<2>;
  using ActionType = Action<1>;
  ObservationType reset(std::uint64_t);
  Step<2> step(const ActionType&);
  ActionType action_low() const;
  ActionType action_high() const;
};

struct RuntimeSizes {  // sizes must be compile-time ints
  int observation_size = 2;
  int action_size = 1;
  using ObservationType = Observation<2>;
  using ActionType = Action<1>;
  ObservationType reset(std::uint64_t);
  sac::Expected<Step<2>> step(const ActionType&);
  ActionType action_low() const;
  ActionType action_high() const;
};

using Bandit = sac::test::TargetBandit;
static_assert(sac::rl::Environment<Bandit>);
static_assert(sac::rl::Environment<sac::rl::TimeLimit<Bandit>>);
static_assert(sac::rl::Environment<sac::rl::RescaleAction<Bandit>>);
static_assert(sac::rl::Environment<sac::rl::FiniteGuard<sac::rl::TimeLimit<Bandit>>>);
static_assert(!sac::rl::Environment<NoReset>);
static_assert(!sac::rl::Environment<WrongActionType>);
static_assert(!sac::rl::Environment<StepWithoutExpected>);
static_assert(!sac::rl::Environment<RuntimeSizes>);
static_assert(!sac::rl::Environment<int>);
static_assert(sac::rl::EnvironmentOfSize<Bandit, 2, 1>);
static_assert(!sac::rl::EnvironmentOfSize<Bandit, 3, 1>);
static_assert(!sac::rl::EnvironmentOfSize<Bandit, 2, 2>);
}  // namespace

TEST_CASE("the Environment concept's static assertions hold (checked at compile time)") { CHECK(true); }

}  // namespace environment_static_test
