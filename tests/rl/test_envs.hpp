// Test support: small environments that satisfy (or deliberately break) the Environment concept.
#pragma once
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <stdexcept>

import sac.rl;

namespace sac::test {

/// One-step episodes: observation s ~ U(-1, 1)^2, reward -(a - target(s))^2 with target(s) =
/// 0.5 sin(2 s0) + 0.3 s1, terminated after every step. The optimum reward is 0.
struct TargetBandit {
  static constexpr int observation_size = 2;
  static constexpr int action_size = 1;
  using ObservationType = rl::Observation<2>;
  using ActionType = rl::Action<1>;

  ObservationType reset(std::uint64_t seed) {
    rng = Rng(seed);
    return draw();
  }
  Expected<rl::Step<2>> step(const ActionType& a) {
    const double target = 0.5 * std::sin(2.0 * s[0]) + 0.3 * s[1];
    const double err = double(a[0]) - target;
    rl::Step<2> out{draw(), -err * err, true, false};
    return out;
  }
  [[nodiscard]] ActionType action_low() const { return ActionType::Constant(-1.0f); }
  [[nodiscard]] ActionType action_high() const { return ActionType::Constant(1.0f); }

  ObservationType draw() {
    s = ObservationType(rng.uniform(-1.0f, 1.0f), rng.uniform(-1.0f, 1.0f));
    return s;
  }
  Rng rng{0};
  ObservationType s = ObservationType::Zero();
};

/// A task that never ends an episode (no TimeLimit): observation (t / 100, 0), reward -a^2.
struct Endless {
  static constexpr int observation_size = 2;
  static constexpr int action_size = 1;
  using ObservationType = rl::Observation<2>;
  using ActionType = rl::Action<1>;

  ObservationType reset(std::uint64_t) {
    t = 0;
    return ObservationType::Zero();
  }
  Expected<rl::Step<2>> step(const ActionType& a) {
    ++t;
    rl::Step<2> out{ObservationType(float(t % 100) / 100.0f, 0.0f), -double(a[0]) * double(a[0]), false, false};
    return out;
  }
  [[nodiscard]] ActionType action_low() const { return ActionType::Constant(-1.0f); }
  [[nodiscard]] ActionType action_high() const { return ActionType::Constant(1.0f); }
  long long t = 0;
};

/// `Base` with the action bounds `low` and `high` (Base's by default), for the loops' check of them.
template <class Base>
struct Rebounded : Base {
  typename Base::ActionType low = Base{}.action_low(), high = Base{}.action_high();
  [[nodiscard]] typename Base::ActionType action_low() const { return low; }
  [[nodiscard]] typename Base::ActionType action_high() const { return high; }
};

/// What Faulty breaks.
enum class Fault { none, observation, reward, reset, exception };

/// `Base` with one fault, for the loops' checks of what a task returns: the step() call numbered
/// `at` (from 0, counted across episodes) returns `value` as its last observation entry
/// (Fault::observation) or as its reward (Fault::reward); with Fault::reset, the first reset after
/// that step returns it as observation[0], once; with Fault::exception, that step() call throws
/// std::runtime_error (a task whose own code fails).
template <class Base>
struct Faulty : Base {
  Fault fault = Fault::none;
  long long at = 0;
  double value = 0;
  long long calls = 0;
  bool fired = false;

  typename Base::ObservationType reset(std::uint64_t seed) {
    typename Base::ObservationType o = Base::reset(seed);
    if (fault == Fault::reset && calls == at + 1 && !fired) {
      fired = true;
      o[0] = float(value);
    }
    return o;
  }
  Expected<rl::Step<Base::observation_size>> step(const typename Base::ActionType& a) {
    if (fault == Fault::exception && calls == at) {
      ++calls;
      throw std::runtime_error("the task failed");
    }
    Expected<rl::Step<Base::observation_size>> s = Base::step(a);
    if (s && calls == at) {
      if (fault == Fault::observation) s->observation[Base::observation_size - 1] = float(value);
      if (fault == Fault::reward) s->reward = value;
    }
    ++calls;
    return s;
  }
};

}  // namespace sac::test
