// sac.nn: compile-time dimensioned networks on Eigen: Linear layers, activations, Sequential/Mlp
// with preallocated workspaces, Adam, orthogonal initialisation, and flat-parameter operations.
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
