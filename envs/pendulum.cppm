// Gymnasium's Pendulum-v1, exactly: the same constants, clipping, cost, semi-implicit Euler step,
// reset distribution and 200-step time limit, computed in double as Gymnasium computes in numpy
// float64, returning float32 observations.
module;
#include <cmath>
#include <cstdint>
#include <numbers>
#include <span>
#include <string>
#include <vector>

export module sac.envs:pendulum;

import sac.core;
import sac.rl;

export namespace sac::envs {

/// Pendulum-v1's constants (gymnasium/envs/classic_control/pendulum.py).
struct PendulumDef {
  double max_speed = 8.0;      ///< |thdot| bound
  double max_torque = 2.0;     ///< |u| bound
  double dt = 0.05;            ///< time step
  double g = 10.0;             ///< gravity (Gymnasium's default g=10.0)
  double m = 1.0;              ///< mass
  double l = 1.0;              ///< length
  int max_episode_steps = 200; ///< gym.make's TimeLimit for Pendulum-v1

  /// The first invalid field, as an invalid_options Error naming it: every constant finite,
  /// max_speed, max_torque, dt, m and l > 0, max_episode_steps >= 1.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, "PendulumDef: " + what); };
    auto positive = [](double x) { return x > 0.0 && std::isfinite(x); };
    if (!positive(max_speed)) return bad("max_speed must be > 0 and finite");
    if (!positive(max_torque)) return bad("max_torque must be > 0 and finite");
    if (!positive(dt)) return bad("dt must be > 0 and finite");
    if (!std::isfinite(g)) return bad("g must be finite");
    if (!positive(m)) return bad("m must be > 0 and finite");
    if (!positive(l)) return bad("l must be > 0 and finite");
    if (max_episode_steps < 1) return bad("max_episode_steps must be >= 1");
    return ok();
  }
};

/// ((x + pi) mod 2 pi) - pi with Python's floored modulo (the result has the divisor's sign).
[[nodiscard]] inline double angle_normalize(double x) {
  const double two_pi = 2.0 * std::numbers::pi;
  double r = std::fmod(x + std::numbers::pi, two_pi);
  if (r < 0) r += two_pi;  // numpy's % follows the divisor's sign
  return r - std::numbers::pi;
}

/// Swing a pendulum up and hold it: observation (cos th, sin th, thdot), torque in [-2, 2].
class Pendulum {
 public:
  static constexpr int observation_size = 3;         ///< cos th, sin th, thdot
  static constexpr int action_size = 1;              ///< torque
  using ObservationType = rl::Observation<3>;       ///< float32, as Gymnasium's
  using ActionType = rl::Action<1>;                 ///< float32, as Gymnasium's

  /// A pendulum with `def`, or the Error naming its first invalid field (PendulumDef::validate).
  static Expected<Pendulum> create(const PendulumDef& def = {}) {
    if (Expected<void> valid = def.validate(); !valid) return Unexpected<Error>(valid.error());
    return Pendulum(def);
  }
  /// A pendulum with Pendulum-v1's constants (or others); precondition: def.validate() succeeds
  /// (create() returns the Error instead).
  explicit Pendulum(PendulumDef def = {}) : def_(def) {
    expects(def.validate().has_value(), "Pendulum: invalid PendulumDef (see its validate(), or use Pendulum::create)");
  }

  /// th ~ U(-pi, pi), thdot ~ U(-1, 1) from Rng(seed) (numpy's uniform: low + (high - low) u).
  ObservationType reset(std::uint64_t seed) {
    Rng rng(seed);
    const double th = rng.uniform(-std::numbers::pi, std::numbers::pi);
    const double thdot = rng.uniform(-1.0, 1.0);
    return reset_to(th, thdot);
  }
  /// Starts from an explicit state, to check trajectories against Gymnasium's equations;
  /// precondition: th and thdot are finite.
  ObservationType reset_to(double th, double thdot) {
    expects(std::isfinite(th) && std::isfinite(thdot), "Pendulum::reset_to: th and thdot must be finite");
    th_ = th;
    thdot_ = thdot;
    steps_ = 0;
    return observation();
  }

