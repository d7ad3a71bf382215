#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <span>
#include <utility>
#include <vector>
#if defined(__AVX512F__)
#include <immintrin.h>  // _mm512_reduce_add_ps, the reduction gemm_dot's sums are checked against
#endif

#include "../support/contract_throw.hpp"

import sac.nn;

namespace small_gemm_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::nn::Index;

std::vector<float> random_floats(std::size_t n, sac::Rng& rng) {
  std::vector<float> v(n);
  for (float& x : v) x = rng.normal_float();
  return v;
}

// gemm_broadcast against the same product summed in double, with B read through (bk, bn).
void check_product(Index m, Index k, Index n, bool b_transposed, std::uint64_t seed) {
  sac::Rng rng(seed);
  const Index lda = m + 16;  // a leading dimension larger than m
  const std::vector<float> a = random_floats(std::size_t(lda * k), rng);
  const std::vector<float> b = random_floats(std::size_t(k * n), rng);
  const Index bk = b_transposed ? n : 1, bn = b_transposed ? 1 : k;
  std::vector<float> c(std::size_t(m * n) + 1, 7.0f);  // one guard entry past the end
  sac::nn::gemm_broadcast(m, a.data(), lda, b.data(), bk, bn, k, c.data(), n);
  double worst = 0;
  for (Index j = 0; j < n; ++j) {
    for (Index i = 0; i < m; ++i) {
      double sum = 0, scale = 0;
      for (Index kk = 0; kk < k; ++kk) {
        const double term = double(a[std::size_t(kk * lda + i)]) * double(b[std::size_t(kk * bk + j * bn)]);
        sum += term;
        scale += std::abs(term);
      }
      worst = std::max(worst, std::abs(double(c[std::size_t(j * m + i)]) - sum) / (scale + 1e-30));
    }
  }
  INFO("m " << m << " k " << k << " n " << n << (b_transposed ? " (B transposed)" : ""));
  CHECK(worst < 1e-6);                       // float rounding of a sum of k terms, relative to sum |terms|
  CHECK(c[std::size_t(m * n)] == 7.0f);      // nothing written past C
}
}  // namespace

TEST_CASE("gemm_broadcast computes A B for every panel and block shape") {
  if (!sac::nn::small_gemm_available) {
    MESSAGE("built without AVX-512: the tiled kernels are not used");
    return;
  }
  std::uint64_t seed = 1;
  for (Index m : {16, 32, 48, 64, 80, 128, 176}) {  // 64-row panels and every 16/32/48 rest
    for (Index k : {0, 1, 3, 64, 100, 300}) {  // 300: two passes over k
      // full blocks of 6 and every narrower rest; on AVX2, B is packed where a pass's B holds over
      // 8192 floats, so 97 to 102 columns at k 100 or 300 take every rest through the packed path too
      for (Index n : {0, 1, 2, 3, 4, 5, 6, 7, 13, 97, 98, 99, 100, 101, 102}) {
        check_product(m, k, n, false, seed++);
        check_product(m, k, n, true, seed++);
      }
    }
  }
}

TEST_CASE("gemm_broadcast gives each column the same bits however the columns are split") {
  if (!sac::nn::small_gemm_available) return;
  sac::Rng rng(3);
  const Index m = 64, k = 64, n = 100;
  const std::vector<float> a = random_floats(std::size_t(m * k), rng);
  const std::vector<float> b = random_floats(std::size_t(k * n), rng);
  std::vector<float> whole(std::size_t(m * n)), parts(std::size_t(m * n));
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, whole.data(), n);
  const Index split = 37;  // blocks of 6 fall differently in the two parts
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, parts.data(), split);
  sac::nn::gemm_broadcast(m, a.data(), m, b.data() + split * k, 1, k, k, parts.data() + split * m, n - split);
  bool same = true;
  for (std::size_t i = 0; i < whole.size(); ++i) same = same && std::bit_cast<std::uint32_t>(whole[i]) == std::bit_cast<std::uint32_t>(parts[i]);
  CHECK(same);
  // and a different B gives different bits (the comparison can fail)
  std::vector<float> b2 = b;
  b2[5] += 1.0f;
  sac::nn::gemm_broadcast(m, a.data(), m, b2.data(), 1, k, k, parts.data(), n);
  CHECK(std::bit_cast<std::uint32_t>(parts[0]) != std::bit_cast<std::uint32_t>(whole[0]));
}

TEST_CASE("to_column_major transposes the storage order exactly") {
  // every path: whole 16 x 16 blocks (four 8 x 8 on AVX2; 24 x 16 takes AVX2's 8 x 8 loop),
  // permutes for 2 to 8 columns, edge blocks at the right
  // (17, 23 columns), at the bottom (dW of an input layer: 3, 4, 23 rows) and at both, vectors
  for (auto [rows, cols] : {std::pair<Index, Index>{64, 64}, {16, 32}, {32, 48}, {48, 16}, {24, 16}, {64, 3}, {256, 3},
                            {256, 4}, {16, 2}, {32, 5}, {48, 6}, {16, 7}, {32, 8}, {256, 17}, {32, 9}, {32, 23}, {3, 256},
                            {4, 256}, {23, 256}, {17, 40}, {5, 7}, {2, 64}, {16, 1}, {1, 20}, {1, 1}}) {
    std::vector<float> in(std::size_t(rows * cols)), out(std::size_t(rows * cols));
    for (std::size_t i = 0; i < in.size(); ++i) in[i] = float(i);
    sac::nn::to_column_major(rows, cols, in.data(), out.data());
    bool exact = true;
    for (Index i = 0; i < rows; ++i) {
      for (Index j = 0; j < cols; ++j) exact = exact && out[std::size_t(j * rows + i)] == in[std::size_t(i * cols + j)];
    }
    INFO(rows << " x " << cols);
    CHECK(exact);
  }
}

