// Orthogonal initialisation (Saxe, McClelland and Ganguli 2014), as torch.nn.init.orthogonal_
// computes it: fill an Out x In matrix with standard normals, take its QR decomposition (of the
// transpose when Out < In), fix the signs so that diag(R) > 0, and scale by a gain. PPO's
// networks start this way in CleanRL and SB3 (gain sqrt(2) on hidden layers, 0.01 on the policy
// head, 1 on the value head, biases 0).
module;
#include <Eigen/Core>
#include <Eigen/QR>
#include <cstddef>
#include <span>

export module sac.nn:orthogonal;

import sac.core;

export namespace sac::nn {

/// Fills `w` (rows x cols, row-major) with gain * Q, Q having orthonormal rows (rows <= cols) or
/// orthonormal columns (rows >= cols), as torch.nn.init.orthogonal_(w, gain). The normals are drawn
/// row by row from `rng` (torch's fill order; the numbers are sac's, not torch's).
template <class Scalar>
void orthogonal_fill(std::span<Scalar> w, int rows, int cols, double gain, Rng& rng) {
  expects(rows >= 1 && cols >= 1 && w.size() == std::size_t(rows) * std::size_t(cols),
          "orthogonal_fill: w must hold rows x cols entries");
  using Matrix = Eigen::MatrixXd;
  Matrix m(rows, cols);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) m(i, j) = rng.normal_double();
  }
  const bool wide = rows < cols;
  const Matrix tall = wide ? Matrix(m.transpose()) : m;  // at least as many rows as columns
  const Eigen::HouseholderQR<Matrix> qr(tall);
  const Eigen::Index n = tall.cols();
  Matrix q = qr.householderQ() * Matrix::Identity(tall.rows(), n);  // the thin Q
  for (Eigen::Index k = 0; k < n; ++k) {
    if (qr.matrixQR()(k, k) < 0.0) q.col(k) = -q.col(k);  // q *= sign(diag(R)): a unique Q
  }
  const Matrix result = wide ? Matrix(q.transpose()) : q;
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) w[std::size_t(i) * std::size_t(cols) + std::size_t(j)] = static_cast<Scalar>(gain * result(i, j));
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
