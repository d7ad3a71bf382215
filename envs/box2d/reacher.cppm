// A planar two-link arm in Box2D reaching a random target, in the spirit of Gymnasium's Reacher:
// links of 0.1 m and 0.11 m from the origin, no gravity (a table top), damped joints driven by
// torques a in [-1, 1]^2 (times torque_scale), target uniform in the 0.2 m disc, 50-step
// episodes, reward -|fingertip - target| - |a|^2 (Reacher's reward_dist + reward_ctrl).
module;
#include <box2d/box2d.h>
#include <cmath>
#include <cstdint>
#include <string>

export module sac.envs.box2d:reacher;

import sac.core;
import sac.rl;
import :world;

export namespace sac::envs {

/// Box2dReacher's settings.
struct Box2dReacherDef {
  float link1 = 0.1f;            ///< upper arm length (m), Reacher's
  float link2 = 0.11f;           ///< forearm length to the fingertip (m), Reacher's
  float width = 0.02f;           ///< link width (m)
  float density = 20.0f;         ///< kg/m^2: links of 40 g and 44 g
  float torque_scale = 0.01f;    ///< N m per unit action
  float angular_damping = 1.0f;  ///< Box2D body damping (Reacher's joints have damping 1)
  float dt = 0.01f;              ///< Box2D step (Reacher's timestep)
  int substeps = 2;              ///< steps per action (Reacher's frame_skip)
  float target_radius = 0.2f;    ///< target uniform in this disc (Reacher's goal sampling)
  int max_episode_steps = 50;    ///< Reacher's time limit

  /// The first invalid field, as an invalid_options Error naming it: every setting finite,
  /// link1, link2, width, density, torque_scale, dt and target_radius > 0, angular_damping >= 0,
  /// substeps and max_episode_steps >= 1 (a target_radius of 0 made reset's draw loop forever).
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, "Box2dReacherDef: " + what); };
    auto positive = [](float x) { return x > 0.0f && std::isfinite(x); };
    if (!positive(link1)) return bad("link1 must be > 0 and finite");
    if (!positive(link2)) return bad("link2 must be > 0 and finite");
    if (!positive(width)) return bad("width must be > 0 and finite");
    if (!positive(density)) return bad("density must be > 0 and finite");
    if (!positive(torque_scale)) return bad("torque_scale must be > 0 and finite");
    if (!(angular_damping >= 0.0f) || !std::isfinite(angular_damping)) return bad("angular_damping must be >= 0 and finite");
    if (!positive(dt)) return bad("dt must be > 0 and finite");
    if (substeps < 1) return bad("substeps must be >= 1");
    if (!positive(target_radius)) return bad("target_radius must be > 0 and finite");
    if (max_episode_steps < 1) return bad("max_episode_steps must be >= 1");
    return ok();
  }
};

/// Two-link reaching: observation (cos q1, cos q2, sin q1, sin q2, target x, target y, q1dot,
/// q2dot, fingertip - target x, y), torques in [-1, 1]^2.
class Box2dReacher {
 public:
  static constexpr int observation_size = 10;    ///< Reacher's, without the z components
  static constexpr int action_size = 2;          ///< shoulder and elbow torque
  using ObservationType = rl::Observation<10>;  ///< float32
  using ActionType = rl::Action<2>;             ///< float32

  /// A task with `def`, or the Error naming its first invalid field (Box2dReacherDef::validate).
  static Expected<Box2dReacher> create(const Box2dReacherDef& def = {}) {
    if (Expected<void> valid = def.validate(); !valid) return Unexpected<Error>(valid.error());
    return Box2dReacher(def);
  }
  /// A task with the given settings; precondition: def.validate() succeeds (create() returns the
  /// Error instead).
  explicit Box2dReacher(Box2dReacherDef def = {}) : def_(def) {
    expects(def.validate().has_value(), "Box2dReacher: invalid Box2dReacherDef (see its validate(), or use Box2dReacher::create)");
    build(0.0f, 0.0f, 0.0f, 0.0f);
  }

