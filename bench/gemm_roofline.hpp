// The plain-GEMM roofline of a layer shape: the forward, weight-gradient and input-gradient
// products of an Out x In layer on a batch, with dynamic-size Eigen matrices. Shared by the
// benchmarks so every ratio is read off one run.
#pragma once
#include <Eigen/Core>
#include <benchmark/benchmark.h>

namespace sac_bench {

template <int In, int Out>
void BM_GemmForwardBackward(benchmark::State& state) {
  const auto batch = static_cast<Eigen::Index>(state.range(0));
  Eigen::MatrixXf w = Eigen::MatrixXf::Random(Out, In), x = Eigen::MatrixXf::Random(In, batch);
  Eigen::MatrixXf y(Out, batch), dy = Eigen::MatrixXf::Random(Out, batch), dw(Out, In), dx(In, batch);
  for (auto _ : state) {
    y.noalias() = w * x;
    dw.noalias() = dy * x.transpose();
    dx.noalias() = w.transpose() * dy;
    benchmark::DoNotOptimize(dx.data());
    benchmark::DoNotOptimize(dw.data());
  }
  state.counters["FLOPS"] = benchmark::Counter(3 * 2.0 * In * Out * double(batch), benchmark::Counter::kIsIterationInvariantRate);
}

// The floor of act() at batch 1: y = W x for one N x N layer, where every weight is loaded once
// and used once (no reuse across a batch, unlike a GEMM), so the rate of loading W bounds it.
// Reps x smaller layers of the same size in total (Reps = 16 for 64 x 64: in L1) tell whether
// the bound is the cache level or the load rate itself.
template <int N, int Reps>
void BM_Gemv(benchmark::State& state) {
  Eigen::MatrixXf w = Eigen::MatrixXf::Random(N, N);
  Eigen::VectorXf x = Eigen::VectorXf::Random(N), y(N);
  for (auto _ : state) {
    for (int r = 0; r < Reps; ++r) {
      y.noalias() = w * x;
      benchmark::DoNotOptimize(y.data());
    }
  }
  state.counters["weight_bytes/s"] = benchmark::Counter(double(Reps) * N * N * sizeof(float), benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace sac_bench