TEST_CASE("to_column_major_rows writes its rows' entries of the copy and leaves the others") {
  for (auto [rows, cols, first, count] : {std::array<Index, 4>{256, 256, 0, 128}, {256, 256, 128, 128}, {64, 32, 16, 32},
                                          {32, 48, 0, 32}, {48, 16, 32, 16}, {16, 16, 0, 0}}) {
    std::vector<float> in(std::size_t(rows * cols)), out(std::size_t(rows * cols), -1.0f);
    for (std::size_t i = 0; i < in.size(); ++i) in[i] = float(i);
    sac::nn::to_column_major_rows(rows, cols, in.data(), out.data(), first, count);
    bool exact = true;
    for (Index i = 0; i < rows; ++i) {
      const bool written = i >= first && i < first + count;
      for (Index j = 0; j < cols; ++j) {
        exact = exact && out[std::size_t(j * rows + i)] == (written ? in[std::size_t(i * cols + j)] : -1.0f);
      }
    }
    INFO(rows << " x " << cols << ", rows " << first << " + " << count);
    CHECK(exact);
  }
  // two ranges that cover the rows give to_column_major's copy
  std::vector<float> in(64 * 48), whole(in.size()), halves(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = float(i) * 0.5f;
  sac::nn::to_column_major(64, 48, in.data(), whole.data());
  sac::nn::to_column_major_rows(64, 48, in.data(), halves.data(), 32, 32);
  sac::nn::to_column_major_rows(64, 48, in.data(), halves.data(), 0, 32);
  CHECK(whole == halves);
  sac::test::ThrowOnContract guard;
  CHECK_THROWS_AS(sac::nn::to_column_major_rows(64, 48, in.data(), halves.data(), 8, 16), sac::test::ContractBroken);
  CHECK_THROWS_AS(sac::nn::to_column_major_rows(64, 48, in.data(), halves.data(), 48, 32), sac::test::ContractBroken);
  CHECK_THROWS_AS(sac::nn::to_column_major_rows(24, 48, in.data(), halves.data(), 0, 16), sac::test::ContractBroken);
}

TEST_CASE("column_sums gives the bits of Eigen's rowwise().sum(), which another order of the same sums does not") {
  // strips of 256, 128, 64, 32 and 16 rows (m = 496 takes all five); columns around the groups of four
  std::size_t orders_differ = 0;
  for (Index m : {16, 64, 256, 496, 512}) {
    for (Index n : {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 100, 255, 256, 257}) {
      sac::Rng rng(std::uint64_t(m * 1000 + n));
      std::vector<float> c = random_floats(std::size_t(m * n) + 1, rng);  // never empty: Eigen's map of n = 0 columns offsets its pointer
      for (std::size_t i = 0; i < c.size(); i += 7) c[i] *= 1000.0f;  // magnitudes far apart: the order shows in the bits
      std::vector<float> out(std::size_t(m) + 1, 7.0f);  // one guard entry past the end
      sac::nn::column_sums(m, c.data(), n, out.data());
      const Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic>> cm(c.data(), m, n);
      const Eigen::VectorXf eigen = cm.rowwise().sum();
      bool same = true;
      for (Index i = 0; i < m; ++i) {
        same = same && std::bit_cast<std::uint32_t>(out[std::size_t(i)]) == std::bit_cast<std::uint32_t>(eigen(i));
        float plain = 0;  // left to right: another order
        for (Index j = 0; j < n; ++j) plain += c[std::size_t(j * m + i)];
        orders_differ += std::bit_cast<std::uint32_t>(plain) != std::bit_cast<std::uint32_t>(eigen(i)) ? 1 : 0;
      }
      INFO(m << " x " << n);
      CHECK(same);
      CHECK(out[std::size_t(m)] == 7.0f);
    }
  }
  CHECK(orders_differ > 1000);  // the check above can tell one order of the sums from another
  // at a layer's own type: a fixed-row Map, as LinearKernel::backward_parameters sees dy
  sac::Rng rng(3);
  sac::AlignedBuffer<float> c(256 * 300);  // the maps' 64-byte alignment
  for (float& x : c.span()) x = rng.normal_float();
  const sac::nn::ConstBatchMap<256, float> dy = sac::nn::batch_map<256>(std::as_const(c).data(), 300);
  const Eigen::Matrix<float, 256, 1> eigen = dy.rowwise().sum();
  std::vector<float> out(256);
  sac::nn::column_sums(256, c.data(), 300, out.data());
  CHECK(sac::nn::bitwise_equal(std::span<const float>(out), std::span<const float>(eigen.data(), 256)));
}

// A head's product W x (W m x k row-major, as a layer stores it; x k x n) by `kernel(w, x, kc, c)`
// against Eigen's general product, kc being the depth of Eigen's passes over k: checks that every
// entry has Eigen's bits and that C's guard entry past the end is untouched, and counts in
// `plain_differs` the entries that one chain over k (another order) would have got wrong.
template <class Kernel>
void check_head_product(Index m, Index k, Index n, Kernel kernel, std::size_t& plain_differs) {
  sac::Rng rng(std::uint64_t(m * 100000 + k * 1000 + n));
  const std::vector<float> w = random_floats(std::size_t(m * k), rng);
  const std::vector<float> x = random_floats(std::size_t(k * n), rng);
  const Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> wm(w.data(), m, k);
  const Eigen::Map<const Eigen::MatrixXf> xm(x.data(), k, n);
  Eigen::MatrixXf eigen(m, n);
  eigen.noalias() = wm * xm;
  std::vector<float> c(std::size_t(m * n) + 1, 7.0f);  // one guard entry past the end
  Index kc = k, mc = m, nc = n;
  Eigen::internal::computeProductBlockingSizes<float, float, 1>(kc, mc, nc, Index{1});
  kernel(w, x, kc, c.data());
  std::size_t wrong = 0;
  for (Index i = 0; i < m * n; ++i) {
    wrong += std::bit_cast<std::uint32_t>(c[std::size_t(i)]) != std::bit_cast<std::uint32_t>(eigen.data()[i]) ? 1 : 0;
    float plain = 0;  // one chain over k: another order
    for (Index kk = 0; kk < k; ++kk) plain = std::fma(w[std::size_t((i % m) * k + kk)], x[std::size_t((i / m) * k + kk)], plain);
    plain_differs += std::bit_cast<std::uint32_t>(plain) != std::bit_cast<std::uint32_t>(eigen.data()[i]) ? 1 : 0;
  }
  INFO(m << " x " << k << " x " << n << " (Eigen's passes over k: " << kc << ")");
  CHECK(wrong == 0);
  CHECK(c[std::size_t(m * n)] == 7.0f);
}

TEST_CASE("gemm_few_rows gives the bits of Eigen's product W x for heads of 4, 8 and 12 rows") {
  if (!sac::nn::head_gemm_available) return;
  // k from the hidden widths to 1000 and 2000 (where Eigen splits k into passes), n around the
  // groups of four (tails of 1 to 3 columns) and past 12 (blocks of 12, 8 and 4 columns)
  std::size_t plain_differs = 0;
  for (Index m : {4, 8, 12}) {
    for (Index k : {16, 17, 64, 100, 256, 512, 1000, 2000}) {
      for (Index n : {2, 3, 4, 5, 7, 8, 12, 13, 16, 20, 24, 27, 32, 100, 256}) {
        check_head_product(m, k, n, [m, k, n](const std::vector<float>& w, const std::vector<float>& x, Index kc, float* c) {
          std::vector<float> columns(std::size_t(m * k));
          sac::nn::to_column_major(m, k, w.data(), columns.data());
          sac::nn::gemm_few_rows(m, columns.data(), x.data(), k, c, n, kc);
        }, plain_differs);
      }
    }
  }
  CHECK(plain_differs > 10000);  // the check can tell Eigen's order from another
}

TEST_CASE("gemm_under_four_rows gives the bits of Eigen's product W x for heads of 2 and 3 rows") {
  if (!sac::nn::head_gemm_available) return;
  // k with every remainder modulo 16 and 4 (Eigen's 16-lane steps, then 4-lane steps, then single
  // k), up to 2000 (passes over k), n around the groups of four (tails of 1 to 3 columns)
  std::size_t plain_differs = 0;
  for (Index m : {2, 3}) {
    for (Index k : {16, 17, 18, 20, 23, 36, 64, 100, 256, 300, 512, 777, 2000}) {
      for (Index n : {2, 3, 4, 5, 7, 8, 13, 32, 100, 256, 257}) {
        check_head_product(m, k, n, [m, k, n](const std::vector<float>& w, const std::vector<float>& x, Index kc, float* c) {
          sac::nn::gemm_under_four_rows(m, w.data(), x.data(), k, c, n, kc);  // W as it is
        }, plain_differs);
      }
    }
  }
  CHECK(plain_differs > 3000);  // the check can tell Eigen's order from another
}

// A float Mlp at hidden 64 or 256 runs every layer through the tiled kernels once the batch
// reaches Sequential::tiled_batch (the input layer's forward and backward on copies, the hidden
// layer, the output layer's backward), and the forward through Eigen below it; the double Mlp
// runs through Eigen. Same parameters and inputs: outputs, parameter gradients and input gradients
// agree to float rounding. A batch of 300 makes the weight gradients' k (the batch) take two passes.
template <int H, int In = 4, int Out = 2>
void check_float_mlp_against_double(Index batch) {
  using FloatNet = sac::nn::Mlp<In, Out, sac::nn::Hidden<H, H>, float>;
  using DoubleNet = sac::nn::Mlp<In, Out, sac::nn::Hidden<H, H>, double>;
  sac::Rng rng(11);
  FloatNet f(rng, batch);
  DoubleNet d(rng, batch);
  for (std::size_t i = 0; i < FloatNet::parameter_count; ++i) d.parameters()[i] = double(f.parameters()[i]);
  sac::nn::Batch<In, float> x(In, batch);
  sac::nn::Batch<Out, float> dy(Out, batch);
  for (Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal_float();
  for (Index i = 0; i < dy.size(); ++i) dy.data()[i] = rng.normal_float();
  const sac::nn::Batch<Out, float> yf = f.forward(x);
  const sac::nn::Batch<Out, double> yd = d.forward(x.template cast<double>());
  const sac::nn::Batch<In, float> dxf = f.backward_with_input(dy);
  const sac::nn::Batch<In, double> dxd = d.backward_with_input(dy.template cast<double>());
  // the largest difference relative to the largest entry (entries near zero come from cancellation)
  auto worst = [](const auto* a, const auto* b, std::size_t n) {
    double diff = 0, size = 0;
    for (std::size_t i = 0; i < n; ++i) {
      diff = std::max(diff, std::abs(double(a[i]) - double(b[i])));
      size = std::max(size, std::abs(double(b[i])));
    }
    return diff / size;
  };
  INFO("inputs " << In << " hidden " << H << " outputs " << Out << " batch " << batch);
  CHECK(worst(yf.data(), yd.data(), std::size_t(yf.size())) < 1e-5);
  CHECK(worst(dxf.data(), dxd.data(), std::size_t(dxf.size())) < 1e-5);
  CHECK(worst(f.gradients().data(), d.gradients().data(), FloatNet::parameter_count) < 1e-5);
  CHECK(yd.cwiseAbs().maxCoeff() > 0.01);  // a real output, not zeros
  std::size_t nonzero = 0;
  for (double g : d.gradients()) nonzero += g != 0.0 ? 1 : 0;
  CHECK(nonzero > FloatNet::parameter_count / 20);  // real gradients, not dead ReLUs everywhere
}

TEST_CASE("float Mlps (tiled kernels) agree with double Mlps (Eigen) at hidden 64 and 256, on both sides of tiled_batch") {
  using Net = sac::nn::Mlp<4, 2, sac::nn::Hidden<64, 64>, float>;
  for (Index batch : {Index{1}, Net::tiled_batch - 1, Net::tiled_batch, Index{100}, Index{300}}) {
    check_float_mlp_against_double<64>(batch);
    check_float_mlp_against_double<256>(batch);
    check_float_mlp_against_double<256, 23>(batch);  // a HalfCheetah critic's input: gathers, 23-row dot products
    check_float_mlp_against_double<256, 17, 12>(batch);  // a HalfCheetah policy: its head through gemm_few_rows
  }
}

// A head alone (one Dense layer of In inputs) against Eigen's W x + b computed here.
template <int Out, int In = 256>
void check_head_against_eigen(Index batch) {
  using Net = sac::nn::Sequential<float, sac::nn::Relu, sac::nn::Dense<In, Out>>;
  sac::Rng rng(std::uint64_t(Out * 1000 + batch));
  Net net(rng, batch);
  sac::nn::Batch<In, float> x(In, batch);
  for (Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal_float();
  const sac::nn::Batch<Out, float> y = net.forward(x);
  sac::nn::Batch<Out, float> eigen(Out, batch);
  eigen.noalias() = net.template weight<0>() * x;
  for (Index j = 0; j < batch; ++j) eigen.col(j) += net.template bias<0>();
  INFO("outputs " << Out << " inputs " << In << " batch " << batch);
  CHECK(sac::nn::bitwise_equal(std::span<const float>(y.data(), std::size_t(y.size())),
                               std::span<const float>(eigen.data(), std::size_t(eigen.size()))));
}

TEST_CASE("a head of 1, 2, 4 or 12 outputs keeps the bits of Eigen's W x + b at every batch") {
  // Sequential stages W column-major for gemm_few_rows from tiled_batch columns on; Eigen's
  // product serves below. The same bits either way, and the same as Eigen's here. A critic's
  // one-output head goes through gemm_dot at every batch, in the bits of Eigen's matrix-vector
  // product (which Eigen takes from two columns on); one of 2 outputs through gemm_under_four_rows
  // on W as it is, in the bits of Eigen's general product.
  for (Index batch : {Index{2}, Index{31}, Index{32}, Index{33}, Index{100}, Index{256}, Index{257}}) {
    check_head_against_eigen<12>(batch);
    check_head_against_eigen<4>(batch);
    check_head_against_eigen<1>(batch);
    check_head_against_eigen<1, 64>(batch);
    check_head_against_eigen<2>(batch);
    check_head_against_eigen<2, 64>(batch);
  }
}

// Each entry of C is the chain c = fma(A(i, k), B(k, j), c) from c = 0, k in increasing order:
// the same bits as std::fma in a scalar loop, also when k takes several passes (k > 256).
TEST_CASE("gemm_broadcast gives each entry the bits of a scalar fma chain over k, across passes over k") {
  if (!sac::nn::small_gemm_available) return;
  sac::Rng rng(21);
  for (auto [m, k, n] : {std::array<Index, 3>{64, 256, 7}, {80, 257, 6}, {32, 600, 13}, {256, 1024, 3}, {16, 5, 1}}) {
    const std::vector<float> a = random_floats(std::size_t(m * k), rng);
    const std::vector<float> b = random_floats(std::size_t(k * n), rng);
    std::vector<float> c(std::size_t(m * n));
    sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, c.data(), n);
    std::size_t mismatches = 0;
    for (Index j = 0; j < n; ++j) {
      for (Index i = 0; i < m; ++i) {
        float chain = 0.0f;
        for (Index kk = 0; kk < k; ++kk) chain = std::fma(a[std::size_t(kk * m + i)], b[std::size_t(j * k + kk)], chain);
        mismatches += std::bit_cast<std::uint32_t>(chain) != std::bit_cast<std::uint32_t>(c[std::size_t(j * m + i)]) ? 1 : 0;
      }
    }
    INFO("m " << m << " k " << k << " n " << n);
    CHECK(mismatches == 0);
  }
}

TEST_CASE("gemm_broadcast's epilogue gives the bits of adding the bias and applying ReLU afterwards") {
  if (!sac::nn::small_gemm_available) return;
  sac::Rng rng(5);
  const Index m = 80, k = 64, n = 13;  // a 64-row panel and a 16-row rest, whose bias starts at row 64
  const std::vector<float> a = random_floats(std::size_t(m * k), rng);
  const std::vector<float> b = random_floats(std::size_t(k * n), rng);
  const std::vector<float> bias = random_floats(std::size_t(m), rng);
  sac::nn::Batch<sac::nn::dynamic, float> plain(m, n), fused_bias(m, n), fused_relu(m, n);
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, plain.data(), n);
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, fused_bias.data(), n, {.bias = bias.data()});
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, fused_relu.data(), n, {.bias = bias.data(), .relu = true});
  const Eigen::Map<const Eigen::VectorXf> bias_vector(bias.data(), m);
  sac::nn::Batch<sac::nn::dynamic, float> expected = plain.colwise() + bias_vector;
  auto same_bits = [](const auto& x, const auto& y) {
    for (Index i = 0; i < x.size(); ++i) {
      if (std::bit_cast<std::uint32_t>(x.data()[i]) != std::bit_cast<std::uint32_t>(y.data()[i])) return false;
    }
    return true;
  };
  CHECK(same_bits(fused_bias, expected));
  expected = expected.cwiseMax(0.0f);
  CHECK(same_bits(fused_relu, expected));
  CHECK((fused_relu.array() == 0.0f).count() > 0);  // ReLU did cut some entries
  CHECK((fused_relu.array() > 0.0f).count() > 0);
}

