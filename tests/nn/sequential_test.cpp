#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "../support/contract_throw.hpp"
#include "../support/gradcheck.hpp"

import sac.nn;

namespace sequential_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::nn::Batch;
using sac::nn::Hidden;

template <int In, int Out, class H, class Act = sac::nn::Relu>
void check_mlp_gradients(int batch, std::uint64_t seed) {
  sac::Rng rng(seed);
  sac::nn::Mlp<In, Out, H, double, Act> net(rng, batch);
  Batch<In, double> x(In, batch);
  Batch<Out, double> c(Out, batch);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal_double();
  for (Eigen::Index i = 0; i < c.size(); ++i) c.data()[i] = rng.normal_double();
  (void)net.forward(x);
  const auto dx_view = net.backward_with_input(c);
  const std::vector<double> analytic_dx(dx_view.data(), dx_view.data() + dx_view.size());
  const std::vector<double> analytic(net.gradients().begin(), net.gradients().end());
  auto loss = [&] { return (c.array() * net.forward(x).array()).sum(); };

  const auto params = sac::test::check_gradient(net.parameters(), analytic, loss);
  CHECK(params.checked == net.parameter_count);
  CHECK(params.max_rel_error < 1e-6);
  CHECK(params.max_abs_numeric > 0.0);
  const auto input = sac::test::check_gradient(std::span<double>(x.data(), std::size_t(x.size())), analytic_dx, loss);
  CHECK(input.max_rel_error < 1e-6);
}
}  // namespace

TEST_CASE("Mlp sizes, parameter count and layout are the compile-time ones") {
  using Net = sac::nn::Mlp<3, 1, Hidden<256, 256>>;
  static_assert(Net::in == 3 && Net::out == 1 && Net::layer_count == 3);
  static_assert(Net::parameter_count == (3 * 256 + 256) + (256 * 256 + 256) + (256 + 1));
  static_assert(Net::offsets[1] == 3 * 256 + 256);
  static_assert(Net::macs_per_sample == 3 * 256 + 256 * 256 + 256);
  using Single = sac::nn::Mlp<4, 2, Hidden<>>;
  static_assert(Single::layer_count == 1 && Single::parameter_count == 10);
}

TEST_CASE("Mlp gradients (parameters and input) match central differences") {
  check_mlp_gradients<3, 1, Hidden<7, 17>>(5, 21);
  check_mlp_gradients<1, 3, Hidden<17>>(1, 22);
  check_mlp_gradients<7, 2, Hidden<3, 3, 3>>(17, 23);
  check_mlp_gradients<17, 7, Hidden<>>(3, 24);
  check_mlp_gradients<3, 2, Hidden<7, 7>, sac::nn::Tanh>(4, 25);
}

TEST_CASE("backward_input gives dL/dx and leaves the weight gradients alone") {
  sac::Rng rng(3);
  sac::nn::Mlp<4, 1, Hidden<8, 8>, double> net(rng, 6);
  Batch<4, double> x = Batch<4, double>::Random(4, 6);
  Batch<1, double> dy = Batch<1, double>::Ones(1, 6);
  (void)net.forward(x);
  const std::vector<double> dx_full = [&] {
    auto v = net.backward_with_input(dy);
    return std::vector<double>(v.data(), v.data() + v.size());
  }();
  const std::vector<double> grads(net.gradients().begin(), net.gradients().end());
  (void)net.forward(x);
  auto dx_only = net.backward_input(dy * 2.0);
  for (std::size_t i = 0; i < dx_full.size(); ++i) CHECK(dx_only.data()[i] == doctest::Approx(2.0 * dx_full[i]));
  CHECK(sac::nn::bitwise_equal(grads, net.gradients()));
}

TEST_CASE("the same seed gives bitwise-equal outputs and gradients; another seed differs") {
  sac::Rng r1(77), r2(77), r3(78);
  sac::nn::Mlp<3, 2, Hidden<64, 64>> a(r1, 32), b(r2, 32), c(r3, 32);
  CHECK(sac::nn::bitwise_equal(a.parameters(), b.parameters()));
  CHECK_FALSE(sac::nn::bitwise_equal(a.parameters(), c.parameters()));
  sac::Rng data(5);
  Batch<3> x(3, 32);
  Batch<2> dy(2, 32);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = data.normal_float();
  for (Eigen::Index i = 0; i < dy.size(); ++i) dy.data()[i] = data.normal_float();
  const auto ya = a.forward(x);
  const auto yb = b.forward(x);
  CHECK(sac::nn::bitwise_equal(std::span<const float>(ya.data(), 64), std::span<const float>(yb.data(), 64)));
  a.backward(dy);
  b.backward(dy);
  CHECK(sac::nn::bitwise_equal(a.gradients(), b.gradients()));
  CHECK(sac::nn::hash_bits(a.parameters()) == sac::nn::hash_bits(b.parameters()));
  CHECK(sac::nn::hash_bits(a.parameters()) != sac::nn::hash_bits(c.parameters()));
}

TEST_CASE("a copy is deep, a move leaves the source moved_from(), and a batch above max_batch is a contract violation") {
  sac::Rng rng(4);
  sac::nn::Mlp<2, 1, Hidden<4>> a(rng, 3);
  auto b = a;
  b.parameters()[0] += 1.0f;
  CHECK(a.parameters()[0] != b.parameters()[0]);
  sac::test::ThrowOnContract guard;
  Batch<2> too_big = Batch<2>::Zero(2, 4);
  CHECK_THROWS_AS((void)a.forward(too_big), sac::test::ContractBroken);
  // A move takes the storage: moved_from() says so (the agents refuse to act on such a network).
  CHECK_FALSE(a.moved_from());
  auto c = std::move(b);
  CHECK(b.moved_from());
  CHECK_FALSE(c.moved_from());
  b = a;
  CHECK_FALSE(b.moved_from());
}

