#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "../support/contract_throw.hpp"
#include "../support/gradcheck.hpp"

import sac.nn;

namespace linear_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::nn::Batch;

template <int In, int Out>
void check_linear_gradients(int batch, std::uint64_t seed) {
  sac::Rng rng(seed);
  sac::nn::Linear<In, Out, double> layer(rng);
  Batch<In, double> x(In, batch);
  Batch<Out, double> c(Out, batch);  // L = sum(c .* y), so dL/dy = c
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal_double();
  for (Eigen::Index i = 0; i < c.size(); ++i) c.data()[i] = rng.normal_double();
  Batch<Out, double> y(Out, batch);
  Batch<In, double> dx(In, batch);
  layer.forward(x, y);
  layer.backward(x, c, dx);
  const std::vector<double> analytic(layer.gradients().begin(), layer.gradients().end());
  REQUIRE(analytic.data() != layer.parameters().data());  // two distinct computations

  auto loss = [&] {
    layer.forward(x, y);
    return (c.array() * y.array()).sum();
  };
  // The loss is linear in every entry, so central differences have no truncation error and a
  // large step keeps rounding noise (eps |L| / h) far below the tolerance.
  const double h = 1e-3;
  const sac::test::GradCheck params = sac::test::check_gradient(layer.parameters(), analytic, loss, h);
  CHECK(params.checked == layer.parameter_count);
  CHECK(params.max_rel_error < 1e-8);
  CHECK(params.max_abs_numeric > 0.0);

  const std::vector<double> analytic_dx(dx.data(), dx.data() + dx.size());
  INFO("Linear<" << In << ", " << Out << "> batch " << batch);
  const sac::test::GradCheck input =
      sac::test::check_gradient(std::span<double>(x.data(), std::size_t(x.size())), analytic_dx, loss, h);
  CHECK(input.max_rel_error < 1e-8);

  // The checker itself catches a wrong gradient: scale one entry by 1%.
  std::vector<double> wrong = analytic;
  wrong[0] *= 1.01;
  wrong[0] += 1e-3;
  CHECK(sac::test::check_gradient(layer.parameters(), wrong, loss, h).max_rel_error > 1e-4);
}
}  // namespace

TEST_CASE("Linear forward is W x + b, with PyTorch's weight layout") {
  sac::Rng rng(0);
  sac::nn::Linear<2, 3, double> layer(rng);
  layer.weight() << 1, 2, 3, 4, 5, 6;  // rows of W (PyTorch's [out, in])
  layer.bias() << 0.5, -0.5, 1;
  CHECK(layer.parameters()[1] == 2.0);  // row-major: W[0][1] is the second number
  CHECK(layer.parameters()[6] == 0.5);  // bias after the weights
  Batch<2, double> x(2, 2);
  x << 1, 0, 0, 1;  // columns e1, e2
  Batch<3, double> y(3, 2);
  layer.forward(x, y);
  CHECK(y(0, 0) == 1.5);
  CHECK(y(1, 0) == 2.5);
  CHECK(y(2, 0) == 6.0);
  CHECK(y(0, 1) == 2.5);
  CHECK(y(2, 1) == 7.0);
}

TEST_CASE("Linear initialisation is PyTorch's U(-1/sqrt(In), 1/sqrt(In)) for W and b") {
  sac::Rng rng(1);
  sac::nn::Linear<16, 64> layer(rng);
  const float bound = 1.0f / 4.0f;
  float lo = 1, hi = -1;
  for (float p : layer.parameters()) {
    lo = std::min(lo, p);
    hi = std::max(hi, p);
  }
  CHECK(lo >= -bound);
  CHECK(hi < bound);
  CHECK(lo < -0.9f * bound);  // the range is used, not a narrower one
  CHECK(hi > 0.9f * bound);
}

TEST_CASE("Linear gradients match central differences at odd sizes") {
  check_linear_gradients<1, 1>(1, 10);
  check_linear_gradients<3, 7>(5, 11);
  check_linear_gradients<7, 1>(3, 12);
  check_linear_gradients<17, 3>(17, 13);
  check_linear_gradients<1, 17>(7, 14);
}

TEST_CASE("backward_input leaves the parameter gradients untouched") {
  sac::Rng rng(2);
  sac::nn::Linear<3, 4, double> layer(rng);
  Batch<3, double> x = Batch<3, double>::Ones(3, 2);
  Batch<4, double> dy = Batch<4, double>::Ones(4, 2);
  Batch<3, double> dx(3, 2);
  layer.backward_input(dy, dx);
  for (double g : layer.gradients()) CHECK(g == 0.0);
  CHECK(dx(0, 0) == doctest::Approx(layer.weight().col(0).sum()));
}