TEST_CASE("gemm_broadcast's mask epilogue gives the bits of Relu::backward afterwards, by column or through a column list") {
  if (!sac::nn::small_gemm_available) return;
  sac::Rng rng(8);
  const Index m = 80, k = 300, n = 13, y_cols = 20;  // two passes over k: the mask applies on the last one only
  const std::vector<float> a = random_floats(std::size_t(m * k), rng);
  const std::vector<float> b = random_floats(std::size_t(k * n), rng);
  sac::nn::Batch<sac::nn::dynamic, float> y(m, y_cols);
  for (Index i = 0; i < y.size(); ++i) y.data()[i] = rng.normal_float();
  y(3, 0) = 0.0f;  // not > 0: masked
  y(4, 1) = std::nanf("");  // NaN: masked, as Relu::backward's select does
  y(70, 2) = -0.0f;
  std::vector<Index> columns(static_cast<std::size_t>(n));
  for (Index j = 0; j < n; ++j) columns[std::size_t(j)] = (7 * j + 3) % y_cols;
  sac::nn::Batch<sac::nn::dynamic, float> plain(m, n), by_column(m, n), listed(m, n);
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, plain.data(), n);
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, by_column.data(), n, {.mask = y.data()});
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, k, listed.data(), n, {.mask = y.data(), .mask_columns = columns.data()});
  sac::nn::Batch<sac::nn::dynamic, float> expected = plain, expected_listed = plain;
  sac::nn::Relu::backward(expected, y.leftCols(n));
  for (Index j = 0; j < n; ++j) sac::nn::Relu::backward(expected_listed.col(j), y.col(columns[std::size_t(j)]));
  auto same_bits = [](const auto& x, const auto& e) {
    for (Index i = 0; i < x.size(); ++i) {
      if (std::bit_cast<std::uint32_t>(x.data()[i]) != std::bit_cast<std::uint32_t>(e.data()[i])) return false;
    }
    return true;
  };
  CHECK(same_bits(by_column, expected));
  CHECK(same_bits(listed, expected_listed));
  CHECK(by_column(3, 0) == 0.0f);
  CHECK(by_column(4, 1) == 0.0f);
  CHECK((by_column.array() == 0.0f).count() > m * n / 4);  // about half the entries cut
  CHECK((by_column.array() != 0.0f).count() > m * n / 4);
  CHECK_FALSE(same_bits(listed, expected));  // the column list does change which entries are cut
  sac::nn::Batch<sac::nn::dynamic, float> empty_k(m, n);  // k = 0: the mask still applies to the zeros
  sac::nn::gemm_broadcast(m, a.data(), m, b.data(), 1, k, 0, empty_k.data(), n, {.mask = y.data()});
  CHECK((empty_k.array() == 0.0f).all());
}

