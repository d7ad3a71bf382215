// Pendulum-v1's task simulated by Box2D 2.4: a 1 m, 1 kg pole (a thin box) on a revolute joint at
// the origin, gravity 10, driven by a torque u in [-2, 2] applied to the pole. Same observation,
// reward, bounds and 200-step limit as Pendulum. Dynamics differ from the analytic model: Box2D
// works in float32, solves the joint iteratively (the pivot drifts slightly, then is corrected),
// the pole's 5 cm width adds inertia (I = m (l^2 + w^2) / 3 instead of m l^2 / 3), and thdot is
// clamped to [-8, 8] after the step (Gymnasium clamps before the position update).
module;
#include <box2d/box2d.h>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>

export module sac.envs.box2d:pendulum;

import sac.core;
import sac.rl;
import sac.envs;
import :world;

export namespace sac::envs {

/// Box2dPendulum's settings; the task's constants are Pendulum-v1's.
struct Box2dPendulumDef {
  float length = 1.0f;          ///< pole length (m)
  float width = 0.05f;          ///< pole width (m), adds a little inertia
  float mass = 1.0f;            ///< pole mass (kg)
  float gravity = 10.0f;        ///< m/s^2
  float max_speed = 8.0f;       ///< |thdot| bound
  float max_torque = 2.0f;      ///< |u| bound
  float dt = 0.05f;             ///< time step
  int velocity_iterations = 8;  ///< Box2D solver (its recommended value)
  int position_iterations = 3;  ///< Box2D solver (its recommended value)
  int max_episode_steps = 200;  ///< as Pendulum-v1

  /// The first invalid field, as an invalid_options Error naming it: every setting finite,
  /// length, width, mass, max_speed, max_torque and dt > 0, velocity_iterations and
  /// max_episode_steps >= 1, position_iterations >= 0.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, "Box2dPendulumDef: " + what); };
    auto positive = [](float x) { return x > 0.0f && std::isfinite(x); };
    if (!positive(length)) return bad("length must be > 0 and finite");
    if (!positive(width)) return bad("width must be > 0 and finite");
    if (!positive(mass)) return bad("mass must be > 0 and finite");
    if (!std::isfinite(gravity)) return bad("gravity must be finite");
    if (!positive(max_speed)) return bad("max_speed must be > 0 and finite");
    if (!positive(max_torque)) return bad("max_torque must be > 0 and finite");
    if (!positive(dt)) return bad("dt must be > 0 and finite");
    if (velocity_iterations < 1) return bad("velocity_iterations must be >= 1");
    if (position_iterations < 0) return bad("position_iterations must be >= 0");
    if (max_episode_steps < 1) return bad("max_episode_steps must be >= 1");
    return ok();
  }
};

/// Pendulum swing-up in Box2D: observation (cos th, sin th, thdot), torque in [-2, 2].
class Box2dPendulum {
 public:
  static constexpr int observation_size = 3;    ///< cos th, sin th, thdot
  static constexpr int action_size = 1;         ///< torque
  using ObservationType = rl::Observation<3>;  ///< float32
  using ActionType = rl::Action<1>;            ///< float32

  /// A task with `def`, or the Error naming its first invalid field (Box2dPendulumDef::validate).
  static Expected<Box2dPendulum> create(const Box2dPendulumDef& def = {}) {
    if (Expected<void> valid = def.validate(); !valid) return Unexpected<Error>(valid.error());
    return Box2dPendulum(def);
  }
  /// A task with the given settings; precondition: def.validate() succeeds (create() returns the
  /// Error instead).
  explicit Box2dPendulum(Box2dPendulumDef def = {}) : def_(def), world_(0.0f, -def.gravity) {
    expects(def.validate().has_value(), "Box2dPendulum: invalid Box2dPendulumDef (see its validate(), or use Box2dPendulum::create)");
    build(0.0f, 0.0f);
  }

