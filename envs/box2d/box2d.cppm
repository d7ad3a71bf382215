// sac.envs.box2d: the tasks simulated by Box2D 2.4; the only module that includes Box2D.
export module sac.envs.box2d;

export import sac.envs;
export import :world;
export import :pendulum;
export import :reacher;
