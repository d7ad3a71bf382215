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

}  // namespace sac_bench
