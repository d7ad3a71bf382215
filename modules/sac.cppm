// sac: the whole library in one import (sac.core, sac.nn, sac.rl, sac.envs, sac.envs.box2d).
export module sac;

export import sac.core;
export import sac.nn;
export import sac.rl;
export import sac.envs;
export import sac.envs.box2d;