TEST_CASE("512-wide layers compile, and their weight gradients match central differences") {
  sac::Rng rng(9);
  sac::nn::Mlp<3, 1, Hidden<512, 512>, double> net(rng, 4);
  Batch<3, double> x = Batch<3, double>::Random(3, 4);
  Batch<1, double> c = Batch<1, double>::Random(1, 4);
  (void)net.forward(x);
  net.backward(c);
  auto loss = [&] { return (c.array() * net.forward(x).array()).sum(); };
  // A spread of entries in the 512 x 512 layer (the one whose dW is written through a runtime-sized
  // view) and in the output layer.
  double worst = 0;
  int nonzero = 0;
  for (std::size_t k = 0; k < 40; ++k) {
    const std::size_t i = k < 30 ? net.offsets[1] + k * 8731 % (512 * 512) : net.offsets[2] + k * 37 % 512;
    const double analytic = net.gradients()[i];
    const double saved = net.parameters()[i];
    net.parameters()[i] = saved + 1e-6;
    const double up = loss();
    net.parameters()[i] = saved - 1e-6;
    const double down = loss();
    net.parameters()[i] = saved;
    const double numeric = (up - down) / 2e-6;
    worst = std::max(worst, std::abs(analytic - numeric) / std::max(1e-4, std::abs(analytic) + std::abs(numeric)));
    nonzero += analytic != 0.0 ? 1 : 0;
  }
  CHECK(worst < 1e-5);
  CHECK(nonzero > 10);  // the sampled entries are not all dead ReLUs
}

TEST_CASE("load_pair puts two batches side by side; each range's outputs are forward()'s bits") {
  sac::Rng rng(8);
  sac::nn::Mlp<3, 2, Hidden<24, 24>> paired(rng, 60), single = paired;
  using Net = sac::nn::Mlp<3, 2, Hidden<24, 24>>;
  static_assert(Net::pair_offset(20) == 32 && Net::pair_offset(32) == 32 && Net::pair_offset(1) == 16);
  sac::Rng data(3);
  Batch<3> x(3, 20), x2(3, 25);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = data.normal_float();
  for (Eigen::Index i = 0; i < x2.size(); ++i) x2.data()[i] = data.normal_float();
  paired.load_pair(x, x2);
  paired.forward_columns(32, 25);  // either order, or at once on two threads
  paired.forward_columns(0, 20);
  const Batch<2> y2 = single.forward(x2);
  const Batch<2> y = single.forward(x);
  const auto bits = [](const auto& m) { return std::span<const float>(m.data(), std::size_t(m.size())); };
  CHECK(sac::nn::bitwise_equal(bits(paired.output_columns(32, 25)), bits(y2)));
  CHECK(sac::nn::bitwise_equal(bits(paired.output()), bits(y)));  // the batch is the first one
  CHECK(paired.output().cols() == 20);
  sac::test::ThrowOnContract guard;
  CHECK_THROWS_AS(paired.load_pair(x, Batch<3>::Zero(3, 29)), sac::test::ContractBroken);  // 32 + 29 > 60
}

// At hidden 64 a batch of tiled_batch or more goes through the tiled kernel on a column-major copy
// of W made by load(); a smaller one through Eigen. The choice follows each loaded batch, so a pair
// with one batch on each side, and any split of a batch into ranges, gives forward()'s bits.
TEST_CASE("load_pair and split ranges keep forward()'s bits on both sides of tiled_batch") {
  using Net = sac::nn::Mlp<3, 2, Hidden<64, 64>>;
  sac::Rng rng(12);
  Net paired(rng, 120), single = paired;
  sac::Rng data(4);
  Batch<3> small(3, Net::tiled_batch - 12), large(3, Net::tiled_batch + 41);
  for (Eigen::Index i = 0; i < small.size(); ++i) small.data()[i] = data.normal_float();
  for (Eigen::Index i = 0; i < large.size(); ++i) large.data()[i] = data.normal_float();
  const auto bits = [](const auto& m) { return std::span<const float>(m.data(), std::size_t(m.size())); };
  const Batch<2> y_small = single.forward(small);
  const Batch<2> y_large = single.forward(large);
  for (bool large_first : {true, false}) {
    const Batch<3>& first = large_first ? large : small;
    const Batch<3>& second = large_first ? small : large;
    paired.load_pair(first, second);
    const Eigen::Index offset = Net::pair_offset(first.cols());
    paired.forward_columns(offset, second.cols());
    paired.forward_columns(16, first.cols() - 16);  // the first batch in two ranges
    paired.forward_columns(0, 16);
    CHECK(sac::nn::bitwise_equal(bits(paired.output()), bits(large_first ? y_large : y_small)));
    CHECK(sac::nn::bitwise_equal(bits(paired.output_columns(offset, second.cols())), bits(large_first ? y_small : y_large)));
  }
  // on AVX-512 the two paths differ in their last bits, so the comparisons above can fail: the
  // first 20 columns of the large batch, run as a batch of their own (Eigen), differ somewhere. (On
  // AVX2, Eigen's product of these shapes sums each entry in the tiled kernel's chain over k: the same bits.)
  const Batch<3> head = large.leftCols(20);
  const Batch<2> y_head = single.forward(head);
  if (sac::nn::simd_lanes == 16) CHECK_FALSE(sac::nn::bitwise_equal(bits(y_head), std::span<const float>(y_large.data(), 40)));
  CHECK((y_head - y_large.leftCols(20)).cwiseAbs().maxCoeff() < 1e-5f);
  // a range may not run past its own batch into the gap or the other batch
  sac::test::ThrowOnContract guard;
  paired.load_pair(large, small);
  CHECK_THROWS_AS(paired.forward_columns(0, large.cols() + 1), sac::test::ContractBroken);
}