TEST_CASE("gemm_dot computes A^T B for narrow outputs") {
  if (!sac::nn::small_gemm_available) return;
  sac::Rng rng(9);
  for (Index m : {1, 3, 4, 7, 15}) {
    for (Index k : {16, 64, 128}) {
      for (Index n : {0, 1, 5, 100}) {
        const std::vector<float> a = random_floats(std::size_t(k * m), rng);
        const std::vector<float> b = random_floats(std::size_t(k * n), rng);
        std::vector<float> c(std::size_t(m * n) + 1, 7.0f);
        sac::nn::gemm_dot(m, a.data(), b.data(), k, c.data(), n);
        double worst = 0;
        for (Index j = 0; j < n; ++j) {
          for (Index i = 0; i < m; ++i) {
            double sum = 0, scale = 0;
            for (Index kk = 0; kk < k; ++kk) {
              const double term = double(a[std::size_t(i * k + kk)]) * double(b[std::size_t(j * k + kk)]);
              sum += term;
              scale += std::abs(term);
            }
            worst = std::max(worst, std::abs(double(c[std::size_t(j * m + i)]) - sum) / scale);
          }
        }
        INFO("m " << m << " k " << k << " n " << n);
        CHECK(worst < 1e-6);
        CHECK(c[std::size_t(m * n)] == 7.0f);
      }
    }
  }
}

// gemm_dot runs eight rows side by side (the last 1-7 in a narrower block) and, on AVX-512, keeps
// B's column in registers when k is 64 or 256: every entry must still be the documented chain,
// simd_lanes lane sums by fused multiply-adds over k in order from +0, the fixed reduction and + 0,
// or act's output would depend on the layer's width and height.
TEST_CASE("gemm_dot gives each entry the bits of its lane fma chains and the fixed reduction, for every row block and k") {
  if (!sac::nn::small_gemm_available) return;
  constexpr int lanes = sac::nn::simd_lanes;
  // Eigen's predux: on AVX-512 as the intrinsic computes it; on AVX2 the 128-bit halves added
  // (lane i + lane i + 4), then lanes i + 2, then 0 + 1, written out here.
  const auto reduce = [](const float* l) {
#if defined(__AVX512F__)
    return _mm512_reduce_add_ps(_mm512_load_ps(l));
#else
    const float h[4] = {l[0] + l[4], l[1] + l[5], l[2] + l[6], l[3] + l[7]};
    return (h[0] + h[2]) + (h[1] + h[3]);
#endif
  };
  sac::Rng rng(12);
  for (auto [m, k, n] : {std::array<Index, 3>{256, 256, 1}, {2, 256, 1}, {12, 64, 3}, {23, 16, 2}, {9, 512, 1}, {64, 64, 5}, {15, 128, 2}}) {
    const std::vector<float> a = random_floats(std::size_t(k * m), rng);
    const std::vector<float> b = random_floats(std::size_t(k * n), rng);
    std::vector<float> c(std::size_t(m * n));
    sac::nn::gemm_dot(m, a.data(), b.data(), k, c.data(), n);
    std::size_t mismatches = 0;
    for (Index j = 0; j < n; ++j) {
      for (Index i = 0; i < m; ++i) {
        alignas(64) float sums[lanes < 8 ? 8 : lanes] = {};  // (a build without AVX2 returned above)
        for (Index l = 0; l < lanes; ++l) {
          sums[l] = 0.0f;
          for (Index kk = l; kk < k; kk += lanes) sums[l] = std::fma(a[std::size_t(i * k + kk)], b[std::size_t(j * k + kk)], sums[l]);
        }
        const float expected = 0.0f + reduce(sums);
        mismatches += std::bit_cast<std::uint32_t>(expected) != std::bit_cast<std::uint32_t>(c[std::size_t(j * m + i)]) ? 1 : 0;
      }
    }
    INFO("m " << m << " k " << k << " n " << n);
    CHECK(mismatches == 0);
  }
}