  /// Joint angles ~ U(-0.1, 0.1), speeds ~ U(-0.005, 0.005), target uniform in the disc
  /// (rejection from the square, as Reacher), all from Rng(seed).
  ObservationType reset(std::uint64_t seed) {
    Rng rng(seed);
    const float q1 = rng.uniform(-0.1f, 0.1f), q2 = rng.uniform(-0.1f, 0.1f);
    const float w1 = rng.uniform(-0.005f, 0.005f), w2 = rng.uniform(-0.005f, 0.005f);
    do {
      target_x_ = rng.uniform(-def_.target_radius, def_.target_radius);
      target_y_ = rng.uniform(-def_.target_radius, def_.target_radius);
    } while (std::hypot(target_x_, target_y_) >= def_.target_radius);
    world_ = Box2dWorld(0.0f, 0.0f);
    build(q1, q2, w1, w2);
    steps_ = 0;
    return observation();
  }
  /// One step: torques (clipped to [-1, 1], scaled), `substeps` Box2D steps.
  Expected<rl::Step<10>> step(const ActionType& action) {
    if (!std::isfinite(action[0]) || !std::isfinite(action[1])) {
      return fail(ErrorCode::non_finite, "Box2dReacher::step: the action is NaN or Inf");
    }
    const float a0 = action[0] < -1.0f ? -1.0f : (action[0] > 1.0f ? 1.0f : action[0]);
    const float a1 = action[1] < -1.0f ? -1.0f : (action[1] > 1.0f ? 1.0f : action[1]);
    const b2Vec2 tip = fingertip();
    const double dist = std::hypot(double(tip.x - target_x_), double(tip.y - target_y_));
    const double reward = -dist - (double(a0) * a0 + double(a1) * a1);  // reward_dist + reward_ctrl
    const float shoulder = a0 * def_.torque_scale, elbow = a1 * def_.torque_scale;
    for (int k = 0; k < def_.substeps; ++k) {
      upper_->ApplyTorque(shoulder - elbow, true);  // the elbow's reaction acts on the upper arm
      fore_->ApplyTorque(elbow, true);
      world_.get().Step(def_.dt, 8, 3);
    }
    ++steps_;
    return rl::Step<10>{observation(), reward, false, steps_ >= def_.max_episode_steps};
  }
  /// [-1, -1].
  [[nodiscard]] ActionType action_low() const { return ActionType::Constant(-1.0f); }
  /// [1, 1].
  [[nodiscard]] ActionType action_high() const { return ActionType::Constant(1.0f); }
  /// Distance from the fingertip to the target (m).
  [[nodiscard]] double distance() const {
    const b2Vec2 tip = fingertip();
    return std::hypot(double(tip.x - target_x_), double(tip.y - target_y_));
  }

 private:
  void build(float q1, float q2, float w1, float w2) {
    b2World& w = world_.get();
    b2BodyDef ground_def;
    b2Body* ground = w.CreateBody(&ground_def);
    const float c1 = std::cos(q1), s1 = std::sin(q1), c12 = std::cos(q1 + q2), s12 = std::sin(q1 + q2);
    upper_ = make_link(w, 0.5f * def_.link1 * c1, 0.5f * def_.link1 * s1, q1, def_.link1);
    const b2Vec2 elbow(def_.link1 * c1, def_.link1 * s1);
    fore_ = make_link(w, elbow.x + 0.5f * def_.link2 * c12, elbow.y + 0.5f * def_.link2 * s12, q1 + q2, def_.link2);
    b2RevoluteJointDef shoulder;
    shoulder.Initialize(ground, upper_, b2Vec2(0.0f, 0.0f));
    w.CreateJoint(&shoulder);
    b2RevoluteJointDef elbow_joint;
    elbow_joint.Initialize(upper_, fore_, elbow);
    w.CreateJoint(&elbow_joint);
    // Angular velocities w1 (shoulder) and w1 + w2 (forearm), with matching centre velocities.
    upper_->SetAngularVelocity(w1);
    upper_->SetLinearVelocity(b2Vec2(-w1 * upper_->GetPosition().y, w1 * upper_->GetPosition().x));
    const float wf = w1 + w2;
    const b2Vec2 rf = fore_->GetPosition() - elbow;
    const b2Vec2 v_elbow(-w1 * elbow.y, w1 * elbow.x);
    fore_->SetAngularVelocity(wf);
    fore_->SetLinearVelocity(b2Vec2(v_elbow.x - wf * rf.y, v_elbow.y + wf * rf.x));
  }
  b2Body* make_link(b2World& w, float x, float y, float angle, float length) const {
    b2BodyDef def;
    def.type = b2_dynamicBody;
    def.position.Set(x, y);
    def.angle = angle;
    def.angularDamping = def_.angular_damping;
    b2Body* body = w.CreateBody(&def);
    b2PolygonShape box;
    box.SetAsBox(0.5f * length, 0.5f * def_.width);  // along the body's x axis
    b2FixtureDef fixture;
    fixture.shape = &box;
    fixture.density = def_.density;
    body->CreateFixture(&fixture);
    return body;
  }
  [[nodiscard]] b2Vec2 fingertip() const { return fore_->GetWorldPoint(b2Vec2(0.5f * def_.link2, 0.0f)); }
  [[nodiscard]] ObservationType observation() const {
    const float q1 = upper_->GetAngle(), q2 = fore_->GetAngle() - upper_->GetAngle();
    const float w1 = upper_->GetAngularVelocity(), w2 = fore_->GetAngularVelocity() - w1;
    const b2Vec2 tip = fingertip();
    ObservationType o;
    o << std::cos(q1), std::cos(q2), std::sin(q1), std::sin(q2), target_x_, target_y_, w1, w2, tip.x - target_x_,
        tip.y - target_y_;
    return o;
  }

  Box2dReacherDef def_;
  Box2dWorld world_{0.0f, 0.0f};
  b2Body* upper_ = nullptr;  // owned by world_, never handed out
  b2Body* fore_ = nullptr;   // owned by world_, never handed out
  float target_x_ = 0.1f, target_y_ = 0.1f;
  int steps_ = 0;
};

}  // namespace sac::envs