// load() copies W for the tiled kernel each time, so a forward after a parameter change (an Adam
// step, a Polyak update, a checkpoint load) sees the new weights.
TEST_CASE("a forward after the parameters change uses the new weights, on both kernels") {
  using Net = sac::nn::Mlp<3, 2, Hidden<64, 64>>;
  for (Eigen::Index batch : {Net::tiled_batch - 1, Net::tiled_batch}) {
    sac::Rng rng(13);
    Net net(rng, batch), reference = net;
    Batch<3> x = Batch<3>::Ones(3, batch);
    const Batch<2> before = net.forward(x);
    for (float& p : net.parameters()) p *= 0.5f;
    for (float& p : reference.parameters()) p *= 0.5f;
    const Batch<2> after = net.forward(x);
    const Batch<2> fresh = reference.forward(x);  // a network that never ran with the old weights
    sac::nn::Mlp<3, 2, Hidden<64, 64>, double> exact(rng, batch);  // the new weights in double, through Eigen
    for (std::size_t i = 0; i < Net::parameter_count; ++i) exact.parameters()[i] = double(net.parameters()[i]);
    const Batch<2, double> expected = exact.forward(x.cast<double>());
    INFO("batch " << batch);
    CHECK((after - before).cwiseAbs().maxCoeff() > 1e-3f);
    CHECK((after.cast<double>() - expected).cwiseAbs().maxCoeff() < 1e-5);
    CHECK(sac::nn::bitwise_equal(std::span<const float>(after.data(), std::size_t(after.size())),
                                 std::span<const float>(fresh.data(), std::size_t(fresh.size()))));
  }
}

namespace {
// load() and load_pair() with a two-thread runner make the tiled batch's copies of W on both
// threads, each writing half of a layer's rows where they split into 16 x 16 blocks (hidden 64),
// the whole copy on one thread where they do not (hidden 48). After each change of the
// parameters, every forward gives the bits of a network that loads on one thread: a thread
// that left its half unwritten would leave the old weights in it.
template <class H>
void check_two_thread_staging() {
  using Net = sac::nn::Mlp<3, 2, H>;
  sac::Rng rng(21);
  Net net(rng, 2 * Net::tiled_batch + 32), reference = net;
  sac::PairRunner two(2);
  sac::Rng data(5);
  Batch<3> x(3, Net::tiled_batch + 3), x2(3, Net::tiled_batch);
  const auto bits = [](const auto& m) { return std::span<const float>(m.data(), std::size_t(m.size())); };
  for (int round = 0; round < 3; ++round) {
    for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = data.normal_float();
    for (Eigen::Index i = 0; i < x2.size(); ++i) x2.data()[i] = data.normal_float();
    for (std::size_t i = 0; i < Net::parameter_count; ++i) {  // a step that moves every entry, as Adam's does
      const float step = 0.01f * data.normal_float();
      net.parameters()[i] += step;
      reference.parameters()[i] += step;
    }
    INFO("round " << round);
    const Batch<2> y = reference.forward(x), y2 = reference.forward(x2);
    net.load_pair(x, x2, &two);
    const Eigen::Index second = Net::pair_offset(x.cols());
    two.run([&] { net.forward_columns(0, x.cols()); }, [&] { net.forward_columns(second, x2.cols()); });
    CHECK(sac::nn::bitwise_equal(bits(net.output()), bits(y)));
    CHECK(sac::nn::bitwise_equal(bits(net.output_columns(second, x2.cols())), bits(y2)));
    for (float& p : net.parameters()) p *= 0.75f;  // and load() on its own, after another change
    for (float& p : reference.parameters()) p *= 0.75f;
    const Batch<2> y_single = reference.forward(x);
    net.load(x, &two);
    Net::split_columns(x.cols(), &two, [&](Eigen::Index begin, Eigen::Index count) { net.forward_columns(begin, count); });
    CHECK(sac::nn::bitwise_equal(bits(net.output()), bits(y_single)));
  }
}
}  // namespace

TEST_CASE("loads with a two-thread runner copy W on both threads, with the bits of a one-thread load") {
  check_two_thread_staging<Hidden<64, 64>>();  // halves of 32 rows
  check_two_thread_staging<Hidden<48, 48>>();  // 48 rows: one thread copies them all
  check_two_thread_staging<Hidden<256, 256>>();
}