namespace {
// LinearKernel's bfloat16 products against its float32 ones on the same operands: within
// bfloat16's rounding (8 significant bits per operand; 0.1-0.3% here), never equal, and the bias
// gradient (summed in float either way) bit for bit.
template <int In, int Out>
void check_bf16_kernel([[maybe_unused]] int n, [[maybe_unused]] std::uint64_t seed) {
  using K = sac::nn::LinearKernel<In, Out, float>;
  if constexpr (K::takes_bf16) {  // (the bfloat16 functions exist only where the layer takes them)
    using sac::nn::BatchMap;
    using sac::nn::ConstBatchMap;
    sac::Rng rng(seed);
    std::vector<float> p(K::parameter_count), g16(K::parameter_count), g32(K::parameter_count), w_columns(K::weight_count);
    for (float& v : p) v = rng.normal_float();
    const Batch<In, float> x = Batch<In, float>::Random(In, n);
    const Batch<Out, float> dy = Batch<Out, float>::Random(Out, n);
    const ConstBatchMap<In, float> xm(x.data(), In, n);
    const ConstBatchMap<Out, float> dym(dy.data(), Out, n);
    std::vector<std::uint32_t> w_pairs(K::pair_words), x_pairs(std::size_t(In) * std::size_t(n + 1) / 2),
        dy_pairs(std::size_t(Out) * std::size_t(n + 1) / 2);
    auto rel = [](const auto& a, const auto& b) { return double((a - b).norm() / b.norm()); };

    sac::nn::to_column_major(Out, In, p.data(), w_columns.data());
    K::pack_forward_pairs(p.data(), w_pairs.data());
    Batch<Out, float> y16(Out, n), y32(Out, n);
    K::template forward_bf16<sac::nn::Relu>(p.data(), w_pairs.data(), xm, x_pairs.data(), BatchMap<Out, float>(y16.data(), Out, n));
    K::template forward<sac::nn::Relu>(p.data(), w_columns.data(), xm, BatchMap<Out, float>(y32.data(), Out, n));
    CHECK(rel(y16, y32) < 0.01);
    CHECK(rel(y16, y32) > 0.0);

    K::backward_parameters_bf16(g16.data(), xm, dym, x_pairs.data(), dy_pairs.data());
    K::backward_parameters(g32.data(), xm, dym);
    const Eigen::Map<const Eigen::VectorXf> dw16(g16.data(), Eigen::Index(K::weight_count)), dw32(g32.data(), Eigen::Index(K::weight_count));
    CHECK(rel(dw16, dw32) < 0.01);
    CHECK(rel(dw16, dw32) > 0.0);
    CHECK(std::memcmp(g16.data() + K::weight_count, g32.data() + K::weight_count, sizeof(float) * Out) == 0);  // db

    Batch<In, float> dx16(In, n), dx32(In, n);
    K::pack_backward_pairs(p.data(), w_pairs.data());
    K::backward_input_relu_bf16(dym, BatchMap<In, float>(dx16.data(), In, n), x.data(), nullptr, w_pairs.data(), dy_pairs.data());
    K::backward_input_relu(p.data(), dym, BatchMap<In, float>(dx32.data(), In, n), x.data());
    CHECK(rel(dx16, dx32) < 0.01);
    CHECK(rel(dx16, dx32) > 0.0);

    // one column (act's state) by dot products on W's row-major pairs: float32's dot products
    // (forward with dots) to bfloat16's rounding
    std::vector<std::uint32_t> dot_pairs(K::pair_words);
    K::pack_dot_pairs(p.data(), dot_pairs.data());
    Batch<Out, float> one16(Out, 1), one32(Out, 1);
    const ConstBatchMap<In, float> x0(x.data(), In, 1);
    K::template forward_dots_bf16<sac::nn::Relu>(p.data(), dot_pairs.data(), x0, x_pairs.data(), BatchMap<Out, float>(one16.data(), Out, 1));
    K::template forward<sac::nn::Relu>(p.data(), nullptr, x0, BatchMap<Out, float>(one32.data(), Out, 1), true);
    CHECK(rel(one16, one32) < 0.01);
    CHECK(rel(one16, one32) > 0.0);
    // the batch's bfloat16 forward takes the same rounded products and adds them in another
    // order: its first column agrees to float rounding
    CHECK(rel(one16, y16.leftCols(1)) < 1e-5);
  }
}
}  // namespace

