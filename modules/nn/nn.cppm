// sac.nn: compile-time dimensioned networks on Eigen: Linear layers, activations, Sequential/Mlp
// with preallocated workspaces, Adam, orthogonal initialisation, flat-parameter operations, and
// the float32 ranges that real options are checked against.
export module sac.nn;

export import sac.core;
export import :eigen;
export import :linear;
export import :activation;
export import :sequential;
export import :adam;
export import :parameters;
export import :small_gemm;
export import :orthogonal;
export import :float32_range;