namespace {
// A one-column forward of `net` against that of a copy of `pristine` (which never ran a forward,
// so its copy reads W as it is): the same bits, NaNs included.
template <class Net>
bool same_as_first_forward(Net& net, const Net& pristine, const Batch<Net::in>& x) {
  Net reference = pristine;
  const Batch<Net::out> got = net.forward(x), expected = reference.forward(x);
  return std::memcmp(got.data(), expected.data(), sizeof(float) * Net::out) == 0;
}

// One-column forwards read the hidden layers through a lane-major copy of W from the second one
// with the same parameters on, and must keep the bits of the first (dot products on W as it is):
// before and after the copy, after the parameters change, after a tiled batch took the copy's
// room, and with an infinite weight (no copy then).
template <int In, int Out, class H>
void check_lane_copy(std::uint64_t seed) {
  using Net = sac::nn::Mlp<In, Out, H>;
  sac::Rng rng(seed);
  Net net(rng, 64);
  Net pristine = net;
  std::vector<Batch<In>> xs;
  for (int i = 0; i < 3; ++i) {
    Batch<In> x(In, 1);
    for (Eigen::Index r = 0; r < In; ++r) x(r, 0) = rng.normal_float();
    xs.push_back(x);
  }
  const bool lanes = sac::nn::lane_gemv_available;  // every shape below has a hidden W of 128 x 128 or more
  CHECK(same_as_first_forward(net, pristine, xs[0]));
  CHECK_FALSE(net.reads_lane_copy());  // one act per update (training) never pays for the copy
  CHECK(same_as_first_forward(net, pristine, xs[1]));
  CHECK(net.reads_lane_copy() == lanes);
  const Batch<Out> first = net.forward(xs[0]);
  CHECK(same_as_first_forward(net, pristine, xs[2]));
  CHECK(same_as_first_forward(net, pristine, xs[0]));

  // new parameters (the narrow input layer's, whose column-major copy is kept while they stay,
  // and the first hidden-by-hidden layer's): the lane copy is out of date until the second forward after the write
  for (std::size_t i = 0; i < Net::offsets[2]; i += 7) {
    net.parameters()[i] += 0.25f;
    pristine.parameters()[i] += 0.25f;
  }
  CHECK_FALSE(net.reads_lane_copy());
  CHECK(same_as_first_forward(net, pristine, xs[0]));
  const Batch<Out> changed = net.forward(xs[0]);
  CHECK(net.reads_lane_copy() == lanes);
  CHECK(std::memcmp(changed.data(), first.data(), sizeof(float) * Out) != 0);  // the new weights are used
  CHECK(same_as_first_forward(net, pristine, xs[1]));

  // a tiled batch stores the column-major copy in the same room
  Batch<In> many(In, 64);
  for (Eigen::Index i = 0; i < many.size(); ++i) many.data()[i] = rng.normal_float();
  (void)net.forward(many);
  CHECK_FALSE(net.reads_lane_copy());
  CHECK(same_as_first_forward(net, pristine, xs[2]));
  CHECK(same_as_first_forward(net, pristine, xs[0]));
  CHECK(same_as_first_forward(net, pristine, xs[1]));

  // an infinite weight: infinity times a zero input is NaN in the dot products, so no copy
  net.template weight<1>()(0, 0) = std::numeric_limits<float>::infinity();
  pristine.template weight<1>()(0, 0) = std::numeric_limits<float>::infinity();
  for (const Batch<In>& x : xs) CHECK(same_as_first_forward(net, pristine, x));
  CHECK_FALSE(net.reads_lane_copy());
}
}  // namespace

TEST_CASE("one-column forwards keep their bits when they read the lane-major copy, which follows the parameters") {
  {  // hidden 64: W fits in L1, where the dot products on W as it is read faster; no copy
    using Small = sac::nn::Mlp<3, 2, Hidden<64, 64>>;
    sac::Rng rng(60);
    Small net(rng, 1);
    const Batch<3> x = Batch<3>::Ones(3, 1);
    (void)net.forward(x);
    (void)net.forward(x);
    CHECK_FALSE(net.reads_lane_copy());
  }
  check_lane_copy<3, 2, Hidden<256, 256>>(61);
  check_lane_copy<17, 12, Hidden<128, 128>>(62);
  check_lane_copy<4, 1, Hidden<256, 256>>(63);     // a critic's shape
  check_lane_copy<3, 16, Hidden<128, 512, 256>>(64);  // three hidden layers, an output of 16
}

namespace {
// Tiled forwards and backwards keep the copies of W they make (column-major for float32, the
// forward's pairs of W and the backward's of W^T for bfloat16) until the parameters are next
// handed out for writing, or (float32) the lane-major copy takes their room. After each change,
// and with nothing changed, a network that has run must give the bits of a network with its
// parameters that never ran: outputs, weight gradients and input gradients.
template <int In, int Out, class H>
void check_kept_copies(sac::nn::Products products, std::uint64_t seed) {
  using Net = sac::nn::Mlp<In, Out, H>;
  constexpr Eigen::Index batch = 64;
  sac::Rng rng(seed);
  Net net(rng, batch);
  const Net pristine = net;  // never runs: its copies are made by each fresh network's first load
  net.set_products(products);
  Batch<In> x(In, batch);
  Batch<Out> dy(Out, batch);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal_float();
  for (Eigen::Index i = 0; i < dy.size(); ++i) dy.data()[i] = rng.normal_float();
  const Batch<In> one = x.leftCols(1);
  sac::PairRunner two(2);
  // a tiled forward and a backward (pipelined on two threads if asked): y, dL/dparameters, dL/dx
  auto run = [&](Net& n, bool pipelined) {
    const Batch<Out> y = n.forward(x);
    std::vector<float> r(y.data(), y.data() + y.size());
    if (pipelined) {
      n.backward(dy, two);
      (void)n.backward_input(dy);
    } else {
      (void)n.backward_with_input(dy);
    }
    r.insert(r.end(), n.gradients().begin(), n.gradients().end());
    r.insert(r.end(), n.input_gradient().data(), n.input_gradient().data() + n.input_gradient().size());
    return r;
  };
  auto fresh = [&](bool pipelined) {
    Net reference = pristine;
    reference.set_products(products);
    std::ranges::copy(std::as_const(net).parameters(), reference.parameters().begin());
    return run(reference, pipelined);
  };
  const std::vector<float> first = run(net, false);
  CHECK(first == fresh(false));
  CHECK(run(net, false) == first);  // the kept copies
  CHECK(run(net, true) == first);

  // a write through a span taken after the last forward and backward: W_1 and b_1
  const std::span<float> p = net.parameters();
  for (std::size_t k = Net::offsets[1]; k < Net::offsets[2]; ++k) p[k] *= -0.75f;
  const std::vector<float> changed = run(net, false);
  CHECK(changed != first);
  CHECK(changed == fresh(false));
  CHECK(run(net, true) == changed);

  // through weight(): the output layer's W, then the first hidden-by-hidden layer's
  net.template weight<Net::layer_count - 1>() *= 1.5f;
  CHECK(run(net, true) == fresh(true));
  net.template weight<1>()(0, 0) += 1.0f;
  const std::vector<float> nudged = run(net, false);
  CHECK(nudged != changed);
  CHECK(nudged == fresh(false));

  // two one-column forwards: the second makes the lane-major copy (float32, AVX-512) in the room
  // of the tiled copy, which the next tiled forward must make again
  (void)net.forward(one);
  (void)net.forward(one);
  CHECK(run(net, false) == nudged);
  (void)net.forward(one);
  CHECK(run(net, true) == nudged);
}
}  // namespace

