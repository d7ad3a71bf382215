// Environment wrappers: a time limit, action rescaling from the policy's [-1, 1] to the task's
// bounds, and a guard that turns NaN/Inf from an environment into an Error value.
module;
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>

export module sac.rl:wrappers;

import sac.core;
import sac.nn;
import :environment;

export namespace sac::rl {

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

  /// Wraps `env`; precondition: every bound is finite with low < high.
  explicit RescaleAction(E env) : env_(std::move(env)) {
    const ActionType lo = env_.action_low(), hi = env_.action_high();
    for (int j = 0; j < action_size; ++j) {
      expects(std::isfinite(lo[j]) && std::isfinite(hi[j]) && lo[j] < hi[j], "RescaleAction: bounds must be finite, low < high");
    }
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

/// Refuses NaN/Inf: a non-finite action, observation or reward becomes an Error naming the step
/// and the field (never silent propagation into the replay buffer).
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
    for (int j = 0; j < action_size; ++j) {
      if (!std::isfinite(action[j])) return bad(index, "action[" + std::to_string(j) + "]", action[j]);
    }
    Expected<Step<observation_size>> s = env_.step(action);
    if (!s) return s;
    for (int j = 0; j < observation_size; ++j) {
      if (!std::isfinite(s->observation[j])) return bad(index, "observation[" + std::to_string(j) + "]", s->observation[j]);
    }
    if (!std::isfinite(s->reward)) return bad(index, "reward", s->reward);
    return s;
  }
  /// As the wrapped task.
  [[nodiscard]] ActionType action_low() const { return env_.action_low(); }
  /// As the wrapped task.
  [[nodiscard]] ActionType action_high() const { return env_.action_high(); }
  /// The wrapped task.
  [[nodiscard]] const E& inner() const noexcept { return env_; }

 private:
  static Unexpected<Error> bad(long long step, const std::string& field, double value) {
    return fail(ErrorCode::non_finite,
                "step " + std::to_string(step) + ": " + field + " is " + (std::isnan(value) ? "NaN" : "Inf"));
  }
  E env_;
  long long step_ = 0;
};

}  // namespace sac::rl
