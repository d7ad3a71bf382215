// sac.core: what every layer needs and nothing numerical: errors as values, contract checks,
// the project's random numbers and aligned heap storage.
export module sac.core;

export import :contract;
export import :expected;
export import :rng;
export import :aligned_buffer;
export import :safetensors;
export import :pair_runner;