TEST_CASE("tiled forwards and backwards keep their copies of W until the parameters are handed out for writing") {
  using sac::nn::Products;
  check_kept_copies<3, 2, Hidden<256, 256>>(Products::float32, 71);    // Pendulum's policy (the lane copy's room)
  check_kept_copies<4, 1, Hidden<256, 256>>(Products::float32, 72);    // a critic
  check_kept_copies<17, 12, Hidden<128, 128>>(Products::float32, 73);  // a head of 12 (gemm_few_rows' copy)
  if (sac::nn::bf16_gemm_available) {
    check_kept_copies<4, 1, Hidden<256, 256>>(Products::bfloat16, 74);
    check_kept_copies<23, 12, Hidden<64, 128, 64>>(Products::bfloat16, 75);  // two bfloat16 layers
  }
}

TEST_CASE("a write through a span taken before the last forward is a contract violation while copies of W are kept") {
  using Net = sac::nn::Mlp<3, 2, Hidden<256, 256>>;
  sac::test::ThrowOnContract guard;
  sac::Rng rng(76);
  const Batch<3> x = Batch<3>::Ones(3, 64), one = Batch<3>::Ones(3, 1);
  const Batch<2> dy = Batch<2>::Ones(2, 64);
  // Copies of W are made where the build has the tiled kernels (AVX-512 or AVX2); without them
  // every product reads W as it is, there is nothing to go stale, and nothing is checked.
  const bool kept = sac::nn::small_gemm_available;
  const auto refused = [&](auto&& run) {
    if (kept) {
      CHECK_THROWS_AS(run(), sac::test::ContractBroken);
    } else {
      CHECK_NOTHROW(run());
    }
  };
  {  // an optimiser that keeps its span across forwards: the next tiled forward refuses
    Net net(rng, 64);
    const std::span<float> held = net.parameters();
    (void)net.forward(x);
    for (float& p : held) p *= 0.5f;
    refused([&] { (void)net.forward(x); });
    (void)net.parameters();  // handed out again: the copies are remade
    CHECK_NOTHROW((void)net.forward(x));
  }
  {  // the same between a forward and its backward
    Net net(rng, 64);
    const std::span<float> held = net.parameters();
    (void)net.forward(x);
    held[0] += 1.0f;  // W_0(0, 0): one of the two entries checked
    refused([&] { net.backward(dy); });
  }
  {  // and for one column (the narrow input layer's copy, then the lane copy)
    Net net(rng, 64);
    sac::nn::BiasMap<2, float> b = net.bias<2>();  // the output layer's bias through a view
    (void)net.forward(one);
    (void)net.forward(one);
    b(1) = 3.0f;  // the last parameter: the other entry checked
    refused([&] { (void)net.forward(one); });
  }
  {  // a span taken after the last forward is fine, and so is a double network, which keeps no copy
    Net net(rng, 64);
    (void)net.forward(x);
    for (float& p : net.parameters()) p *= 0.5f;
    CHECK_NOTHROW((void)net.forward(x));
    sac::nn::Mlp<3, 2, Hidden<256, 256>, double> exact(rng, 64);
    const std::span<double> held = exact.parameters();
    (void)exact.forward(x.cast<double>());
    for (double& p : held) p *= 0.5;
    CHECK_NOTHROW((void)exact.forward(x.cast<double>()));
  }
}

namespace {
// backward_input_columns on `columns` against backward_input on the whole batch: column j of the
// first must be column columns[j] of the second, bit for bit where the tiled kernels serve.
template <int In, class H>
void check_input_columns(Eigen::Index batch, std::uint64_t seed) {
  using Net = sac::nn::Mlp<In, 1, H>;
  sac::Rng rng(seed);
  Net net(rng, batch);
  Batch<In> x(In, batch);
  Batch<1> dy(1, batch);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal_float();
  for (Eigen::Index i = 0; i < dy.size(); ++i) dy.data()[i] = rng.normal_float();
  (void)net.forward(x);
  const Batch<In> full = net.backward_input(dy);
  const std::vector<float> grads(net.gradients().begin(), net.gradients().end());
  // every third column from the end, then column 0 twice: any order, repeats allowed
  std::vector<Eigen::Index> columns;
  for (Eigen::Index c = batch - 1; c >= 0; c -= 3) columns.push_back(c);
  columns.push_back(0);
  columns.push_back(0);
  const Eigen::Index n = Eigen::Index(columns.size());
  Batch<1> dy_some(1, n);
  for (Eigen::Index j = 0; j < n; ++j) dy_some(0, j) = dy(0, columns[std::size_t(j)]);
  const Batch<In> some = net.backward_input_columns(dy_some, columns);
  REQUIRE(some.cols() == n);
  CHECK(net.input_gradient().cols() == n);
  INFO("In " << In << ", batch " << batch);
  for (Eigen::Index j = 0; j < n; ++j) {
    const Batch<In> expected = full.col(columns[std::size_t(j)]);
    const Batch<In> got = some.col(j);
    if (sac::nn::small_gemm_available) {
      CHECK(sac::nn::bitwise_equal(std::span<const float>(got.data(), In), std::span<const float>(expected.data(), In)));
    } else {
      CHECK((got - expected).cwiseAbs().maxCoeff() <= 1e-5f * (1.0f + expected.cwiseAbs().maxCoeff()));
    }
  }
  CHECK(full.cwiseAbs().maxCoeff() > 0.0f);                  // not all dead ReLUs
  CHECK(sac::nn::bitwise_equal(grads, net.gradients()));    // no weight gradient
}
}  // namespace