  /// One step. u is clipped to [-2, 2] in float32 as np.clip does; a NaN/Inf torque is an error.
  Expected<rl::Step<3>> step(const ActionType& action) {
    if (!std::isfinite(action[0])) return fail(ErrorCode::non_finite, "Pendulum::step: the action is NaN or Inf");
    const float max_torque = static_cast<float>(def_.max_torque);
    const double u = static_cast<double>(action[0] < -max_torque ? -max_torque : (action[0] > max_torque ? max_torque : action[0]));
    last_u_ = u;
    const double g = def_.g, m = def_.m, l = def_.l, dt = def_.dt;
    // costs = angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2
    const double th_n = angle_normalize(th_);
    const double costs = th_n * th_n + 0.1 * (thdot_ * thdot_) + 0.001 * (u * u);
    // newthdot = thdot + (3 g / (2 l) sin(th) + 3 / (m l^2) u) dt, clipped to [-8, 8]
    double newthdot = thdot_ + (3.0 * g / (2.0 * l) * std::sin(th_) + 3.0 / (m * (l * l)) * u) * dt;
    newthdot = newthdot < -def_.max_speed ? -def_.max_speed : (newthdot > def_.max_speed ? def_.max_speed : newthdot);
    // newth = th + newthdot dt
    th_ = th_ + newthdot * dt;
    thdot_ = newthdot;
    ++steps_;
    return rl::Step<3>{observation(), -costs, false, steps_ >= def_.max_episode_steps};
  }

  /// [-2].
  [[nodiscard]] ActionType action_low() const { return ActionType(static_cast<float>(-def_.max_torque)); }
  /// [2].
  [[nodiscard]] ActionType action_high() const { return ActionType(static_cast<float>(def_.max_torque)); }
  /// th (rad, 0 is upright), unnormalised as in Gymnasium's state.
  [[nodiscard]] double theta() const noexcept { return th_; }
  /// thdot (rad/s).
  [[nodiscard]] double theta_dot() const noexcept { return thdot_; }
  /// The last clipped torque.
  [[nodiscard]] double last_torque() const noexcept { return last_u_; }
  /// The constants.
  [[nodiscard]] const PendulumDef& def() const noexcept { return def_; }
  /// The mid-episode state (th, thdot, last u, steps), for checkpoints.
  [[nodiscard]] std::vector<double> save_state() const { return {th_, thdot_, last_u_, double(steps_)}; }
  /// Restores a state from save_state(); a wrong length or a non-finite value is an Error.
  Expected<void> load_state(std::span<const double> s) {
    if (s.size() != 4) return fail(ErrorCode::mismatch, "Pendulum state has 4 values, got " + std::to_string(s.size()));
    for (double v : s) {
      if (!std::isfinite(v)) return fail(ErrorCode::non_finite, "Pendulum state holds NaN or Inf");
    }
    // the step count, whole and within the time limit (any other double's conversion to int is undefined)
    if (!(s[3] >= 0 && s[3] <= def_.max_episode_steps && s[3] == std::floor(s[3]))) {
      return fail(ErrorCode::corrupt_data, "Pendulum state's step count must be a whole number in [0, max_episode_steps]");
    }
    th_ = s[0];
    thdot_ = s[1];
    last_u_ = s[2];
    steps_ = int(s[3]);
    return ok();
  }

 private:
  [[nodiscard]] ObservationType observation() const {
    return ObservationType(static_cast<float>(std::cos(th_)), static_cast<float>(std::sin(th_)), static_cast<float>(thdot_));
  }
  PendulumDef def_;
  double th_ = 0.0;
  double thdot_ = 0.0;
  double last_u_ = 0.0;
  int steps_ = 0;
};

}  // namespace sac::envs
