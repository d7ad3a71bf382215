// sac.rl: the environment concept and wrappers, the replay buffer, the squashed-Gaussian policy,
// the twin critics, the SAC agent and its training loop, TD3/DDPG and PPO for the comparison, and
// the checkpoints (with their options as text).
export module sac.rl;

export import sac.core;
export import sac.nn;
export import :environment;
export import :wrappers;
export import :replay_buffer;
export import :policy;
export import :critic;
export import :options;
export import :agent;
export import :td3;
export import :normalizer;
export import :train;
export import :ppo;
export import :options_text;
export import :checkpoint;