TEST_CASE("backward_input_columns gives each listed column backward_input()'s bits and skips the rest") {
  check_input_columns<4, Hidden<256, 256>>(256, 31);  // the tutorial's Pendulum critic
  check_input_columns<23, Hidden<256, 256>>(100, 32); // HalfCheetah's, an uneven batch
  check_input_columns<4, Hidden<64, 64>>(100, 33);
  // double (Eigen's products): the same values to rounding
  sac::Rng rng(34);
  sac::nn::Mlp<3, 1, Hidden<7, 5>, double> net(rng, 6);
  const Batch<3, double> x = Batch<3, double>::Random(3, 6);
  const Batch<1, double> dy = Batch<1, double>::Random(1, 6);
  (void)net.forward(x);
  const Batch<3, double> full = net.backward_input(dy);
  const std::vector<Eigen::Index> columns{4, 1};
  Batch<1, double> dy_some(1, 2);
  dy_some << dy(0, 4), dy(0, 1);
  const Batch<3, double> some = net.backward_input_columns(dy_some, columns);
  CHECK((some.col(0) - full.col(4)).norm() < 1e-14);
  CHECK((some.col(1) - full.col(1)).norm() < 1e-14);
  CHECK(full.col(4).norm() > 0.0);
  CHECK(net.backward_input_columns(Batch<1, double>(1, 0), std::span<const Eigen::Index>{}).cols() == 0);  // none: nothing to do
  sac::test::ThrowOnContract guard;
  const std::vector<Eigen::Index> outside{6};
  CHECK_THROWS_AS((void)net.backward_input_columns(Batch<1, double>::Ones(1, 1), outside), sac::test::ContractBroken);
  CHECK_THROWS_AS((void)net.backward_input_columns(Batch<1, double>::Ones(1, 2), outside), sac::test::ContractBroken);
}

TEST_CASE("split_columns covers [0, b) once: whole on one thread, at a multiple of 16 on two") {
  using Net = sac::nn::Mlp<3, 2, Hidden<8>>;
  sac::PairRunner two(2);
  sac::PairRunner one(1);
  struct Case {
    sac::nn::Index b;
    sac::PairRunner* runner;
    sac::nn::Index first_count;  // the range starting at 0; the other (if any) is [first_count, b)
  };
  for (const Case& c : {Case{256, &two, 128}, Case{40, &two, 16}, Case{20, &two, 20}, Case{256, &one, 256},
                        Case{256, nullptr, 256}}) {
    CAPTURE(c.b);
    sac::nn::Index ranges[2][2] = {{-1, -1}, {-1, -1}};  // [0]: the range at 0, [1]: the other
    int calls[2] = {0, 0};
    Net::split_columns(c.b, c.runner, [&](sac::nn::Index begin, sac::nn::Index count) {
      const int slot = begin == 0 ? 0 : 1;  // each slot written by one task only
      ranges[slot][0] = begin;
      ranges[slot][1] = count;
      ++calls[slot];
    });
    CHECK(calls[0] == 1);
    CHECK(ranges[0][1] == c.first_count);
    if (c.first_count == c.b) {
      CHECK(calls[1] == 0);
    } else {
      CHECK(calls[1] == 1);
      CHECK(ranges[1][0] == c.first_count);
      CHECK(ranges[1][0] % Net::column_alignment == 0);
      CHECK(ranges[1][1] == c.b - c.first_count);
    }
  }
}

