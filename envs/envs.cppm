// sac.envs: tasks with no dependency beyond sac.rl (Gymnasium's Pendulum-v1, the tutorial's
// PointReach). The Box2D tasks live in sac.envs.box2d.
export module sac.envs;

export import sac.rl;
export import :pendulum;
export import :point_reach;
