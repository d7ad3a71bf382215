// Orthogonal initialisation (Saxe, McClelland and Ganguli 2014), as torch.nn.init.orthogonal_
// computes it: fill an Out x In matrix with standard normals, take its QR decomposition (of the
// transpose when Out < In), fix the signs so that diag(R) > 0, and scale by a gain. PPO's
// networks start this way in CleanRL and SB3 (gain sqrt(2) on hidden layers, 0.01 on the policy
// head, 1 on the value head, biases 0).
module;
#include <cstddef>
#include <span>
#include <type_traits>
#include <vector>

export module sac.nn:orthogonal;

import sac.core;

export namespace sac::nn {

namespace detail {
/// orthogonal_fill's computation in double precision, defined in orthogonal.cpp, a module
/// implementation unit: Eigen's QR headers in this interface's global module fragment made
/// clang 19 leave `scalar * matrix` undefined in importers' objects (link errors at -O0, and at
/// -O3 for a user's `2.0 * RowMajor::Identity(2, 2)`).
void orthogonal_fill_double(std::span<double> w, int rows, int cols, double gain, Rng& rng);
}  // namespace detail

/// Fills `w` (rows x cols, row-major) with gain * Q, Q having orthonormal rows (rows <= cols) or
/// orthonormal columns (rows >= cols), as torch.nn.init.orthogonal_(w, gain). The normals are drawn
/// row by row from `rng` (torch's fill order; the numbers are sac's, not torch's). Q is computed in
/// double precision and rounded once to Scalar.
template <class Scalar>
void orthogonal_fill(std::span<Scalar> w, int rows, int cols, double gain, Rng& rng) {
  if constexpr (std::is_same_v<Scalar, double>) {
    detail::orthogonal_fill_double(w, rows, cols, gain, rng);
  } else {
    std::vector<double> q(w.size());
    detail::orthogonal_fill_double(q, rows, cols, gain, rng);
    for (std::size_t i = 0; i < w.size(); ++i) w[i] = static_cast<Scalar>(q[i]);
  }
}

/// Re-initialises every layer of a Sequential network: W orthogonal with `hidden_gain` on all
/// layers but the last, `output_gain` on the last; every bias 0 (CleanRL's layer_init).
template <class Net>
void orthogonal_initialize(Net& net, Rng& rng, double hidden_gain, double output_gain) {
  std::span<typename Net::ScalarType> p = net.parameters();
  for (std::size_t l = 0; l < Net::layer_count; ++l) {
    const int out = Net::layer_outputs[l], in = Net::layer_inputs[l];
    const std::size_t w = std::size_t(out) * std::size_t(in);
    orthogonal_fill(p.subspan(Net::offsets[l], w), out, in, l + 1 < Net::layer_count ? hidden_gain : output_gain, rng);
    for (std::size_t k = 0; k < std::size_t(out); ++k) p[Net::offsets[l] + w + k] = 0;
  }
}

}  // namespace sac::nn
