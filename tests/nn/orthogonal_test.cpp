// Orthogonal initialisation: orthonormal rows or columns scaled by the gain, and the one Q that
// torch's sign rule picks (Q^T M upper triangular with a positive diagonal, M the drawn normals).
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

import sac.nn;

namespace orthogonal_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The normals orthogonal_fill draws for a rows x cols matrix from a generator seeded `seed`.
RowMajor normals(int rows, int cols, std::uint64_t seed) {
  sac::Rng rng(seed);
  RowMajor m(rows, cols);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) m(i, j) = rng.normal_double();
  }
  return m;
}
}  // namespace

TEST_CASE("orthogonal_fill: gain times orthonormal rows (wide) or columns (tall), with torch's sign rule") {
  for (const auto [rows, cols] : {std::pair{3, 7}, std::pair{7, 3}, std::pair{5, 5}, std::pair{1, 4}, std::pair{4, 1}}) {
    CAPTURE(rows);
    CAPTURE(cols);
    const double gain = 1.7;
    std::vector<double> w(std::size_t(rows * cols));
    sac::Rng rng(11);
    sac::nn::orthogonal_fill<double>(w, rows, cols, gain, rng);
    const Eigen::Map<const RowMajor> q(w.data(), rows, cols);
    const RowMajor m = normals(rows, cols, 11);
    const bool wide = rows < cols;
    // Wide: M^T = Q R, W = gain Q^T, so W W^T = gain^2 I and W M^T / gain = R; tall: M = Q R, W = gain Q.
    const RowMajor gram = wide ? RowMajor(q * q.transpose()) : RowMajor(q.transpose() * q);
    const RowMajor identity = RowMajor::Identity(gram.rows(), gram.cols());
    CHECK((gram - gain * gain * identity).cwiseAbs().maxCoeff() < 1e-12);
    const RowMajor r = wide ? RowMajor(q * m.transpose() / gain) : RowMajor(q.transpose() * m / gain);
    for (Eigen::Index i = 0; i < r.rows(); ++i) {
      CHECK(r(i, i) > 0.0);
      for (Eigen::Index j = 0; j < i; ++j) CHECK(std::abs(r(i, j)) < 1e-12);
    }
  }
}

TEST_CASE("orthogonal_initialize: every layer orthogonal with its gain, biases zero, the same bits for the same seed") {
  using Net = sac::nn::Mlp<3, 2, sac::nn::Hidden<16, 8>, double, sac::nn::Tanh>;
  sac::Rng init(1);
  Net a(init, 4), b(init, 4);
  sac::Rng rng_a(5), rng_b(5);
  sac::nn::orthogonal_initialize(a, rng_a, std::sqrt(2.0), 0.01);
  sac::nn::orthogonal_initialize(b, rng_b, std::sqrt(2.0), 0.01);
  CHECK(sac::nn::bitwise_equal(a.parameters(), b.parameters()));
  const auto w0 = a.weight<0>();  // 16 x 3: orthonormal columns times sqrt 2
  CHECK((w0.transpose() * w0 - 2.0 * Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-12);
  const auto w1 = a.weight<1>();  // 8 x 16: orthonormal rows times sqrt 2
  CHECK((w1 * w1.transpose() - 2.0 * Eigen::Matrix<double, 8, 8>::Identity()).cwiseAbs().maxCoeff() < 1e-12);
  const auto w2 = a.weight<2>();  // 2 x 8: the head, gain 0.01
  CHECK((w2 * w2.transpose() - 1e-4 * Eigen::Matrix2d::Identity()).cwiseAbs().maxCoeff() < 1e-15);
  CHECK(a.bias<0>().isZero(0.0));
  CHECK(a.bias<1>().isZero(0.0));
  CHECK(a.bias<2>().isZero(0.0));
  sac::Rng other(6);
  sac::nn::orthogonal_initialize(b, other, std::sqrt(2.0), 0.01);
  CHECK_FALSE(sac::nn::bitwise_equal(a.parameters(), b.parameters()));
}

}  // namespace orthogonal_test