TEST_CASE("LinearKernel's bfloat16 products are float32's to bfloat16's rounding, at even and odd batches") {
  if (!sac::nn::LinearKernel<64, 64, float>::takes_bf16) {
    MESSAGE("built without AVX512-BF16: no layer takes bfloat16 products");
    return;
  }
  static_assert(!sac::nn::LinearKernel<4, 256, float>::takes_bf16 && !sac::nn::LinearKernel<256, 1, float>::takes_bf16 &&
                !sac::nn::LinearKernel<64, 64, double>::takes_bf16);  // input layers, heads and double stay as they are
  check_bf16_kernel<64, 64>(20, 1);
  check_bf16_kernel<256, 256>(256, 2);
  check_bf16_kernel<32, 64>(7, 3);    // an odd batch: the weight gradient's last pair is half empty
  check_bf16_kernel<256, 64>(33, 4);
}

namespace {
// LinearKernel's backward with a ZeroRowRoom against the same calls without one: dy has rows that
// are zero (+0 or -0) in every column, some at the edges of 16-row vectors and 64-row words; the
// products then run over the other rows, with the full products' bits (dW, db, dx and the
// gathered-column dx), unless x is not finite (the weight gradient takes the full product) or a
// left-out unit's row of W is not (that unit is kept).
template <int In, int Out>
void check_zero_rows([[maybe_unused]] int n, [[maybe_unused]] std::uint64_t seed) {
  using K = sac::nn::LinearKernel<In, Out, float>;
  if constexpr (K::skips_zero_rows) {
    using sac::nn::BatchMap;
    using sac::nn::ConstBatchMap;
    sac::Rng rng(seed);
    std::vector<float> p(K::parameter_count);
    for (float& v : p) v = rng.normal_float();
    Batch<In, float> x(In, n);  // a ReLU's output: about half zeros
    for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = std::max(rng.normal_float(), 0.0f);
    Batch<Out, float> dy(Out, n);
    for (Eigen::Index i = 0; i < dy.size(); ++i) dy.data()[i] = rng.normal_float();
    std::vector<bool> zero(Out, false);  // fewest_zero_rows of them and more
    for (const int o : {0, 1, 15, 16, Out / 2, Out - 1}) zero[std::size_t(o)] = true;
    for (int o = 40; o < 40 + int(K::fewest_zero_rows); ++o) zero[std::size_t(o)] = true;
    for (int o = 0; o < Out; ++o) {
      if (!zero[std::size_t(o)]) continue;
      for (int j = 0; j < n; ++j) dy(o, j) = j % 3 == 0 ? -0.0f : 0.0f;
    }
    dy(2, n - 1) = 0.0f;  // a single zero in a kept row
    std::vector<std::uint64_t> rows(std::size_t(sac::nn::row_set_words(Out)));
    std::vector<float> room_dy(std::size_t(Out) * std::size_t(n)), room_w(K::weight_count);
    sac::nn::ZeroRowRoom room{rows.data(), room_dy.data(), room_w.data()};
    auto same = [](const auto& a, const auto& b, std::size_t count) { return std::memcmp(a, b, sizeof(float) * count) == 0; };
    // room filled from d (cols columns) for a layer of weights w
    auto filled = [&](const float* w, const float* d, int cols) {
      K::leave_out_zero_rows(w, ConstBatchMap<Out, float>(d, Out, cols), room);
      return &room;
    };
    auto weight_gradients = [&](const Batch<In, float>& xs, const Batch<Out, float>& dys, bool with_room) {
      std::vector<float> g(K::parameter_count, 5.0f);  // every entry overwritten
      K::backward_parameters(g.data(), ConstBatchMap<In, float>(xs.data(), In, n), ConstBatchMap<Out, float>(dys.data(), Out, n),
                             with_room ? filled(p.data(), dys.data(), n) : nullptr);
      return g;
    };
    const std::vector<float> g_full = weight_gradients(x, dy, false), g_room = weight_gradients(x, dy, true);
    CHECK(same(g_full.data(), g_room.data(), g_full.size()));
    int zeros = 0;
    for (int o = 0; o < Out; ++o) {
      CHECK(sac::nn::in_row_set(rows.data(), o) == !zero[std::size_t(o)]);
      zeros += zero[std::size_t(o)] ? 1 : 0;
      if (zero[std::size_t(o)]) {
        for (int i = 0; i < In; ++i) CHECK(std::bit_cast<std::uint32_t>(g_room[std::size_t(o * In + i)]) == 0u);  // +0
      }
    }
    CHECK(room.kept == Out - zeros);  // the rows were left out
    CHECK(zeros > int(K::fewest_zero_rows));
    CHECK(room.source == dy.data());
    CHECK(room.columns == n);

    auto input_gradient = [&](const float* w, bool with_room, const std::vector<sac::nn::Index>* columns) {
      const int cols = columns != nullptr ? int(columns->size()) : n;
      Batch<Out, float> d(Out, cols);
      for (int j = 0; j < cols; ++j) d.col(j) = dy.col(columns != nullptr ? int((*columns)[std::size_t(j)]) : j);
      Batch<In, float> dx(In, cols);
      K::backward_input_relu(w, ConstBatchMap<Out, float>(d.data(), Out, cols), BatchMap<In, float>(dx.data(), In, cols), x.data(),
                             columns != nullptr ? columns->data() : nullptr, with_room ? filled(w, d.data(), cols) : nullptr);
      return dx;
    };
    const Batch<In, float> dx_full = input_gradient(p.data(), false, nullptr), dx_room = input_gradient(p.data(), true, nullptr);
    CHECK(same(dx_full.data(), dx_room.data(), std::size_t(dx_full.size())));
    CHECK(room.kept == Out - zeros);
    CHECK(dx_full.norm() > 0.0f);
    const std::vector<sac::nn::Index> columns{sac::nn::Index(n - 1), 0, 3};  // gathered columns, masked by x's listed columns
    const Batch<In, float> some_full = input_gradient(p.data(), false, &columns), some_room = input_gradient(p.data(), true, &columns);
    CHECK(same(some_full.data(), some_room.data(), std::size_t(some_full.size())));
    CHECK(same(some_room.col(1).data(), dx_room.col(0).data(), std::size_t(In)));
    CHECK(room.kept == Out - zeros);  // (row 2's zero is in column n - 1, among the gathered ones: still a kept row)
    CHECK(room.columns == 3);

    // a left-out unit's W row with an infinity: that unit is kept, and dx has the full product's NaNs
    std::vector<float> w_bad = p;
    w_bad[std::size_t(16 * In + 3)] = std::numeric_limits<float>::infinity();
    const Batch<In, float> bad_full = input_gradient(w_bad.data(), false, nullptr), bad_room = input_gradient(w_bad.data(), true, nullptr);
    CHECK(same(bad_full.data(), bad_room.data(), std::size_t(bad_full.size())));
    CHECK(sac::nn::in_row_set(rows.data(), 16));
    CHECK(room.kept == Out - zeros + 1);
    CHECK(bad_full.hasNaN());
    // ... and the weight gradient, with that unit kept, has the bits of the full product still
    std::vector<float> g_bad_w(K::parameter_count, 5.0f);
    K::backward_parameters(g_bad_w.data(), ConstBatchMap<In, float>(x.data(), In, n), ConstBatchMap<Out, float>(dy.data(), Out, n),
                           filled(w_bad.data(), dy.data(), n));
    CHECK(room.kept == Out - zeros + 1);
    CHECK(same(g_full.data(), g_bad_w.data(), g_full.size()));
    // x with an infinity: the weight gradient takes the full product (NaN in the zero rows' dW too)
    Batch<In, float> x_bad = x;
    x_bad(1, 2) = std::numeric_limits<float>::infinity();
    const std::vector<float> gb_full = weight_gradients(x_bad, dy, false), gb_room = weight_gradients(x_bad, dy, true);
    CHECK(same(gb_full.data(), gb_room.data(), gb_full.size()));
    CHECK(std::isnan(gb_full[std::size_t(0 * In + 1)]));  // row 0 of dy is zero: inf * 0
    // ... and so does a NaN in x's last entry (the check is read off the first kept unit's row of
    // dW, whose chains all meet x's bad entry)
    Batch<In, float> x_nan = x;
    x_nan(In - 1, n - 1) = std::numeric_limits<float>::quiet_NaN();
    const std::vector<float> gn_full = weight_gradients(x_nan, dy, false), gn_room = weight_gradients(x_nan, dy, true);
    CHECK(same(gn_full.data(), gn_room.data(), gn_full.size()));
    CHECK(std::isnan(gn_full[std::size_t(0 * In + In - 1)]));
    // finite x and dy whose sums overflow, in the first kept unit's row (the check fails: the full
    // product) and in a later one (the check passes: the kept rows' product), with the full bits
    for (const int big_row : {2, Out - 2}) {
      Batch<Out, float> dy_big = dy;
      REQUIRE(!zero[std::size_t(big_row)]);
      dy_big.row(big_row).setConstant(3.0e38f);
      const std::vector<float> go_full = weight_gradients(x, dy_big, false), go_room = weight_gradients(x, dy_big, true);
      CHECK(room.kept == Out - zeros);
      CHECK(same(go_full.data(), go_room.data(), go_full.size()));
      CHECK(std::isinf(*std::max_element(go_full.begin() + big_row * In, go_full.begin() + (big_row + 1) * In)));
    }
    // dy zero throughout: every row left out, dW = +0 and dx = +0
    const Batch<Out, float> dy_zero = Batch<Out, float>::Zero(Out, n);
    const std::vector<float> gz_full = weight_gradients(x, dy_zero, false), gz_room = weight_gradients(x, dy_zero, true);
    CHECK(room.kept == 0);
    CHECK(same(gz_full.data(), gz_room.data(), gz_full.size()));
    const std::vector<float> gzb_full = weight_gradients(x_bad, dy_zero, false), gzb_room = weight_gradients(x_bad, dy_zero, true);
    CHECK(room.kept == 0);  // no kept row to read x's finiteness off: x itself is read
    CHECK(same(gzb_full.data(), gzb_room.data(), gzb_full.size()));
    CHECK(std::isnan(gzb_full[std::size_t(5 * In + 1)]));
    Batch<In, float> dxz_full(In, n), dxz_room(In, n);
    K::backward_input_relu(p.data(), ConstBatchMap<Out, float>(dy_zero.data(), Out, n), BatchMap<In, float>(dxz_full.data(), In, n), x.data());
    K::backward_input_relu(p.data(), ConstBatchMap<Out, float>(dy_zero.data(), Out, n), BatchMap<In, float>(dxz_room.data(), In, n), x.data(),
                           nullptr, filled(p.data(), dy_zero.data(), n));
    CHECK(same(dxz_full.data(), dxz_room.data(), std::size_t(dxz_full.size())));
    // exactly fewest_zero_rows zero rows: left out; one fewer, or one of them with a W row not
    // finite: kept (room.kept = Out), and the full products
    for (const int zero_rows : {int(K::fewest_zero_rows), int(K::fewest_zero_rows) - 1}) {
      for (const bool bad_w : {false, true}) {
        Batch<Out, float> dy_some = Batch<Out, float>::Ones(Out, n);
        for (int o = 0; o < zero_rows; ++o) dy_some.row(3 * o).setZero();  // (3 o < Out: distinct rows, spread)
        std::vector<float> w = p;
        if (bad_w) w[std::size_t(3 * In)] = std::numeric_limits<float>::quiet_NaN();  // unit 3's W row
        (void)filled(w.data(), dy_some.data(), n);
        CHECK((room.kept < Out) == (zero_rows == int(K::fewest_zero_rows) && !bad_w));
      }
    }
    // a room filled from another dy is a contract violation
    sac::test::ThrowOnContract guard;
    (void)filled(p.data(), dy.data(), n);
    const Batch<Out, float> dy_copy = dy;
    std::vector<float> g_other(K::parameter_count);
    CHECK_THROWS_AS(K::backward_parameters(g_other.data(), ConstBatchMap<In, float>(x.data(), In, n),
                                           ConstBatchMap<Out, float>(dy_copy.data(), Out, n), &room),
                    sac::test::ContractBroken);
    // ... and so is an input gradient from a room without room for W's rows (a weight step's)
    sac::nn::ZeroRowRoom weight_room{rows.data(), room_dy.data(), nullptr};
    K::leave_out_zero_rows(p.data(), ConstBatchMap<Out, float>(dy.data(), Out, n), weight_room);
    REQUIRE(weight_room.kept < Out);
    Batch<In, float> dx_other(In, n);
    CHECK_THROWS_AS(K::backward_input_relu(p.data(), ConstBatchMap<Out, float>(dy.data(), Out, n),
                                           BatchMap<In, float>(dx_other.data(), In, n), x.data(), nullptr, &weight_room),
                    sac::test::ContractBroken);
  }
}
}  // namespace

TEST_CASE("LinearKernel's backward leaves out the rows of dy that are zero in every column, with the full products' bits") {
  if (!sac::nn::LinearKernel<128, 128, float>::skips_zero_rows) {
    MESSAGE("built without AVX-512 or AVX2: the backward's products run over every row (zero_row_skip_available)");
    return;
  }
  static_assert(!sac::nn::LinearKernel<3, 256, float>::skips_zero_rows && !sac::nn::LinearKernel<128, 128, double>::skips_zero_rows &&
                !sac::nn::LinearKernel<64, 64, float>::skips_zero_rows);  // input layers, double, and W too small to pay
  check_zero_rows<128, 128>(40, 1);
  check_zero_rows<256, 256>(256, 2);
  check_zero_rows<128, 144>(7, 3);   // Out not a multiple of 64: a partial last word
  check_zero_rows<512, 512>(33, 4);  // k over two passes of the tiled kernel
}

}  // namespace linear_test