// gemm_dot serves act's single column (W x, W row-major) and a critic's one-output head over a
// batch (x^T w, the columns of x as rows): Eigen computes both with its row-major matrix-vector
// product, and gemm_dot must give its bits. The zero cases differ from a plain product's chain:
// with b = 0 and A < 0 every product is -0, which a chain started by a product would keep and Eigen's turns into +0.
TEST_CASE("gemm_dot gives the bits of Eigen's matrix-vector product, signed zeros included") {
  if (!sac::nn::small_gemm_available) return;
  sac::Rng rng(31);
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  for (auto [m, k] : {std::array<Index, 2>{2, 64}, {8, 256}, {9, 16}, {100, 64}, {257, 256}, {3, 512}}) {
    for (int zeros = 0; zeros < 2; ++zeros) {
      RowMajor a(m, k);  // gemm_dot's A (k x m column-major) is this row-major m x k matrix
      Eigen::VectorXf b(k);
      for (Index i = 0; i < a.size(); ++i) a.data()[i] = zeros != 0 ? -1.0f - rng.uniform_float() : rng.normal_float();
      for (Index i = 0; i < k; ++i) b(i) = zeros != 0 ? 0.0f : rng.normal_float();
      Eigen::VectorXf eigen(m), dots(m);
      eigen.noalias() = a * b;  // general_matrix_vector_product<RowMajor>
      sac::nn::gemm_dot(m, a.data(), b.data(), k, dots.data(), 1);
      // the other orientation, as a critic's head: one row w (1 x k) times the m columns of a^T
      Eigen::Matrix<float, 1, Eigen::Dynamic> eigen_head(1, m), head(1, m);
      const Eigen::Matrix<float, 1, Eigen::Dynamic> w = b.transpose();
      const Eigen::MatrixXf columns = a.transpose();  // k x m, column-major: the batch
      eigen_head.noalias() = w * columns;
      sac::nn::gemm_dot(m, columns.data(), w.data(), k, head.data(), 1);
      INFO("m " << m << " k " << k << " zeros " << zeros);
      CHECK(sac::nn::bitwise_equal(std::span<const float>(dots.data(), std::size_t(m)), std::span<const float>(eigen.data(), std::size_t(m))));
      CHECK(sac::nn::bitwise_equal(std::span<const float>(head.data(), std::size_t(m)), std::span<const float>(eigen_head.data(), std::size_t(m))));
      if (zeros != 0) CHECK(!std::signbit(dots(0)));  // Eigen's +0, not the products' -0
    }
  }
}

// to_lane_columns puts column kk = w t + l of a rows x cols W (w = simd_lanes, 16 on AVX-512 and
// 8 on AVX2) at out + l lane_stride + t rows, and says whether W is finite.
TEST_CASE("to_lane_columns stores W's columns lane by lane and tells whether W is finite") {
  if (!sac::nn::lane_gemv_available) return;
  sac::Rng rng(41);
  for (auto [rows, cols] : {std::array<Index, 2>{16, 16}, {48, 32}, {256, 256}, {64, 512}}) {
    const Index ls = sac::nn::lane_stride(rows, cols);
    constexpr Index w_lanes = sac::nn::simd_lanes;
    CHECK(ls == cols / w_lanes * rows + 16);
    CHECK(sac::nn::lane_columns_size(rows, cols) == w_lanes * ls);
    std::vector<float> w = random_floats(std::size_t(rows * cols), rng), out(std::size_t(w_lanes * ls) + 1, 7.0f);
    CHECK(sac::nn::to_lane_columns(rows, cols, w.data(), out.data()));
    bool same = true;
    for (Index kk = 0; kk < cols; ++kk) {
      for (Index i = 0; i < rows; ++i) same = same && out[std::size_t((kk % w_lanes) * ls + kk / w_lanes * rows + i)] == w[std::size_t(i * cols + kk)];
    }
    INFO("rows " << rows << " cols " << cols);
    CHECK(same);
    CHECK(out[std::size_t(w_lanes * ls)] == 7.0f);  // nothing written past the copy
    for (const float bad : {std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                            std::numeric_limits<float>::quiet_NaN()}) {
      std::vector<float> v = w;
      v[v.size() / 3] = bad;
      CHECK_FALSE(sac::nn::to_lane_columns(rows, cols, v.data(), out.data()));
    }
    std::vector<float> big = w;
    big[0] = std::numeric_limits<float>::max();  // the largest finite entry still counts as finite
    big[1] = std::numeric_limits<float>::denorm_min();
    CHECK(sac::nn::to_lane_columns(rows, cols, big.data(), out.data()));
  }
}

// gemm_lanes skips the columns that zero inputs multiply and must still give gemm_dot's bits
// (Eigen's matrix-vector product): at every share of zeros, both signs of zero among the inputs,
// NaN and infinite inputs, W all negative with every input zero (where the products are -0 and
// gemm_dot's entries +0), and more than 7/8 nonzero (gemm_dot itself serves).
TEST_CASE("gemm_lanes gives gemm_dot's bits whatever share of the inputs is zero") {
  if (!sac::nn::lane_gemv_available) return;
  sac::Rng rng(43);
  for (auto [m, k] : {std::array<Index, 2>{16, 16}, {64, 64}, {256, 256}, {48, 80}, {512, 512}, {272, 1024}, {80, 256}}) {
    std::vector<float> w = random_floats(std::size_t(m * k), rng), lanes(std::size_t(sac::nn::lane_columns_size(m, k)));
    for (const double zero_share : {0.0, 0.1, 0.3, 0.5, 0.9, 1.0}) {
      for (int special = 0; special < 4; ++special) {
        std::vector<float> x(static_cast<std::size_t>(k));
        for (float& v : x) v = rng.uniform_double() < zero_share ? (rng.uniform_double() < 0.5 ? 0.0f : -0.0f) : rng.normal_float();
        std::vector<float> a = w;
        if (special == 1) x[std::size_t(k / 2)] = std::numeric_limits<float>::quiet_NaN();
        if (special == 2) x[std::size_t(k - 1)] = std::numeric_limits<float>::infinity();
        if (special == 3) {
          for (float& v : a) v = -1.0f - std::abs(v);
        }
        REQUIRE(sac::nn::to_lane_columns(m, k, a.data(), lanes.data()));
        std::vector<float> dots(static_cast<std::size_t>(m)), skipped(static_cast<std::size_t>(m) + 1, 7.0f);  // one guard entry past the end
        sac::nn::gemm_dot(m, a.data(), x.data(), k, dots.data(), 1);
        sac::nn::gemm_lanes(m, lanes.data(), a.data(), x.data(), k, skipped.data());
        INFO("m " << m << " k " << k << " zeros " << zero_share << " special " << special);
        CHECK(sac::nn::bitwise_equal(std::span<const float>(skipped.data(), std::size_t(m)), std::span<const float>(dots)));
        CHECK(skipped[std::size_t(m)] == 7.0f);
        if (special == 3 && zero_share == 1.0) CHECK(!std::signbit(skipped[0]));  // +0, as gemm_dot's
      }
    }
  }
}

