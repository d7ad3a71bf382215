// sac.core: what every layer needs and nothing numerical: errors as values (and printable(), for
// the file text they quote), contract checks, the project's random numbers, aligned heap storage
// and files written whole (checkpoints among them).
export module sac.core;

export import :contract;
export import :expected;
export import :printable;
export import :rng;
export import :aligned_buffer;
export import :atomic_file;
export import :safetensors;
export import :pair_runner;
