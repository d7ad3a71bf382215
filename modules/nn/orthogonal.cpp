// orthogonal_fill's QR in double precision. A module implementation unit, so that Eigen's QR
// headers stay out of sac.nn's interface: in an interface's global module fragment they made
// clang 19 leave `scalar * matrix` undefined in importers' objects. The debug preset failed to
// link six targets (nn_tests, rl_tests, the learning and allocation tests, compare_algorithms,
// sac_bench), and a user's `2.0 * RowMajor::Identity(2, 2)` failed to link at -O3 too.
module;
#include <Eigen/Core>
#include <Eigen/QR>
#include <cstddef>
#include <span>

module sac.nn;

import sac.core;

namespace sac::nn::detail {

void orthogonal_fill_double(std::span<double> w, int rows, int cols, double gain, Rng& rng) {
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
    for (int j = 0; j < cols; ++j) w[std::size_t(i) * std::size_t(cols) + std::size_t(j)] = gain * result(i, j);
  }
}

}  // namespace sac::nn::detail