namespace {
// The float a bfloat16 stands for.
float from_bf16(std::uint16_t h) { return std::bit_cast<float>(std::uint32_t(h) << 16); }
// |c - sum over kk < k of bf16(a(kk)) bf16(b(kk))|, the products of the rounded operands summed in
// double, relative to the sum of the products' magnitudes: a float sum of those exact products
// stays well within 1e-6 of it.
template <class A, class B>
double rounded_sum_error(float c, Index k, A a, B b) {
  double sum = 0, scale = 0;
  for (Index kk = 0; kk < k; ++kk) {
    const double term = double(from_bf16(sac::nn::to_bf16(a(kk)))) * double(from_bf16(sac::nn::to_bf16(b(kk))));
    sum += term;
    scale += std::abs(term);
  }
  return std::abs(double(c) - sum) / (scale + 1e-30);
}
}  // namespace

TEST_CASE("nonzero_rows marks the rows with an entry other than +-0, NaN and infinity included; gather_rows gathers them in order") {
  // Whole vectors (16 rows, or 8 on AVX2), words, and neither.
  for (const Index m : {Index{16}, Index{64}, Index{80}, Index{256}, Index{8}, Index{24}, Index{7}, Index{100}}) {
    for (const Index n : {Index{1}, Index{9}, Index{40}}) {
      CAPTURE(m);
      CAPTURE(n);
      std::vector<float> y(std::size_t(m * n), 0.0f);
      std::vector<bool> expected(std::size_t(m), false);
      sac::Rng rng(std::uint64_t(m * 100 + n));
      for (Index i = 0; i < m; ++i) {
        const std::uint64_t kind = rng.next_u64() % 6;  // 0-1: all zeros (some -0), 2: one entry in the last column, 3: NaN, 4: inf, 5: many
        const Index last = n - 1;
        if (kind == 1) {
          for (Index j = 0; j < n; j += 2) y[std::size_t(j * m + i)] = -0.0f;
        } else if (kind == 2) {
          y[std::size_t(last * m + i)] = 1e-40f;  // a subnormal is not zero
        } else if (kind == 3) {
          y[std::size_t(last * m + i)] = std::numeric_limits<float>::quiet_NaN();
        } else if (kind == 4) {
          y[std::size_t(i % n * m + i)] = -std::numeric_limits<float>::infinity();
        } else if (kind == 5) {
          for (Index j = 0; j < n; ++j) y[std::size_t(j * m + i)] = rng.normal_float();
        }
        expected[std::size_t(i)] = kind >= 2;
      }
      std::vector<std::uint64_t> rows(std::size_t(sac::nn::row_set_words(m)), ~std::uint64_t{0});  // cleared by the call
      const Index count = sac::nn::nonzero_rows(m, y.data(), n, rows.data());
      Index want = 0;
      for (Index i = 0; i < m; ++i) {
        CHECK(sac::nn::in_row_set(rows.data(), i) == expected[std::size_t(i)]);
        want += expected[std::size_t(i)] ? 1 : 0;
      }
      CHECK(count == want);
      if (m % 64 != 0) CHECK((rows.back() >> (m % 64)) == 0);  // no bit past the last row
      std::vector<float> gathered(std::size_t(count * n) + 1, 7.0f);  // one float past the end: left alone
      sac::nn::gather_rows(m, y.data(), n, rows.data(), count, gathered.data());
      for (Index j = 0; j < n; ++j) {
        Index t = 0;
        for (Index i = 0; i < m; ++i) {
          if (!expected[std::size_t(i)]) continue;
          CHECK(std::bit_cast<std::uint32_t>(gathered[std::size_t(j * count + t)]) == std::bit_cast<std::uint32_t>(y[std::size_t(j * m + i)]));
          ++t;
        }
      }
      CHECK(gathered.back() == 7.0f);
    }
  }
  // every row nonzero in the first column: the count is m (the scan stops early) and the set full
  std::vector<float> full(256 * 64, 0.0f);
  std::fill_n(full.begin(), 256, 1.0f);
  std::vector<std::uint64_t> rows(4);
  CHECK(sac::nn::nonzero_rows(256, full.data(), 64, rows.data()) == 256);
  for (std::uint64_t w : rows) CHECK(w == ~std::uint64_t{0});
  CHECK(sac::nn::nonzero_rows(256, full.data() + 256, 63, rows.data()) == 0);  // the other columns: all zero
}

TEST_CASE("all_finite is false for any NaN or infinity, true for finite values (subnormals, zeros, the largest)") {
  std::vector<float> v{0.0f, -0.0f, 1e-45f, -std::numeric_limits<float>::max(), std::numeric_limits<float>::max(), 3.0f, -2.5f};
  for (int extra = 0; extra < 40; ++extra) v.push_back(float(extra) - 20.0f);  // past a vector's length
  CHECK(sac::nn::all_finite(v.data(), Index(v.size())));
  CHECK(sac::nn::all_finite(v.data(), 0));
  for (const float bad : {std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
                          std::numeric_limits<float>::quiet_NaN(), -std::numeric_limits<float>::quiet_NaN()}) {
    for (const std::size_t at : {std::size_t{0}, std::size_t{5}, v.size() - 1}) {
      std::vector<float> w = v;
      w[at] = bad;
      CHECK_FALSE(sac::nn::all_finite(w.data(), Index(w.size())));
      CHECK(sac::nn::all_finite(w.data(), Index(at)));  // the entries before it
    }
  }
}

TEST_CASE("to_bf16 rounds to nearest with ties to even, quiets NaNs and flushes subnormals") {
  using sac::nn::to_bf16;
  CHECK(to_bf16(1.0f) == 0x3f80);
  CHECK(to_bf16(-2.0f) == 0xc000);
  CHECK(to_bf16(1.0f + 0x1p-8f) == 0x3f80);         // halfway between 1 and 1 + 2^-7: to the even one, 1
  CHECK(to_bf16(1.0f + 3 * 0x1p-8f) == 0x3f82);     // halfway between 1 + 2^-7 and 1 + 2^-6: to the even one, up
  CHECK(to_bf16(1.0f + 0x1p-8f + 0x1p-20f) == 0x3f81);  // just above halfway: up
  CHECK(to_bf16(3.4028235e38f) == 0x7f80);          // the largest float rounds to infinity
  CHECK(to_bf16(-INFINITY) == 0xff80);
  CHECK(to_bf16(std::bit_cast<float>(0x7f800001u)) == 0x7fc0);  // a signalling NaN comes out quiet
  CHECK(to_bf16(std::bit_cast<float>(0x00000001u)) == 0x0000);  // the smallest subnormal: zero
  CHECK(to_bf16(std::bit_cast<float>(0x807fffffu)) == 0x8000);  // the largest negative subnormal: -0
  CHECK(to_bf16(1.17549435e-38f) == 0x0080);        // the smallest normal stays
}

