// Forward and forward+backward of Linear and the 2-hidden-layer Mlp, beside the plain GEMM of the
// same shapes (the roofline for that shape) and the core's FMA peak, so ratios are read off one run.
// GFLOP/s counters count 2 flops per multiply-add.
#include <Eigen/Core>
#include <benchmark/benchmark.h>

#include <cstddef>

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

// The core's fp32 FMA peak: 16 independent accumulators of 16 floats (one zmm register each with
// AVX-512), each iteration 16 vector FMAs, written as explicit FMAs (the build turns off contraction).
using Vec16 = float __attribute__((ext_vector_type(16)));
void BM_FmaPeak(benchmark::State& state) {
  constexpr int kAcc = 16;
  Vec16 acc[kAcc];
  const Vec16 a = 0.999f, b = 1e-6f;
  for (int k = 0; k < kAcc; ++k) acc[k] = float(k);
  const std::int64_t reps = 1000;
  for (auto _ : state) {
    for (std::int64_t r = 0; r < reps; ++r) {
      for (int k = 0; k < kAcc; ++k) acc[k] = __builtin_elementwise_fma(acc[k], a, b);
    }
    for (int k = 0; k < kAcc; ++k) benchmark::DoNotOptimize(acc[k]);
  }
  state.counters["FLOPS"] = benchmark::Counter(2.0 * kAcc * 16 * double(reps), benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace

BENCHMARK(BM_FmaPeak);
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
BENCHMARK_MAIN();