namespace {
// Products::bfloat16 against float32 on the same network and batch: outputs and gradients close
// (bfloat16 keeps 8 significant bits of each operand) but not equal; the split forward, the gathered input
// gradient and the two-thread backward keep bfloat16's own bits; a batch under tiled_batch keeps
// float32's.
template <int In, class H>
void check_bf16(int batch, std::uint64_t seed) {
  using Net = sac::nn::Mlp<In, 1, H>;
  sac::Rng rng(seed);
  Net f32(rng, batch);
  Net b16 = f32;  // the same parameters
  b16.set_products(sac::nn::Products::bfloat16);
  CHECK(b16.products() == sac::nn::Products::bfloat16);
  const Batch<In, float> x = Batch<In, float>::Random(In, batch);
  const Batch<1, float> dy = Batch<1, float>::Random(1, batch);
  const Batch<1, float> y32 = f32.forward(x), y16 = b16.forward(x);
  CHECK((y16 - y32).norm() <= 0.01 * y32.norm());  // 0.1-0.3% in these cases
  CHECK((y16 - y32).norm() > 0.0f);
  f32.backward(dy);
  b16.backward(dy);
  const Eigen::Map<const Eigen::VectorXf> g32(f32.gradients().data(), Eigen::Index(Net::parameter_count));
  const Eigen::Map<const Eigen::VectorXf> g16(b16.gradients().data(), Eigen::Index(Net::parameter_count));
  // 1-4% in these cases: a unit whose input sits within rounding of 0 flips its ReLU mask for that
  // sample, and takes or drops a whole term of the gradient (LinearKernel's own products, without
  // masks from a forward, stay within 0.3%: linear_test)
  CHECK((g16 - g32).norm() <= 0.08 * g32.norm());
  CHECK((g16 - g32).norm() > 0.0f);
  const std::vector<float> g16_one(b16.gradients().begin(), b16.gradients().end());

  // the forward in two column ranges (as two threads run it): the same bits
  Net split = b16;
  split.load(x);
  split.forward_columns(0, 16);
  split.forward_columns(16, batch - 16);
  CHECK(std::memcmp(split.output().data(), y16.data(), sizeof(float) * std::size_t(batch)) == 0);
  // the two-thread backward: the same bits as one thread's
  sac::PairRunner two(2);
  b16.backward(dy, two);
  CHECK(std::memcmp(b16.gradients().data(), g16_one.data(), sizeof(float) * g16_one.size()) == 0);
  // the gathered input gradient: backward_input()'s bits for each listed column
  const Batch<In, float> dx = b16.backward_input(dy);
  const std::vector<Eigen::Index> columns{7, 2, Eigen::Index(batch - 1)};
  Batch<1, float> dy_some(1, 3);
  dy_some << dy(0, 7), dy(0, 2), dy(0, batch - 1);
  const Batch<In, float> some = b16.backward_input_columns(dy_some, columns);
  for (int j = 0; j < 3; ++j) {
    CHECK(std::memcmp(some.col(j).data(), dx.col(columns[std::size_t(j)]).data(), sizeof(float) * In) == 0);
  }
  const Batch<In, float> dx32 = f32.backward_input(dy);
  CHECK((dx - dx32).norm() <= 0.08 * dx32.norm());
  // one column (act's state): bfloat16 dot products, close to float32's, not equal
  const Batch<In, float> one = x.leftCols(1);
  const Batch<1, float> a32 = f32.forward(one), a16 = b16.forward(one);
  CHECK(std::abs(a16(0, 0) - a32(0, 0)) <= 0.01f * (std::abs(a32(0, 0)) + 0.01f));
  CHECK(a16(0, 0) != a32(0, 0));
  // its copy of W is kept across forwards until the parameters are handed out for writing: a
  // change through weight() or parameters() after a forward is seen by the next one
  CHECK(b16.forward(one)(0, 0) == a16(0, 0));
  Net changed = b16;
  changed.template weight<1>() *= 2.0f;  // the 1st hidden-by-hidden layer (for the 3-layer net, the 1st of two)
  const float a_changed = changed.forward(one)(0, 0);
  Net rebuilt(rng, batch);  // the changed parameters in a network that never packed its copy
  rebuilt.set_products(sac::nn::Products::bfloat16);
  std::copy(std::as_const(changed).parameters().begin(), std::as_const(changed).parameters().end(), rebuilt.parameters().begin());
  CHECK(a_changed != a16(0, 0));
  CHECK(rebuilt.forward(one)(0, 0) == a_changed);
  const std::span<float> flat = changed.parameters();
  for (std::size_t k = Net::offsets[1]; k < Net::offsets[2]; ++k) flat[k] = -flat[k];  // W_1 and b_1 negated through the flat span
  const float a_changed2 = changed.forward(one)(0, 0);
  CHECK(a_changed2 != a_changed);
  std::copy(std::as_const(changed).parameters().begin(), std::as_const(changed).parameters().end(), rebuilt.parameters().begin());
  CHECK(rebuilt.forward(one)(0, 0) == a_changed2);
  // a batch of 2 to tiled_batch - 1 columns: float32's bits (Eigen's products)
  const Batch<In, float> few = x.leftCols(5);
  const Batch<1, float> f5_32 = f32.forward(few), f5_16 = b16.forward(few);
  CHECK(std::memcmp(f5_16.data(), f5_32.data(), sizeof(float) * 5) == 0);
  // back to float32: float32's bits again
  b16.set_products(sac::nn::Products::float32);
  CHECK(std::memcmp(b16.forward(x).data(), y32.data(), sizeof(float) * std::size_t(batch)) == 0);
}
}  // namespace