TEST_CASE("to_bf16_pairs, interleave_bf16 and interleave_bf16_columns give to_bf16's bits, in the vector loop and its tail") {
  sac::Rng rng(21);
  std::vector<float> u = random_floats(97, rng), v = random_floats(97, rng);
  // special values among them, in the vector part and in the tail
  const std::array<std::uint32_t, 6> special{0x7f800001u, 0xff800000u, 0x00000003u, 0x80400000u, 0x3f808000u, 0x3f818000u};
  for (std::size_t i = 0; i < special.size(); ++i) {
    u[3 + 17 * i] = std::bit_cast<float>(special[i]);
    v[5 + 13 * i] = std::bit_cast<float>(special[i]);
  }
  for (Index n : {0, 2, 16, 30, 32, 34, 64, 96}) {
    std::vector<std::uint32_t> pairs(std::size_t(n / 2) + 1, 0xdeadbeefu);
    sac::nn::to_bf16_pairs(u.data(), n, pairs.data());
    for (Index p = 0; p < n / 2; ++p) {
      CHECK(pairs[std::size_t(p)] == (std::uint32_t(sac::nn::to_bf16(u[std::size_t(2 * p)])) |
                                      std::uint32_t(sac::nn::to_bf16(u[std::size_t(2 * p + 1)])) << 16));
    }
    CHECK(pairs[std::size_t(n / 2)] == 0xdeadbeefu);  // nothing written past the pairs
  }
  for (Index n : {0, 1, 15, 16, 17, 33, 97}) {
    std::vector<std::uint32_t> both(std::size_t(n) + 1, 0xdeadbeefu), alone(std::size_t(n) + 1, 0xdeadbeefu);
    sac::nn::interleave_bf16(u.data(), v.data(), n, both.data());
    sac::nn::interleave_bf16(u.data(), nullptr, n, alone.data());
    for (Index i = 0; i < n; ++i) {
      const std::uint32_t lo = sac::nn::to_bf16(u[std::size_t(i)]), hi = sac::nn::to_bf16(v[std::size_t(i)]);
      CHECK(both[std::size_t(i)] == (lo | hi << 16));
      CHECK(alone[std::size_t(i)] == lo);
    }
    CHECK(both[std::size_t(n)] == 0xdeadbeefu);
    CHECK(alone[std::size_t(n)] == 0xdeadbeefu);
  }
  // down a 16 x 5 column-major matrix: columns (0, 1), (2, 3), then 4 alone
  std::vector<std::uint32_t> columns(3 * 16 + 1, 0xdeadbeefu);
  sac::nn::interleave_bf16_columns(16, 5, u.data(), columns.data());
  for (std::size_t q = 0; q < 3; ++q) {
    for (std::size_t i = 0; i < 16; ++i) {
      const std::uint32_t lo = sac::nn::to_bf16(u[2 * q * 16 + i]), hi = q < 2 ? sac::nn::to_bf16(u[(2 * q + 1) * 16 + i]) : 0u;
      CHECK(columns[q * 16 + i] == (lo | hi << 16));
    }
  }
  CHECK(columns[3 * 16] == 0xdeadbeefu);
}

namespace {
// gemm_bf16 on A (m x k, column-major) and B (k x n, column-major) made into pairs as Sequential
// makes them, against the product of the rounded operands summed in double. Returns C.
std::vector<float> check_bf16_product(Index m, Index k, Index n, std::uint64_t seed, sac::nn::GemmEpilogue e = {}) {
  sac::Rng rng(seed);
  const Index kp = (k + 1) / 2;  // an odd k: the last pair's high halves are 0
  const std::vector<float> a = random_floats(std::size_t(m * k), rng), b = random_floats(std::size_t(k * n), rng);
  std::vector<std::uint32_t> ap(std::size_t(m * kp)), bp(std::size_t(kp * n));
  sac::nn::interleave_bf16_columns(m, k, a.data(), ap.data());  // A's columns 2p and 2p + 1: the layout of W's copy for the forward
  for (Index j = 0; j < n; ++j) {  // B's columns as pairs along k (its column j, padded to an even length)
    std::vector<float> col(std::size_t(2 * kp), 0.0f);
    std::copy(b.begin() + j * k, b.begin() + (j + 1) * k, col.begin());
    sac::nn::to_bf16_pairs(col.data(), 2 * kp, bp.data() + j * kp);
  }
  std::vector<float> c(std::size_t(m * n) + 1, 7.0f);
  sac::nn::gemm_bf16(m, ap.data(), m, bp.data(), 1, kp, kp, c.data(), n, e);
  if (e.bias == nullptr && !e.relu && e.mask == nullptr) {
    double worst = 0;
    for (Index j = 0; j < n; ++j) {
      for (Index i = 0; i < m; ++i) {
        worst = std::max(worst, rounded_sum_error(c[std::size_t(j * m + i)], k, [&](Index kk) { return a[std::size_t(kk * m + i)]; },
                                                  [&](Index kk) { return b[std::size_t(j * k + kk)]; }));
      }
    }
    INFO("m " << m << " k " << k << " n " << n);
    CHECK(worst < 1e-6);  // float sums of exact products of the rounded operands
  }
  CHECK(c[std::size_t(m * n)] == 7.0f);  // nothing written past C
  return c;
}
}  // namespace

TEST_CASE("gemm_bf16 computes the product of the bfloat16-rounded operands for every panel and block shape") {
  if (!sac::nn::bf16_gemm_available) {
    MESSAGE("built without AVX512-BF16: gemm_bf16 is not used");
    return;
  }
  std::uint64_t seed = 100;
  for (Index m : {16, 32, 48, 64, 80, 176}) {
    for (Index k : {0, 1, 2, 7, 64, 256, 300, 600}) {  // 600: three passes of 128 pairs
      for (Index n : {1, 5, 6, 7, 13}) (void)check_bf16_product(m, k, n, seed++);
    }
  }
}

// The forward's pairs straight from W (Sequential's load, pack_forward_pairs) must be the words
// of the column-major copy's interleave_bf16_columns, on the register path (16 x 32 blocks) and
// entry by entry, with NaNs, subnormals, ties and infinities among the entries.
TEST_CASE("interleave_bf16_row_major gives interleave_bf16_columns' words of the column-major copy") {
  sac::Rng rng(17);
  for (auto [rows, cols] : {std::array<Index, 2>{256, 256}, {64, 64}, {128, 64}, {64, 128}, {16, 32}, {48, 96}, {32, 33}, {17, 5}, {3, 7}, {1, 1}, {0, 4}}) {
    std::vector<float> a = random_floats(std::size_t(rows * cols), rng);
    const std::array<float, 6> specials{std::numeric_limits<float>::quiet_NaN(), -std::numeric_limits<float>::infinity(), 1e-40f, -0.0f,
                                        std::bit_cast<float>(0x3f808000u), std::bit_cast<float>(0x3f818000u)};  // ties to even down and up
    for (std::size_t s = 0; s < specials.size() && !a.empty(); ++s) a[(s * 7919u) % a.size()] = specials[s];
    std::vector<float> columns(a.size());
    sac::nn::to_column_major(rows, cols, a.data(), columns.data());
    const std::size_t words = std::size_t(rows * ((cols + 1) / 2));
    std::vector<std::uint32_t> expected(words + 1, 0xdeadbeefu), direct(words + 1, 0xdeadbeefu);
    sac::nn::interleave_bf16_columns(rows, cols, columns.data(), expected.data());
    sac::nn::interleave_bf16_row_major(rows, cols, a.data(), direct.data());
    INFO("rows " << rows << " cols " << cols);
    CHECK(direct == expected);
    CHECK(direct[words] == 0xdeadbeefu);  // nothing written past the pairs
  }
}

