// The Environment concept: compile-time observation and action sizes, fixed-size vectors, action
// bounds, reset(seed) and step(action) that keeps `terminated` (a real end: do not bootstrap) and
// `truncated` (a time limit: bootstrap through it) apart, and reports bad input as an Error.
module;
#include <concepts>
#include <cstdint>

export module sac.rl:environment;

import sac.core;
import sac.nn;

export namespace sac::rl {

/// An observation of S floats.
template <int S>
using Observation = nn::Vector<S, float>;
/// An action of A floats.
template <int A>
using Action = nn::Vector<A, float>;

/// What one environment step returns.
template <int S>
struct Step {
  Observation<S> observation;  ///< the next observation
  double reward = 0.0;         ///< the reward of this transition
  bool terminated = false;     ///< the episode ended inside the task (no bootstrapping from it)
  bool truncated = false;      ///< the episode was cut by a time limit (bootstrap through it)
};

/// A continuous-control task with sizes known at compile time.
template <class E>
concept Environment = requires(E env, const E& cenv, std::uint64_t seed, const typename E::ActionType& action) {
  requires std::same_as<std::remove_cv_t<decltype(E::observation_size)>, int>;
  requires std::same_as<std::remove_cv_t<decltype(E::action_size)>, int>;
  requires E::observation_size > 0 && E::action_size > 0;
  requires std::same_as<typename E::ObservationType, Observation<E::observation_size>>;
  requires std::same_as<typename E::ActionType, Action<E::action_size>>;
  { env.reset(seed) } -> std::same_as<typename E::ObservationType>;
  { env.step(action) } -> std::same_as<Expected<Step<E::observation_size>>>;
  { cenv.action_low() } -> std::same_as<typename E::ActionType>;
  { cenv.action_high() } -> std::same_as<typename E::ActionType>;
};

/// True when an agent of observation size S and action size A fits environment E.
template <class E, int S, int A>
concept EnvironmentOfSize = Environment<E> && E::observation_size == S && E::action_size == A;

/// Checks at compile time that an environment fits an agent's sizes, naming the mismatch, and says
/// whether it does: the code that a mismatch would fill with the compiler's own errors goes under
/// `if constexpr (require_environment_fits<...>())`, so that the message here is the only one.
template <class E, int S, int A>
consteval bool require_environment_fits() {
  static_assert(Environment<E>, "SAC_NOT_AN_ENVIRONMENT: the type does not satisfy sac::rl::Environment "
                                "(see docs/environments.md for what it needs)");
  if constexpr (Environment<E>) {
    static_assert(E::observation_size == S,
                  "SAC_OBSERVATION_SIZE_MISMATCH: the environment's observation_size differs from the agent's state size");
    static_assert(E::action_size == A,
                  "SAC_ACTION_SIZE_MISMATCH: the environment's action_size differs from the agent's action size");
    return E::observation_size == S && E::action_size == A;
  } else {
    return false;
  }
}

}  // namespace sac::rl
