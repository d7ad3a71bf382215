// The tutorial's exercise 4, exactly as written there: a point at pos in [-1, 1]^2 moves by
// 0.1 a for a in [-1, 1]^2, reward -|pos - target|, terminated within 0.05 of target (0.5, 0.5);
// plus a time limit (the tutorial's env has none; an episode must end for training).
module;
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

export module sac.envs:point_reach;

import sac.core;
import sac.rl;

export namespace sac::envs {

/// PointReach's settings; defaults are the tutorial's (the time limit is ours).
struct PointReachDef {
  double target_x = 0.5;       ///< the tutorial's target (0.5, 0.5)
  double target_y = 0.5;       ///< the tutorial's target (0.5, 0.5)
  double step_scale = 0.1;     ///< pos += action * 0.1
  double success_radius = 0.05;  ///< done = dist < 0.05
  int max_episode_steps = 100; ///< truncation (not in the tutorial)

  /// The first invalid field, as an invalid_options Error naming it: a finite target,
  /// step_scale and success_radius > 0 and finite, max_episode_steps >= 1.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, "PointReachDef: " + what); };
    auto positive = [](double x) { return x > 0.0 && std::isfinite(x); };
    if (!std::isfinite(target_x) || !std::isfinite(target_y)) return bad("target_x and target_y must be finite");
    if (!positive(step_scale)) return bad("step_scale must be > 0 and finite");
    if (!positive(success_radius)) return bad("success_radius must be > 0 and finite");
    if (max_episode_steps < 1) return bad("max_episode_steps must be >= 1");
    return ok();
  }
};

/// Move a point to a fixed target: observation (pos x, pos y, target x, target y).
class PointReach {
 public:
  static constexpr int observation_size = 4;    ///< position and target
  static constexpr int action_size = 2;         ///< velocity
  using ObservationType = rl::Observation<4>;  ///< float32
  using ActionType = rl::Action<2>;            ///< float32

  /// A task with `def`, or the Error naming its first invalid field (PointReachDef::validate).
  static Expected<PointReach> create(const PointReachDef& def = {}) {
    if (Expected<void> valid = def.validate(); !valid) return Unexpected<Error>(valid.error());
    return PointReach(def);
  }
  /// A task with the tutorial's settings (or others); precondition: def.validate() succeeds
  /// (create() returns the Error instead).
  explicit PointReach(PointReachDef def = {}) : def_(def) {
    expects(def.validate().has_value(), "PointReach: invalid PointReachDef (see its validate(), or use PointReach::create)");
  }
  /// pos ~ U(-1, 1)^2 from Rng(seed).
  ObservationType reset(std::uint64_t seed) {
    Rng rng(seed);
    x_ = rng.uniform(-1.0, 1.0);
    y_ = rng.uniform(-1.0, 1.0);
    steps_ = 0;
    return observation();
  }
  /// pos = clip(pos + 0.1 a, -1, 1); reward -dist; terminated when dist < 0.05. The action is
  /// clipped to [-1, 1] (the tutorial's Box bounds); NaN/Inf is an error.
  Expected<rl::Step<4>> step(const ActionType& action) {
    if (!std::isfinite(action[0]) || !std::isfinite(action[1])) {
      return fail(ErrorCode::non_finite, "PointReach::step: the action is NaN or Inf");
    }
    auto clip = [](double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); };
    x_ = clip(x_ + clip(double(action[0]), -1.0, 1.0) * def_.step_scale, -1.0, 1.0);
    y_ = clip(y_ + clip(double(action[1]), -1.0, 1.0) * def_.step_scale, -1.0, 1.0);
    const double dx = x_ - def_.target_x, dy = y_ - def_.target_y;
    const double dist = std::sqrt(dx * dx + dy * dy);
    ++steps_;
    const bool reached = dist < def_.success_radius;
    return rl::Step<4>{observation(), -dist, reached, !reached && steps_ >= def_.max_episode_steps};
  }
  /// [-1, -1].
  [[nodiscard]] ActionType action_low() const { return ActionType::Constant(-1.0f); }
  /// [1, 1].
  [[nodiscard]] ActionType action_high() const { return ActionType::Constant(1.0f); }
  /// Distance to the target now.
  [[nodiscard]] double distance() const {
    return std::hypot(x_ - def_.target_x, y_ - def_.target_y);
  }
  /// The settings.
  [[nodiscard]] const PointReachDef& def() const noexcept { return def_; }
  /// The mid-episode state (x, y, steps), for checkpoints.
  [[nodiscard]] std::vector<double> save_state() const { return {x_, y_, double(steps_)}; }
  /// Restores a state from save_state(); a wrong length or a non-finite value is an Error.
  Expected<void> load_state(std::span<const double> s) {
    if (s.size() != 3) return fail(ErrorCode::mismatch, "PointReach state has 3 values, got " + std::to_string(s.size()));
    for (double v : s) {
      if (!std::isfinite(v)) return fail(ErrorCode::non_finite, "PointReach state holds NaN or Inf");
    }
    // the step count, whole and within the time limit (any other double's conversion to int is undefined)
    if (!(s[2] >= 0 && s[2] <= def_.max_episode_steps && s[2] == std::floor(s[2]))) {
      return fail(ErrorCode::corrupt_data, "PointReach state's step count must be a whole number in [0, max_episode_steps]");
    }
    x_ = s[0];
    y_ = s[1];
    steps_ = int(s[2]);
    return ok();
  }

 private:
  [[nodiscard]] ObservationType observation() const {
    return ObservationType(float(x_), float(y_), float(def_.target_x), float(def_.target_y));
  }
  PointReachDef def_;
  double x_ = 0.0, y_ = 0.0;
  int steps_ = 0;
};

}  // namespace sac::envs