// gemm_dot_bf16 (act's single state with bfloat16 products) runs 16 rows side by side, then 8,
// then 1-7, keeps B's column in registers when kp is 32 or 128 and masks a last partial vector
// otherwise: every entry must be the sum of the rounded operands' products, with the bits it has
// alone, and words of zeros appended to a row must leave it as it is (each lane's chain is the
// same on the register path and the general one).
TEST_CASE("gemm_dot_bf16 computes the products of the rounded operands, each entry the same chain whatever the rows and kp") {
  if (!sac::nn::bf16_gemm_available) return;
  std::uint64_t seed = 300;
  for (auto [m, kp, n] : {std::array<Index, 3>{256, 128, 1}, {64, 32, 2}, {23, 128, 1}, {31, 40, 1}, {16, 8, 3}, {9, 1, 1}, {7, 100, 2}}) {
    sac::Rng rng(seed++);
    const Index k = 2 * kp;
    const std::vector<float> a = random_floats(std::size_t(m * k), rng), b = random_floats(std::size_t(k * n), rng);
    std::vector<std::uint32_t> ap(std::size_t(m * kp)), bp(std::size_t(kp * n));
    sac::nn::to_bf16_pairs(a.data(), m * k, ap.data());  // row-major A: row i's pairs at i kp
    sac::nn::to_bf16_pairs(b.data(), k * n, bp.data());
    std::vector<float> c(std::size_t(m * n) + 1, 7.0f);
    sac::nn::gemm_dot_bf16(m, ap.data(), bp.data(), kp, c.data(), n);
    CHECK(c[std::size_t(m * n)] == 7.0f);  // nothing written past C
    double worst = 0;
    std::size_t alone_differs = 0, padded_differs = 0;
    // every row padded with 16 words of zeros: kp + 16 takes the general path
    const Index kq = kp + 16;
    std::vector<std::uint32_t> aq(std::size_t(m * kq), 0u), bq(std::size_t(kq * n), 0u);
    for (Index i = 0; i < m; ++i) std::copy(ap.begin() + i * kp, ap.begin() + (i + 1) * kp, aq.begin() + i * kq);
    for (Index j = 0; j < n; ++j) std::copy(bp.begin() + j * kp, bp.begin() + (j + 1) * kp, bq.begin() + j * kq);
    std::vector<float> padded(std::size_t(m * n));
    sac::nn::gemm_dot_bf16(m, aq.data(), bq.data(), kq, padded.data(), n);
    for (Index j = 0; j < n; ++j) {
      for (Index i = 0; i < m; ++i) {
        const float got = c[std::size_t(j * m + i)];
        worst = std::max(worst, rounded_sum_error(got, k, [&](Index kk) { return a[std::size_t(i * k + kk)]; },
                                                  [&](Index kk) { return b[std::size_t(j * k + kk)]; }));
        float alone = 0;
        sac::nn::gemm_dot_bf16(1, ap.data() + i * kp, bp.data() + j * kp, kp, &alone, 1);
        alone_differs += std::bit_cast<std::uint32_t>(alone) != std::bit_cast<std::uint32_t>(got) ? 1 : 0;
        padded_differs += std::bit_cast<std::uint32_t>(padded[std::size_t(j * m + i)]) != std::bit_cast<std::uint32_t>(got) ? 1 : 0;
      }
    }
    INFO("m " << m << " kp " << kp << " n " << n);
    CHECK(worst < 1e-6);
    CHECK(alone_differs == 0);
    CHECK(padded_differs == 0);
  }
}

TEST_CASE("gemm_bf16 is not the float product: the operands are rounded") {
  if (!sac::nn::bf16_gemm_available) return;
  sac::Rng rng(5);
  const std::vector<float> a = random_floats(16 * 2, rng), b = random_floats(2, rng);
  std::vector<std::uint32_t> ap(16), bp(1);
  sac::nn::interleave_bf16(a.data(), a.data() + 16, 16, ap.data());
  sac::nn::to_bf16_pairs(b.data(), 2, bp.data());
  std::array<float, 16> c{}, exact{};
  sac::nn::gemm_bf16(16, ap.data(), 16, bp.data(), 1, 1, 1, c.data(), 1);
  sac::nn::gemm_broadcast(16, a.data(), 16, b.data(), 1, 2, 2, exact.data(), 1);
  int differ = 0;
  for (int i = 0; i < 16; ++i) differ += c[std::size_t(i)] != exact[std::size_t(i)];
  CHECK(differ > 8);  // normal draws carry 24 bits, bfloat16 8: nearly every entry moves
}

TEST_CASE("gemm_bf16 gives each column the same bits however the columns are split, and its epilogue the bits of applying it afterwards") {
  if (!sac::nn::bf16_gemm_available) return;
  const Index m = 64, k = 256, n = 37;
  const std::vector<float> whole = check_bf16_product(m, k, n, 77);
  // The same operands, columns 0..15 and 16..36 in two calls: check_bf16_product rebuilds them from the seed.
  sac::Rng rng(77);
  const std::vector<float> a = random_floats(std::size_t(m * k), rng), b = random_floats(std::size_t(k * n), rng);
  std::vector<std::uint32_t> ap(std::size_t(m * k / 2)), bp(std::size_t(k / 2 * n));
  sac::nn::interleave_bf16_columns(m, k, a.data(), ap.data());
  for (Index j = 0; j < n; ++j) sac::nn::to_bf16_pairs(b.data() + j * k, k, bp.data() + j * k / 2);
  std::vector<float> split(std::size_t(m * n));
  sac::nn::gemm_bf16(m, ap.data(), m, bp.data(), 1, k / 2, k / 2, split.data(), 16);
  sac::nn::gemm_bf16(m, ap.data(), m, bp.data() + 16 * k / 2, 1, k / 2, k / 2, split.data() + 16 * m, n - 16);
  CHECK(std::memcmp(split.data(), whole.data(), split.size() * sizeof(float)) == 0);

  std::vector<float> bias(static_cast<std::size_t>(m));
  for (float& x : bias) x = rng.normal_float();
  std::vector<float> fused(std::size_t(m * n)), masked(std::size_t(m * n));
  sac::nn::gemm_bf16(m, ap.data(), m, bp.data(), 1, k / 2, k / 2, fused.data(), n, {.bias = bias.data(), .relu = true});
  sac::nn::gemm_bf16(m, ap.data(), m, bp.data(), 1, k / 2, k / 2, masked.data(), n, {.mask = fused.data()});
  int zeros = 0;
  for (Index j = 0; j < n; ++j) {
    for (Index i = 0; i < m; ++i) {
      const std::size_t at = std::size_t(j * m + i);
      const float v = whole[at] + bias[std::size_t(i)], r = 0.0f > v ? 0.0f : v;
      CHECK(std::bit_cast<std::uint32_t>(fused[at]) == std::bit_cast<std::uint32_t>(r));
      CHECK(std::bit_cast<std::uint32_t>(masked[at]) == std::bit_cast<std::uint32_t>(r > 0.0f ? whole[at] : 0.0f));
      zeros += r == 0.0f;
    }
  }
  CHECK(zeros > m * n / 4);  // the ReLU and the mask had work to do
}

}  // namespace small_gemm_test
