// Environment wrappers: a time limit, action rescaling from the policy's [-1, 1] to the task's
// bounds, and a guard that turns NaN/Inf from an environment into an Error value; the checks the
// guard and the training loops make of what crosses them.
module;
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <initializer_list>
#include <optional>
#include <string>
#include <utility>

export module sac.rl:wrappers;

import sac.core;
import sac.nn;
import :environment;

export namespace sac::rl {

/// Names the first NaN or Inf entry of `values` as "<what>[j] is NaN" (or Inf); nullopt when all
/// are finite (and then allocates nothing).
template <int N>
[[nodiscard]] std::optional<std::string> non_finite_entry(const nn::Vector<N, float>& values, const char* what) {
  for (int j = 0; j < N; ++j) {
    if (!std::isfinite(values[j])) {
      return std::string(what) + "[" + std::to_string(j) + "] is " + (std::isnan(values[j]) ? "NaN" : "Inf");
    }
  }
  return std::nullopt;
}

/// A name and the value it names, for non_finite_value.
using NamedValue = std::pair<const char*, double>;

/// Names the first NaN or Inf of `values` as "<name> is NaN" (or Inf); nullopt when all are
/// finite. The loops check a reward and an update's measures (losses, alpha, ...) with it.
[[nodiscard]] inline std::optional<std::string> non_finite_value(std::initializer_list<NamedValue> values) {
  for (const auto& [name, value] : values) {
    if (!std::isfinite(value)) return std::string(name) + " is " + (std::isnan(value) ? "NaN" : "Inf");
  }
  return std::nullopt;
}

/// Names a reward no loop can learn from: NaN, Inf, or a magnitude beyond float's range (the
/// replay buffer and the rollouts store rewards as float, where it would be Inf); nullopt otherwise.
[[nodiscard]] inline std::optional<std::string> unlearnable_reward(double reward) {
  if (std::optional<std::string> bad = non_finite_value({{"reward", reward}})) return bad;
  if (!nn::finite_in_float32(reward)) {
    char text[80];
    std::snprintf(text, sizeof text, "reward %.6g is beyond float's range", reward);
    return std::string(text);
  }
  return std::nullopt;
}

/// Names what in a task's step output no loop can learn from (a NaN or Inf observation entry,
/// then an unlearnable_reward) as "the task's <field> is ..."; nullopt when it is all usable.
template <int S>
[[nodiscard]] std::optional<std::string> unlearnable_step(const Step<S>& step) {
  std::optional<std::string> bad = non_finite_entry<S>(step.observation, "observation");
  if (!bad) bad = unlearnable_reward(step.reward);
  if (bad) return "the task's " + *bad;
  return std::nullopt;
}

/// Ends episodes after `max_steps` steps with truncated = true (Gymnasium's TimeLimit).
template <Environment E>
class TimeLimit {
 public:
  static constexpr int observation_size = E::observation_size;  ///< as the wrapped task
  static constexpr int action_size = E::action_size;            ///< as the wrapped task
  using ObservationType = typename E::ObservationType;         ///< as the wrapped task
  using ActionType = typename E::ActionType;                   ///< as the wrapped task

  /// Wraps `env`; precondition max_steps >= 1.
  TimeLimit(E env, int max_steps) : env_(std::move(env)), max_steps_(max_steps) {
    expects(max_steps >= 1, "TimeLimit: max_steps must be at least 1");
  }
  /// Resets the task and the step counter.
  ObservationType reset(std::uint64_t seed) {
    elapsed_ = 0;
    return env_.reset(seed);
  }
  /// Steps the task; truncated is set on the max_steps-th step.
  Expected<Step<observation_size>> step(const ActionType& action) {
    Expected<Step<observation_size>> s = env_.step(action);
    if (s && ++elapsed_ >= max_steps_) s->truncated = true;
    return s;
  }
  /// As the wrapped task.
  [[nodiscard]] ActionType action_low() const { return env_.action_low(); }
  /// As the wrapped task.
  [[nodiscard]] ActionType action_high() const { return env_.action_high(); }
  /// The wrapped task.
  [[nodiscard]] const E& inner() const noexcept { return env_; }