  /// th ~ U(-pi, pi), thdot ~ U(-1, 1) from Rng(seed), as Pendulum.
  ObservationType reset(std::uint64_t seed) {
    Rng rng(seed);
    const double th = rng.uniform(-std::numbers::pi, std::numbers::pi);
    const double thdot = rng.uniform(-1.0, 1.0);
    return reset_to(th, thdot);
  }
  /// Rebuilds the world with the pole at angle th (0 is upright) turning at thdot; precondition:
  /// both finite (Box2D takes no NaN position).
  ObservationType reset_to(double th, double thdot) {
    expects(std::isfinite(th) && std::isfinite(thdot), "Box2dPendulum::reset_to: th and thdot must be finite");
    world_ = Box2dWorld(0.0f, -def_.gravity);
    build(float(th), float(thdot));
    steps_ = 0;
    return observation();
  }
  /// One step: torque u (clipped), Box2D step, speed clamp. Reward as Pendulum's, from the state
  /// before the step. NaN/Inf is an error.
  Expected<rl::Step<3>> step(const ActionType& action) {
    if (!std::isfinite(action[0])) return fail(ErrorCode::non_finite, "Box2dPendulum::step: the action is NaN or Inf");
    const float u = action[0] < -def_.max_torque ? -def_.max_torque : (action[0] > def_.max_torque ? def_.max_torque : action[0]);
    const double th = pole_->GetAngle(), thdot = pole_->GetAngularVelocity();
    const double th_n = angle_normalize(th);
    const double costs = th_n * th_n + 0.1 * thdot * thdot + 0.001 * double(u) * double(u);
    pole_->ApplyTorque(u, true);
    world_.get().Step(def_.dt, def_.velocity_iterations, def_.position_iterations);
    const float w = pole_->GetAngularVelocity();
    if (std::abs(w) > def_.max_speed) set_angular_velocity(w > 0 ? def_.max_speed : -def_.max_speed);
    ++steps_;
    return rl::Step<3>{observation(), -costs, false, steps_ >= def_.max_episode_steps};
  }
  /// [-2].
  [[nodiscard]] ActionType action_low() const { return ActionType(-def_.max_torque); }
  /// [2].
  [[nodiscard]] ActionType action_high() const { return ActionType(def_.max_torque); }
  /// The pole's angle (rad, 0 upright).
  [[nodiscard]] double theta() const { return pole_->GetAngle(); }
  /// The pole's angular velocity (rad/s).
  [[nodiscard]] double theta_dot() const { return pole_->GetAngularVelocity(); }

 private:
  void build(float th, float thdot) {
    b2World& w = world_.get();
    b2BodyDef ground_def;
    b2Body* ground = w.CreateBody(&ground_def);
    b2BodyDef pole_def;
    pole_def.type = b2_dynamicBody;
    pole_def.position.Set(-0.5f * def_.length * std::sin(th), 0.5f * def_.length * std::cos(th));
    pole_def.angle = th;
    pole_ = w.CreateBody(&pole_def);
    b2PolygonShape box;
    box.SetAsBox(0.5f * def_.width, 0.5f * def_.length);  // along the body's y axis
    b2FixtureDef fixture;
    fixture.shape = &box;
    fixture.density = def_.mass / (def_.width * def_.length);
    pole_->CreateFixture(&fixture);
    b2RevoluteJointDef joint;
    joint.Initialize(ground, pole_, b2Vec2(0.0f, 0.0f));
    w.CreateJoint(&joint);
    set_angular_velocity(thdot);
  }
  // Sets omega and the matching velocity of the centre (v = omega x r, r from the pivot).
  void set_angular_velocity(float omega) {
    const b2Vec2 r = pole_->GetPosition();
    pole_->SetAngularVelocity(omega);
    pole_->SetLinearVelocity(b2Vec2(-omega * r.y, omega * r.x));
  }
  [[nodiscard]] ObservationType observation() const {
    const float th = pole_->GetAngle();
    return ObservationType(std::cos(th), std::sin(th), pole_->GetAngularVelocity());
  }

  Box2dPendulumDef def_;
  Box2dWorld world_;
  b2Body* pole_ = nullptr;  // owned by world_, never handed out
  int steps_ = 0;
};

}  // namespace sac::envs
