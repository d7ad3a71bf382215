// A safe owner for Box2D 2.4's b2World, which copies shallowly and hands out raw body pointers:
// not copyable, movable (bodies live inside the heap-allocated world, so their addresses survive a
// move), rebuilt from scratch by reset so no state carries over between episodes.
module;
#include <box2d/box2d.h>
#include <memory>

export module sac.envs.box2d:world;

export namespace sac::envs {

/// Owns one b2World. Body and joint pointers obtained from it stay inside the owning task.
class Box2dWorld {
 public:
  /// A world with the given gravity (m/s^2).
  explicit Box2dWorld(float gravity_x = 0.0f, float gravity_y = 0.0f)
      : world_(std::make_unique<b2World>(b2Vec2(gravity_x, gravity_y))) {}
  Box2dWorld(const Box2dWorld&) = delete;             ///< a b2World's copy would share its bodies
  Box2dWorld& operator=(const Box2dWorld&) = delete;  ///< see the copy constructor
  Box2dWorld(Box2dWorld&&) noexcept = default;        ///< moves the owned world
  Box2dWorld& operator=(Box2dWorld&&) noexcept = default;  ///< moves the owned world
  ~Box2dWorld() = default;

  /// The world (for the owning task only).
  [[nodiscard]] b2World& get() noexcept { return *world_; }

 private:
  std::unique_ptr<b2World> world_;
};

}  // namespace sac::envs