 private:
  E env_;
  int max_steps_;
  int elapsed_ = 0;
};

/// Maps a policy action in [-1, 1] to [low, high] per dimension: low + (a + 1) (high - low) / 2
/// (asymmetric bounds too; Gymnasium's RescaleAction).
template <int A>
[[nodiscard]] Action<A> rescale_action(const Action<A>& a, const Action<A>& low, const Action<A>& high) {
  Action<A> out;
  for (int j = 0; j < A; ++j) out[j] = low[j] + (a[j] + 1.0f) * 0.5f * (high[j] - low[j]);
  return out;
}
/// Why rescale_action cannot map [-1, 1] onto the bounds [low, high] (as "action_low[j] = -inf,
/// action_high[j] = inf: ..."), or nullopt: each bound finite, low < high, and high - low finite
/// in float (Gymnasium's unbounded Box(-inf, inf) rescaled every action to NaN). Allocates
/// nothing when the bounds are usable.
template <int A>
[[nodiscard]] std::optional<std::string> unusable_action_bounds(const Action<A>& low, const Action<A>& high) {
  for (int j = 0; j < A; ++j) {
    if (!(std::isfinite(low[j]) && std::isfinite(high[j]) && low[j] < high[j] && std::isfinite(high[j] - low[j]))) {
      const std::string at = "[" + std::to_string(j) + "] = ";
      auto text = [](float x) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%g", double(x));
        return std::string(buf);
      };
      return "action_low" + at + text(low[j]) + ", action_high" + at + text(high[j]) +
             ": each bound must be finite, with low < high and high - low finite (the policy's actions in [-1, 1] are rescaled to them)";
    }
  }
  return std::nullopt;
}

/// The inverse of rescale_action: maps [low, high] to [-1, 1].
template <int A>
[[nodiscard]] Action<A> unscale_action(const Action<A>& a, const Action<A>& low, const Action<A>& high) {
  Action<A> out;
  for (int j = 0; j < A; ++j) out[j] = 2.0f * (a[j] - low[j]) / (high[j] - low[j]) - 1.0f;
  return out;
}

/// Presents a task with the policy's action space [-1, 1]^A, rescaling each action to the task's bounds.
template <Environment E>
class RescaleAction {
 public:
  static constexpr int observation_size = E::observation_size;  ///< as the wrapped task
  static constexpr int action_size = E::action_size;            ///< as the wrapped task
  using ObservationType = typename E::ObservationType;         ///< as the wrapped task
  using ActionType = typename E::ActionType;                   ///< as the wrapped task

  /// Wraps `env`; precondition: its bounds are usable (unusable_action_bounds).
  explicit RescaleAction(E env) : env_(std::move(env)) {
    expects(!unusable_action_bounds<action_size>(env_.action_low(), env_.action_high()).has_value(),
            "RescaleAction: bounds must be finite, with low < high and high - low finite");
  }
  /// As the wrapped task.
  ObservationType reset(std::uint64_t seed) { return env_.reset(seed); }
  /// Steps the task with the action mapped from [-1, 1] to its bounds.
  Expected<Step<observation_size>> step(const ActionType& action) {
    return env_.step(rescale_action<action_size>(action, env_.action_low(), env_.action_high()));
  }
  /// -1 in every dimension.
  [[nodiscard]] ActionType action_low() const { return ActionType::Constant(-1.0f); }
  /// +1 in every dimension.
  [[nodiscard]] ActionType action_high() const { return ActionType::Constant(1.0f); }
  /// The wrapped task.
  [[nodiscard]] const E& inner() const noexcept { return env_; }

 private:
  E env_;
};

/// Refuses NaN/Inf: a non-finite action, observation or reward (or a reward beyond float's range,
/// unlearnable_reward) becomes an Error naming the step and the field (never silent propagation
/// into the replay buffer). The training loops make the same checks themselves; the guard also
/// checks what goes in, and serves code that steps a task on its own.
template <Environment E>
class FiniteGuard {
 public:
  static constexpr int observation_size = E::observation_size;  ///< as the wrapped task
  static constexpr int action_size = E::action_size;            ///< as the wrapped task
  using ObservationType = typename E::ObservationType;         ///< as the wrapped task
  using ActionType = typename E::ActionType;                   ///< as the wrapped task

  /// Wraps `env`.
  explicit FiniteGuard(E env) : env_(std::move(env)) {}
  /// As the wrapped task (the first observation is not checked: reset cannot fail by the concept).
  ObservationType reset(std::uint64_t seed) {
    step_ = 0;
    return env_.reset(seed);
  }
  /// Steps the task and checks what goes in and comes out.
  Expected<Step<observation_size>> step(const ActionType& action) {
    const long long index = step_++;
    if (std::optional<std::string> bad = non_finite_entry<action_size>(action, "action")) return refuse(index, *bad);
    Expected<Step<observation_size>> s = env_.step(action);
    if (!s) return s;
    if (std::optional<std::string> bad = non_finite_entry<observation_size>(s->observation, "observation")) return refuse(index, *bad);
    if (std::optional<std::string> bad = unlearnable_reward(s->reward)) return refuse(index, *bad);
    return s;
  }
  /// As the wrapped task.
  [[nodiscard]] ActionType action_low() const { return env_.action_low(); }
  /// As the wrapped task.
  [[nodiscard]] ActionType action_high() const { return env_.action_high(); }
  /// The wrapped task.
  [[nodiscard]] const E& inner() const noexcept { return env_; }

 private:
  static Unexpected<Error> refuse(long long step, const std::string& what) {
    return fail(ErrorCode::non_finite, "step " + std::to_string(step) + ": " + what);
  }
  E env_;
  long long step_ = 0;
};

}  // namespace sac::rl
