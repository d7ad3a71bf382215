// Forward and forward+backward of Linear and the 2-hidden-layer Mlp, beside the plain GEMM of the
// same shapes (the roofline for that shape) and the core's FMA peak, so ratios are read off one run.
// GFLOP/s counters count 2 flops per multiply-add.
#include <Eigen/Core>
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#if defined(__AVX512BF16__)
#include <immintrin.h>
#endif

#include "gemm_roofline.hpp"

import sac.nn;

namespace {

template <int In, int Out>
void BM_LinearForward(benchmark::State& state) {
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  sac::Rng rng(1);
  sac::nn::Linear<In, Out> layer(rng);
  sac::nn::Batch<In> x = sac::nn::Batch<In>::Random(In, batch);
  sac::nn::Batch<Out> y(Out, batch);
  for (auto _ : state) {
    layer.forward(x, y);
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * In * Out * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}

// forward, dW = dy x^T, db, dx = W^T dy: three GEMMs of the forward's size.
template <int In, int Out>
void BM_LinearForwardBackward(benchmark::State& state) {
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  sac::Rng rng(1);
  sac::nn::Linear<In, Out> layer(rng);
  sac::nn::Batch<In> x = sac::nn::Batch<In>::Random(In, batch);
  sac::nn::Batch<Out> y(Out, batch);
  sac::nn::Batch<Out> dy = sac::nn::Batch<Out>::Random(Out, batch);
  sac::nn::Batch<In> dx(In, batch);
  for (auto _ : state) {
    layer.forward(x, y);
    layer.backward(x, dy, dx);
    benchmark::DoNotOptimize(dx.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(3 * 2.0 * In * Out * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}

template <int In, int Out>
void BM_GemmForward(benchmark::State& state) {
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  Eigen::MatrixXf w = Eigen::MatrixXf::Random(Out, In), x = Eigen::MatrixXf::Random(In, batch), y(Out, batch);
  for (auto _ : state) {
    y.noalias() = w * x;
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * In * Out * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}

template <int H>
using PendulumMlp = sac::nn::Mlp<3, 2, sac::nn::Hidden<H, H>>;

template <int H>
void BM_MlpForward(benchmark::State& state) {
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  sac::Rng rng(1);
  PendulumMlp<H> net(rng, batch);
  sac::nn::Batch<3> x = sac::nn::Batch<3>::Random(3, batch);
  for (auto _ : state) benchmark::DoNotOptimize(net.forward(x).data());
  state.counters["FLOPS"] =
      benchmark::Counter(2.0 * double(PendulumMlp<H>::macs_per_sample) * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}

// Forward, all weight gradients and dL/dx (the first layer's dX is skipped by backward()).
template <int H>
void BM_MlpForwardBackward(benchmark::State& state) {
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  sac::Rng rng(1);
  PendulumMlp<H> net(rng, batch);
  sac::nn::Batch<3> x = sac::nn::Batch<3>::Random(3, batch);
  sac::nn::Batch<2> dy = sac::nn::Batch<2>::Random(2, batch);
  for (auto _ : state) {
    benchmark::DoNotOptimize(net.forward(x).data());
    net.backward(dy);
    benchmark::DoNotOptimize(net.gradients().data());
  }
  // forward 1x, weight gradients 1x, input gradients of all but the first layer
  const double macs = 2.0 * double(PendulumMlp<H>::macs_per_sample) + double(H * H + H * 2);
  state.counters["FLOPS"] = benchmark::Counter(2.0 * macs * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}

// The backward alone (weight gradients, dL/dx of all but the first layer) of a batch in which
// `off` units of the second hidden layer are switched off by the ReLU for every sample (biases of
// -1000), as about a quarter are late in SAC's Pendulum run: their rows of dy are left out of that
// layer's products (LinearKernel::skips_zero_rows, on AVX-512). On `threads` threads (1 or 2).
template <int H>
void BM_MlpBackwardSwitchedOff(benchmark::State& state) {
  const auto batch = Eigen::Index{256};
  const auto off = static_cast<std::size_t>(state.range(0));
  sac::Rng rng(1);
  PendulumMlp<H> net(rng, batch);
  const std::span<float> flat = net.parameters();
  using K1 = typename PendulumMlp<H>::template Kernel<1>;
  for (std::size_t u = 0; u < off; ++u) flat[PendulumMlp<H>::offsets[1] + K1::weight_count + u * (H / off)] = -1000.0f;
  sac::nn::Batch<3> x = sac::nn::Batch<3>::Random(3, batch);
  sac::nn::Batch<2> dy = sac::nn::Batch<2>::Random(2, batch);
  benchmark::DoNotOptimize(net.forward(x).data());
  sac::PairRunner runner(int(state.range(1)));
  for (auto _ : state) {
    net.backward(dy, runner);
    benchmark::DoNotOptimize(net.gradients().data());
  }
}

// The core's fp32 FMA peak: independent accumulators of the build's vector width (16 zmm of 16
// floats with AVX-512; 12 ymm of 8 floats with AVX2, which has 16 registers and needs two for a
// and b), each iteration one vector FMA per accumulator, written as explicit FMAs (the build turns
// off contraction). Twelve chains cover the four-cycle FMA latency of two pipes with room to spare.
constexpr int kLanes = sac::nn::simd_lanes > 1 ? sac::nn::simd_lanes : 4;
using VecN = float __attribute__((ext_vector_type(kLanes)));
void BM_FmaPeak(benchmark::State& state) {
  constexpr int kAcc = kLanes == 16 ? 16 : 12;
  VecN acc[kAcc];
  const VecN a = 0.999f, b = 1e-6f;
  for (int k = 0; k < kAcc; ++k) acc[k] = float(k);
  const std::int64_t reps = 1000;
  for (auto _ : state) {
    for (std::int64_t r = 0; r < reps; ++r) {
      for (int k = 0; k < kAcc; ++k) acc[k] = __builtin_elementwise_fma(acc[k], a, b);
    }
    for (int k = 0; k < kAcc; ++k) benchmark::DoNotOptimize(acc[k]);
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * kAcc * kLanes * double(reps), benchmark::Counter::kIsIterationInvariantRate);
}

// The core's bfloat16 peak: 16 independent chains of vdpbf16ps, each two multiply-adds per float
// lane (4 FLOP), beside BM_FmaPeak's one (2 FLOP).
void BM_Bf16Peak(benchmark::State& state) {
#if defined(__AVX512BF16__)
  constexpr int kAcc = 16;
  __m512 acc[kAcc];
  for (int k = 0; k < kAcc; ++k) acc[k] = _mm512_set1_ps(float(k));
  const __m512bh a = __m512bh(_mm512_set1_epi32(0x3f7f3f7f)), b = __m512bh(_mm512_set1_epi32(0x35863586));  // 0.996, 1e-6
  const std::int64_t reps = 1000;
  for (auto _ : state) {
    for (std::int64_t r = 0; r < reps; ++r) {
      for (int k = 0; k < kAcc; ++k) acc[k] = _mm512_dpbf16_ps(acc[k], a, b);
    }
    for (int k = 0; k < kAcc; ++k) benchmark::DoNotOptimize(acc[k]);
  }
  state.counters["FLOPS"] = benchmark::Counter(4.0 * kAcc * 16 * double(reps), benchmark::Counter::kIsIterationInvariantRate);
#else
  state.SkipWithError("built without AVX512-BF16");
#endif
}

// C (M x N) = A (M x K) B by the library's tiled kernel and by Eigen, side by side, at the shapes
// of the layers' products. Arguments: M, K, N, and 1 when B is read transposed (stored N x K, as
// dy in the weight gradient dW^T = x dy^T), 0 when read as stored (x in the forward, dy in dx = W^T dy).
void BM_TiledGemm(benchmark::State& state) {
  const auto m = state.range(0), k = state.range(1), n = state.range(2);
  const bool bt = state.range(3) != 0;
  if (!sac::nn::small_gemm_available) return state.SkipWithError("built without AVX-512: no tiled kernel");
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(m, k), b = Eigen::MatrixXf::Random(bt ? n : k, bt ? k : n), c(m, n);
  for (auto _ : state) {
    sac::nn::gemm_broadcast(m, a.data(), m, b.data(), bt ? n : 1, bt ? 1 : k, k, c.data(), n);
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * m * k * double(n), benchmark::Counter::kIsIterationInvariantRate);
}
// gemm_bf16 at BM_TiledGemm's shapes (B as stored), its operands already in pairs: the kernel alone.
void BM_Bf16Gemm(benchmark::State& state) {
  const auto m = state.range(0), k = state.range(1), n = state.range(2);
  if (!sac::nn::bf16_gemm_available) return state.SkipWithError("built without AVX512-BF16");
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(m, k), b = Eigen::MatrixXf::Random(k, n), c(m, n);
  std::vector<std::uint32_t> ap(std::size_t(m * k / 2)), bp(std::size_t(k / 2 * n));
  sac::nn::interleave_bf16_columns(m, k, a.data(), ap.data());
  sac::nn::to_bf16_pairs(b.data(), k * n, bp.data());
  for (auto _ : state) {
    sac::nn::gemm_bf16(m, ap.data(), m, bp.data(), 1, k / 2, k / 2, c.data(), n);
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * m * k * double(n), benchmark::Counter::kIsIterationInvariantRate);
}
// act's 256 x 256 (or 64 x 64) layer for one column: float dot products on W as it is (0, gemm_dot,
// float32's), bfloat16 dot products on W's row-major pairs (1, gemm_dot_bf16, bfloat16's), and
// for comparison the broadcast kernel on the forward's column pairs (2, gemm_bf16 with n = 1).
void BM_MatVec(benchmark::State& state) {
  const auto m = state.range(0), k = state.range(1), kind = state.range(2);
  if (kind > 0 && !sac::nn::bf16_gemm_available) return state.SkipWithError("built without AVX512-BF16");
  if (!sac::nn::small_gemm_available) return state.SkipWithError("built without AVX-512");
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const RowMajor w = RowMajor::Random(m, k);
  const Eigen::VectorXf x = Eigen::VectorXf::Random(k);
  Eigen::VectorXf y(m);
  const Eigen::MatrixXf w_columns = w;  // column-major
  std::vector<std::uint32_t> rows(std::size_t(m * k / 2)), columns(std::size_t(m * k / 2)), xp(std::size_t(k / 2));
  sac::nn::to_bf16_pairs(w.data(), m * k, rows.data());
  sac::nn::interleave_bf16_columns(m, k, w_columns.data(), columns.data());
  sac::nn::to_bf16_pairs(x.data(), k, xp.data());
  for (auto _ : state) {
    if (kind == 0) {
      sac::nn::gemm_dot(m, w.data(), x.data(), k, y.data(), 1);
    } else if (kind == 1) {
      sac::nn::gemm_dot_bf16(m, rows.data(), xp.data(), k / 2, y.data(), 1);
    } else {
      sac::nn::gemm_bf16(m, columns.data(), m, xp.data(), 1, k / 2, k / 2, y.data(), 1);
    }
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * double(m) * double(k), benchmark::Counter::kIsIterationInvariantRate);
}
// act's hidden-by-hidden layer for one column whose inputs are zero with the given share (in %,
// as after a ReLU: about 43% on the states a trained Pendulum policy visits): dot products on W as
// it is (0, gemm_dot), the same bits reading only the columns of nonzero inputs from the
// lane-major copy (1, gemm_lanes), and that copy itself (2, to_lane_columns, made once per
// change of the parameters).
void BM_LaneMatVec(benchmark::State& state) {
  const auto m = state.range(0), k = state.range(1), zero_percent = state.range(2), kind = state.range(3);
  if (!sac::nn::lane_gemv_available) return state.SkipWithError("built without AVX-512 or AVX2");
  sac::Rng rng(5);
  const std::size_t size = std::size_t(m * k);
  std::vector<float> w(size), lanes(std::size_t(sac::nn::lane_columns_size(m, k))), x(static_cast<std::size_t>(k)), y(static_cast<std::size_t>(m));
  for (float& v : w) v = rng.normal_float();
  for (float& v : x) v = rng.uniform_double() * 100.0 < double(zero_percent) ? 0.0f : std::abs(rng.normal_float());
  (void)sac::nn::to_lane_columns(m, k, w.data(), lanes.data());
  for (auto _ : state) {
    if (kind == 0) {
      sac::nn::gemm_dot(m, w.data(), x.data(), k, y.data(), 1);
    } else if (kind == 1) {
      sac::nn::gemm_lanes(m, lanes.data(), w.data(), x.data(), k, y.data());
    } else {
      benchmark::DoNotOptimize(sac::nn::to_lane_columns(m, k, w.data(), lanes.data()));
    }
    benchmark::DoNotOptimize(y.data());
    benchmark::DoNotOptimize(lanes.data());
  }
}
void BM_EigenGemm(benchmark::State& state) {
  const auto m = state.range(0), k = state.range(1), n = state.range(2);
  const bool bt = state.range(3) != 0;
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(m, k), b = Eigen::MatrixXf::Random(bt ? n : k, bt ? k : n), c(m, n);
  for (auto _ : state) {
    if (bt) c.noalias() = a * b.transpose(); else c.noalias() = a * b;
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * m * k * double(n), benchmark::Counter::kIsIterationInvariantRate);
}
// A policy's head, 256 -> Out (12: HalfCheetah's mean and log-std of 6 actions, 2: Pendulum's)
// at batch 256: Eigen's product W x + b (0) against LinearKernel::forward (1) with the same bits:
// gemm_few_rows on W staged column-major (the copy of W included, as each load() makes it), or
// for 2 outputs gemm_under_four_rows on W as it is.
template <int Out>
void BM_HeadForward(benchmark::State& state) {
  using Kernel = sac::nn::LinearKernel<256, Out, float>;
  const bool few_rows = state.range(1) != 0;
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  sac::Rng rng(1);
  sac::AlignedBuffer<float> p(Kernel::parameter_count), columns(Kernel::weight_count), x(256 * std::size_t(batch)), y(Out * std::size_t(batch));
  Kernel::initialize(p.data(), rng);
  for (float& v : x.span()) v = rng.normal_float();
  const sac::nn::ConstBatchMap<256> xm = sac::nn::batch_map<256>(std::as_const(x).data(), batch);
  sac::nn::BatchMap<Out> ym = sac::nn::batch_map<Out>(y.data(), batch);
  for (auto _ : state) {
    if (few_rows && Kernel::stages_columns) {
      sac::nn::to_column_major(Out, 256, p.data(), columns.data());
      Kernel::forward(p.data(), columns.data(), xm, ym);
    } else if (few_rows) {
      Kernel::forward(p.data(), nullptr, xm, ym);  // a head of 2: gemm_under_four_rows on W as it is
    } else {
      ym.noalias() = Kernel::weight(std::as_const(p).data()) * xm;  // Eigen's product, then the bias
      Kernel::add_bias(Kernel::bias(std::as_const(p).data()), ym);
    }
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * 256 * Out * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}
// A critic's Q head, In -> 1 at a batch: Eigen's product W x + b (0, its matrix-vector product)
// against LinearKernel::forward (1), which runs gemm_dot over the batch with the same bits.
template <int In>
void BM_QHeadForward(benchmark::State& state) {
  using Kernel = sac::nn::LinearKernel<In, 1, float>;
  const bool dots = state.range(1) != 0;
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  sac::Rng rng(1);
  sac::AlignedBuffer<float> p(Kernel::parameter_count), x(In * std::size_t(batch)), y{std::size_t(batch)};
  Kernel::initialize(p.data(), rng);
  for (float& v : x.span()) v = rng.normal_float();
  const sac::nn::ConstBatchMap<In> xm = sac::nn::batch_map<In>(std::as_const(x).data(), batch);
  sac::nn::BatchMap<1> ym = sac::nn::batch_map<1>(y.data(), batch);
  for (auto _ : state) {
    if (dots) {
      Kernel::forward(p.data(), nullptr, xm, ym);
    } else {
      ym.noalias() = Kernel::weight(std::as_const(p).data()) * xm;
      Kernel::add_bias(Kernel::bias(std::as_const(p).data()), ym);
    }
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * In * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}
// M, K, N, transposed: forward and input-gradient products (0) and weight gradients (1) at
// hidden 64 to 512 and batch 64 to 1024.
void layer_shapes(benchmark::internal::Benchmark* b) {
  for (auto [m, k, n, t] : {std::array<long, 4>{256, 256, 256, 0}, {256, 256, 256, 1}, {256, 256, 100, 0}, {256, 256, 1024, 0},
                            {256, 1024, 256, 1}, {64, 256, 64, 1}, {64, 1024, 64, 1}, {128, 256, 128, 1}, {128, 1024, 128, 1},
                            {512, 512, 256, 0}, {512, 256, 512, 0}, {512, 256, 512, 1}, {512, 512, 1024, 0}, {512, 1024, 512, 1}}) {
    b->Args({m, k, n, t});
  }
}

// The copy of W to column-major that load() makes for the tiled forward (bytes of W per second).
void BM_ToColumnMajor(benchmark::State& state) {
  const auto r = state.range(0), c = state.range(1);
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(r, c), b(r, c);
  for (auto _ : state) {
    sac::nn::to_column_major(r, c, a.data(), b.data());
    benchmark::DoNotOptimize(b.data());
  }
  state.counters["bytes"] = benchmark::Counter(4.0 * r * c, benchmark::Counter::kIsIterationInvariantRate);
}

// The bfloat16 copies of an r x c W (row-major, as in the parameters): the forward's pairs by a
// column-major copy and interleave_bf16_columns (0, before the twentieth session) or straight from
// W by interleave_bf16_row_major (1, the same words), and act's row-major pairs (2, to_bf16_pairs).
void BM_PackPairs(benchmark::State& state) {
  const auto r = state.range(0), c = state.range(1), kind = state.range(2);
  if (!sac::nn::bf16_gemm_available) return state.SkipWithError("built without AVX512-BF16");
  const Eigen::MatrixXf a = Eigen::MatrixXf::Random(r, c);
  Eigen::MatrixXf columns(r, c);
  std::vector<std::uint32_t> pairs(std::size_t(r * c / 2));
  for (auto _ : state) {
    if (kind == 0) {
      sac::nn::to_column_major(r, c, a.data(), columns.data());
      sac::nn::interleave_bf16_columns(r, c, columns.data(), pairs.data());
    } else if (kind == 1) {
      sac::nn::interleave_bf16_row_major(r, c, a.data(), pairs.data());
    } else {
      sac::nn::to_bf16_pairs(a.data(), r * c, pairs.data());
    }
    benchmark::DoNotOptimize(pairs.data());
  }
  state.counters["bytes"] = benchmark::Counter(4.0 * double(r * c), benchmark::Counter::kIsIterationInvariantRate);
}

// A layer's bias gradient, db = the sum of dy's columns (rows x batch): column_sums (arg 2 = 1)
// against Eigen's rowwise().sum() (arg 2 = 0), which give the same bits (bytes of dy per second).
void BM_BiasGradient(benchmark::State& state) {
  const auto r = state.range(0), n = state.range(1);
  const bool ours = state.range(2) == 1;
  Eigen::MatrixXf dy = Eigen::MatrixXf::Random(r, n);
  Eigen::VectorXf db(r);
  for (auto _ : state) {
    if (ours) {
      sac::nn::column_sums(r, dy.data(), n, db.data());
    } else {
      db.noalias() = dy.rowwise().sum();
    }
    benchmark::DoNotOptimize(db.data());
  }
  state.counters["bytes"] = benchmark::Counter(4.0 * r * n, benchmark::Counter::kIsIterationInvariantRate);
}

// A hidden layer's dL/dx in backward: g_in = f'(y) * W^T g for ReLU, with f' applied as the tiled
// kernel stores g_in (arg 2 = 1) or in a second pass, Relu::backward (arg 2 = 0); the same bits.
template <int H>
void BM_BackwardInputRelu(benchmark::State& state) {
  using Kernel = sac::nn::LinearKernel<H, H, float>;
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  const bool fused = state.range(1) == 1;
  if (fused && !Kernel::fuses_relu_backward) return state.SkipWithError("built without AVX-512: no fused kernel");
  sac::Rng rng(1);
  sac::AlignedBuffer<float> p(Kernel::parameter_count), g(std::size_t(H * batch)), y(std::size_t(H * batch)), g_in(std::size_t(H * batch));
  Kernel::initialize(p.data(), rng);
  for (float& v : g.span()) v = rng.normal_float();
  for (float& v : y.span()) v = std::max(0.0f, rng.normal_float());  // a ReLU's output: about half zeros
  const sac::nn::ConstBatchMap<H, float> gm = sac::nn::batch_map<H>(std::as_const(g).data(), batch);
  const sac::nn::ConstBatchMap<H, float> ym = sac::nn::batch_map<H>(std::as_const(y).data(), batch);
  sac::nn::BatchMap<H, float> out = sac::nn::batch_map<H>(g_in.data(), batch);
  for (auto _ : state) {
    if constexpr (Kernel::fuses_relu_backward) {  // (exists only with the tiled kernel)
      if (fused) Kernel::backward_input_relu(p.data(), gm, out, y.data());
    }
    if (!fused) {
      Kernel::backward_input(p.data(), gm, out);
      sac::nn::Relu::backward(out, ym);
    }
    benchmark::DoNotOptimize(g_in.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * H * H * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}
// An H x H ReLU layer's three products at batch n, as Sequential runs them in an update, with
// every copy and conversion each one makes: the float32 path (0: load()'s column-major copy of W,
// the tiled forward, backward_parameters, backward_input_relu) against bfloat16's (1:
// pack_forward_pairs straight from W, forward_bf16, backward_parameters_bf16, pack_backward_pairs and
// backward_input_relu_bf16).
template <int H>
void BM_LayerProducts(benchmark::State& state) {
  using Kernel = sac::nn::LinearKernel<H, H, float>;
  const auto n = static_cast<Eigen::Index>(state.range(0));
  const bool bf16 = state.range(1) == 1;
  if (bf16 && !Kernel::takes_bf16) return state.SkipWithError("built without AVX512-BF16");
  if (!sac::nn::small_gemm_available) return state.SkipWithError("built without AVX-512: no tiled kernel");
  sac::Rng rng(1);
  const std::size_t columns = std::size_t(H) * std::size_t(n);
  sac::AlignedBuffer<float> p(Kernel::parameter_count), g(Kernel::parameter_count), w_columns(Kernel::weight_count), x(columns),
      y(columns), dy(columns), dx(columns);
  sac::AlignedBuffer<std::uint32_t> w_pairs(Kernel::pair_words), wt_pairs(Kernel::pair_words), x_pairs(columns), dw_x(columns),
      dw_dy(columns), dy_pairs(columns);
  Kernel::initialize(p.data(), rng);
  for (float& v : x.span()) v = std::max(0.0f, rng.normal_float());  // a ReLU's output
  for (float& v : dy.span()) v = rng.normal_float();
  const sac::nn::ConstBatchMap<H, float> xm = sac::nn::batch_map<H>(std::as_const(x).data(), n);
  const sac::nn::ConstBatchMap<H, float> dym = sac::nn::batch_map<H>(std::as_const(dy).data(), n);
  const sac::nn::BatchMap<H, float> ym = sac::nn::batch_map<H>(y.data(), n), dxm = sac::nn::batch_map<H>(dx.data(), n);
  for (auto _ : state) {
    if (!bf16) sac::nn::to_column_major(H, H, p.data(), w_columns.data());
    if constexpr (Kernel::takes_bf16) {  // (the bfloat16 functions exist only where the layer takes them)
      if (bf16) {
        Kernel::pack_forward_pairs(p.data(), w_pairs.data());
        Kernel::template forward_bf16<sac::nn::Relu>(p.data(), w_pairs.data(), xm, x_pairs.data(), ym);
        Kernel::backward_parameters_bf16(g.data(), xm, dym, dw_x.data(), dw_dy.data());
        Kernel::pack_backward_pairs(p.data(), wt_pairs.data());
        Kernel::backward_input_relu_bf16(dym, dxm, x.data(), nullptr, wt_pairs.data(), dy_pairs.data());
      }
    }
    if constexpr (Kernel::fuses_relu_backward) {
      if (!bf16) {
        Kernel::template forward<sac::nn::Relu>(p.data(), w_columns.data(), xm, ym);
        Kernel::backward_parameters(g.data(), xm, dym);
        Kernel::backward_input_relu(p.data(), dym, dxm, x.data());
      }
    }
    benchmark::DoNotOptimize(dx.data());
    benchmark::DoNotOptimize(g.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(3 * 2.0 * H * H * double(n), benchmark::Counter::kIsIterationInvariantRate);
}
}  // namespace

BENCHMARK(BM_FmaPeak);
BENCHMARK(BM_Bf16Peak);
BENCHMARK(BM_LayerProducts<256>)->Args({256, 0})->Args({256, 1});
BENCHMARK(BM_LayerProducts<64>)->Args({100, 0})->Args({100, 1});
BENCHMARK(BM_LinearForward<256, 256>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_GemmForward<256, 256>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_LinearForwardBackward<256, 256>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(sac_bench::BM_GemmForwardBackward<256, 256>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_LinearForward<64, 64>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_GemmForward<64, 64>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_LinearForwardBackward<64, 64>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(sac_bench::BM_GemmForwardBackward<64, 64>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_MlpForward<64>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_MlpForward<256>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_MlpForwardBackward<64>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_MlpForwardBackward<256>)->Arg(1)->Arg(100)->Arg(256);
BENCHMARK(BM_MlpBackwardSwitchedOff<256>)->ArgsProduct({{0, 64, 96}, {1, 2}})->UseRealTime();
BENCHMARK(BM_TiledGemm)->Apply(layer_shapes);
BENCHMARK(BM_Bf16Gemm)->Args({256, 256, 256})->Args({256, 256, 100})->Args({64, 64, 100})->Args({512, 512, 256});
BENCHMARK(BM_MatVec)->ArgsProduct({{32, 64, 128, 256, 512}, {256}, {0, 1, 2}})->ArgsProduct({{64}, {64}, {0, 1, 2}});
BENCHMARK(BM_EigenGemm)->Apply(layer_shapes);
BENCHMARK(BM_LaneMatVec)->ArgsProduct({{256}, {256}, {0, 30, 43, 50, 70}, {0, 1}})->Args({256, 256, 0, 2})->ArgsProduct({{64}, {64}, {0, 43, 50}, {0, 1}})->ArgsProduct({{128}, {128}, {0, 43, 50}, {0, 1}})->ArgsProduct({{512}, {512}, {0, 50}, {0, 1}});
BENCHMARK(BM_ToColumnMajor)->Args({256, 256})->Args({64, 64})->Args({256, 3})->Args({256, 4})->Args({256, 17})->Args({4, 256})->Args({23, 256})->Args({512, 512});
BENCHMARK(BM_PackPairs)->ArgsProduct({{256}, {256}, {0, 1, 2}})->ArgsProduct({{64}, {64}, {0, 1, 2}});
BENCHMARK(BM_BiasGradient)->Args({256, 256, 0})->Args({256, 256, 1})->Args({64, 100, 0})->Args({64, 100, 1});
BENCHMARK(BM_BackwardInputRelu<256>)->Args({256, 0})->Args({256, 1});
BENCHMARK(BM_BackwardInputRelu<64>)->Args({100, 0})->Args({100, 1});
BENCHMARK(BM_HeadForward<12>)->Args({256, 0})->Args({256, 1});
BENCHMARK(BM_HeadForward<4>)->Args({256, 0})->Args({256, 1});
BENCHMARK(BM_HeadForward<2>)->Args({256, 0})->Args({256, 1});
BENCHMARK(BM_QHeadForward<64>)->Args({100, 0})->Args({100, 1});
BENCHMARK(BM_QHeadForward<256>)->Args({256, 0})->Args({256, 1});
BENCHMARK_MAIN();