namespace {
// A float Mlp whose ReLUs switch some units off for the whole batch (biases of -1000), against
// the same layers' kernels called one by one without a ZeroRowRoom: the network leaves those
// units' rows out of its backward products (LinearKernel::skips_zero_rows) with the same bits,
// on one thread and two, and for gathered columns.
template <int H>
void check_switched_off_units([[maybe_unused]] int batch, [[maybe_unused]] std::uint64_t seed) {
  using Net = sac::nn::Mlp<16, 16, Hidden<H, H>>;
  using K0 = typename Net::template Kernel<0>;
  using K1 = typename Net::template Kernel<1>;
  using K2 = typename Net::template Kernel<2>;
  using sac::nn::BatchMap;
  using sac::nn::ConstBatchMap;
  if constexpr (K1::skips_zero_rows) {  // (the kernels' backward_input_relu exists only where the tiled kernel does)
    sac::Rng rng(seed);
    Net net(rng, batch);
    const std::span<float> flat = net.parameters();
    std::vector<int> off0{0, 3, 17, H - 1}, off1{1, 16, H / 2};  // units switched off: layer 0's, and layer 1's
    for (int u = 64; u < 64 + H / 8; ++u) off1.push_back(u);    // (at least K1::fewest_zero_rows)
    for (const int u : off0) flat[Net::offsets[0] + K0::weight_count + std::size_t(u)] = -1000.0f;
    for (const int u : off1) flat[Net::offsets[1] + K1::weight_count + std::size_t(u)] = -1000.0f;
    const Batch<16, float> x = Batch<16, float>::Random(16, batch);
    const Batch<16, float> dy = Batch<16, float>::Random(16, batch);

    // The kernels one by one, as the network calls them for a tiled batch, without rooms.
    const float* p = std::as_const(net).parameters().data();
    std::vector<float> c0(K0::weight_count), c1(K1::weight_count), c2(K2::weight_count), g(Net::parameter_count);
    sac::nn::to_column_major(H, 16, p + Net::offsets[0], c0.data());
    sac::nn::to_column_major(H, H, p + Net::offsets[1], c1.data());
    sac::nn::to_column_major(16, H, p + Net::offsets[2], c2.data());
    Batch<H, float> h1(H, batch), h2(H, batch), d2(H, batch), d1(H, batch);
    Batch<16, float> y(16, batch), dx(16, batch);
    K0::template forward<sac::nn::Relu>(p + Net::offsets[0], c0.data(), ConstBatchMap<16, float>(x.data(), 16, batch), BatchMap<H, float>(h1.data(), H, batch));
    K1::template forward<sac::nn::Relu>(p + Net::offsets[1], c1.data(), ConstBatchMap<H, float>(h1.data(), H, batch), BatchMap<H, float>(h2.data(), H, batch));
    K2::forward(p + Net::offsets[2], c2.data(), ConstBatchMap<H, float>(h2.data(), H, batch), BatchMap<16, float>(y.data(), 16, batch));
    const ConstBatchMap<16, float> dym(dy.data(), 16, batch);
    K2::backward_parameters(g.data() + Net::offsets[2], ConstBatchMap<H, float>(h2.data(), H, batch), dym);
    K2::backward_input_relu(p + Net::offsets[2], dym, BatchMap<H, float>(d2.data(), H, batch), h2.data());
    K1::backward_parameters(g.data() + Net::offsets[1], ConstBatchMap<H, float>(h1.data(), H, batch), ConstBatchMap<H, float>(d2.data(), H, batch));
    K1::backward_input_relu(p + Net::offsets[1], ConstBatchMap<H, float>(d2.data(), H, batch), BatchMap<H, float>(d1.data(), H, batch), h1.data());
    K0::backward_parameters(g.data() + Net::offsets[0], ConstBatchMap<16, float>(x.data(), 16, batch), ConstBatchMap<H, float>(d1.data(), H, batch));
    K0::backward_input(p + Net::offsets[0], ConstBatchMap<H, float>(d1.data(), H, batch), BatchMap<16, float>(dx.data(), 16, batch));
    for (const int u : off1) CHECK(d2.row(u).isZero());  // the switched-off units' rows of dy: zero
    for (const int u : off0) CHECK(d1.row(u).isZero());

    const Batch<16, float> out = net.forward(x);
    CHECK(std::memcmp(out.data(), y.data(), sizeof(float) * std::size_t(y.size())) == 0);
    const Batch<16, float> net_dx = net.backward_with_input(dy);
    CHECK(std::memcmp(net.gradients().data(), g.data(), sizeof(float) * g.size()) == 0);
    CHECK(std::memcmp(net_dx.data(), dx.data(), sizeof(float) * std::size_t(dx.size())) == 0);
    for (const int u : off1) {
      for (int i = 0; i < H; ++i) CHECK(std::bit_cast<std::uint32_t>(g[Net::offsets[1] + std::size_t(u * H + i)]) == 0u);
    }
    sac::PairRunner two(2);
    (void)net.forward(x);
    net.backward(dy, two);
    CHECK(std::memcmp(net.gradients().data(), g.data(), sizeof(float) * g.size()) == 0);
    Net copy = net;  // its backward workspaces are room of its own (ScratchBuffer), filled as it runs
    (void)copy.forward(x);
    copy.backward(dy, two);
    CHECK(std::memcmp(copy.gradients().data(), g.data(), sizeof(float) * g.size()) == 0);
    const std::vector<Eigen::Index> columns{5, 0, Eigen::Index(batch - 1)};
    Batch<16, float> dy_some(16, 3);
    for (int j = 0; j < 3; ++j) dy_some.col(j) = dy.col(columns[std::size_t(j)]);
    const Batch<16, float> dx_all = net.backward_input(dy);
    const Batch<16, float> some = net.backward_input_columns(dy_some, columns);
    for (int j = 0; j < 3; ++j) CHECK(std::memcmp(some.col(j).data(), dx_all.col(columns[std::size_t(j)]).data(), sizeof(float) * 16) == 0);
  }
}
}  // namespace

TEST_CASE("units a ReLU switches off for the whole batch are left out of the backward products, with the bits of all of them") {
  if (!sac::nn::LinearKernel<128, 128, float>::skips_zero_rows) {
    MESSAGE("built without AVX-512 or AVX2: the backward's products run over every unit (zero_row_skip_available)");
    return;
  }
  check_switched_off_units<128>(40, 1);
  check_switched_off_units<256>(256, 2);
}

TEST_CASE("Products by name: products_name and parse_products are inverses, and other names parse to nothing") {
  for (const sac::nn::Products p : {sac::nn::Products::float32, sac::nn::Products::bfloat16}) {
    CHECK(sac::nn::parse_products(sac::nn::products_name(p)) == p);
  }
  CHECK(sac::nn::products_name(sac::nn::Products::float32) == "float32");
  CHECK(sac::nn::products_name(sac::nn::Products::bfloat16) == "bfloat16");
  for (const char* other : {"", "fp8", "Float32", "bfloat16 ", "float"}) {
    CAPTURE(other);
    CHECK_FALSE(sac::nn::parse_products(other).has_value());
  }
}

TEST_CASE("bfloat16 products stay close to float32's and keep their own bits however the work is split") {
  if (!sac::nn::bf16_gemm_available) {
    MESSAGE("built without AVX512-BF16: Products::bfloat16 is not available");
    sac::Rng rng(1);
    sac::nn::Mlp<4, 1, Hidden<64, 64>> net(rng, 8);
    sac::test::ThrowOnContract guard;
    CHECK_THROWS_AS(net.set_products(sac::nn::Products::bfloat16), sac::test::ContractBroken);
    return;
  }
  check_bf16<4, Hidden<256, 256>>(256, 41);  // the tutorial's Pendulum critic
  check_bf16<23, Hidden<256, 256>>(101, 42); // HalfCheetah's, an odd batch (the weight gradient's last pair half empty)
  check_bf16<4, Hidden<64, 64>>(100, 43);
  check_bf16<4, Hidden<64, 128, 64>>(64, 44); // three hidden layers: two take bfloat16
}

}  // namespace sequential_test
