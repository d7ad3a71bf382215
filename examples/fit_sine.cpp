// sac.nn on its own: fit y = sin(3x) on [-1, 1] with a 1 -> 64 -> 64 -> 1 ReLU network and Adam,
// printing the mean squared error as it falls. Usage: fit_sine [steps (default 2000)]
#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "whole_number.hpp"

import sac.nn;

int main(int argc, char** argv) {
  int steps = 2000;
  constexpr const char* usage_line = "usage: fit_sine [steps, a whole number >= 0 (default 2000)]\n";
  if (argc > 1) {
    if (std::string_view(argv[1]) == "--help" || std::string_view(argv[1]) == "-h") {
      std::fputs(usage_line, stdout);
      return 0;
    }
    if (!sac_examples::parse_whole(argv[1], steps) || steps < 0 || argc > 2) {
      std::fputs(usage_line, stderr);
      return 2;
    }
  }
  constexpr int batch = 128;
  sac::Rng rng(0);
  sac::nn::Mlp<1, 1, sac::nn::Hidden<64, 64>> net(rng, batch);
  sac::nn::Adam<float> adam(net.parameter_count, {.lr = 3e-3});
  sac::nn::Batch<1> x(1, batch), y(1, batch), dy(1, batch);
  float first = 0, last = 0;
  for (int step = 0; step <= steps; ++step) {
    for (int i = 0; i < batch; ++i) {
      x(0, i) = rng.uniform(-1.0f, 1.0f);
      y(0, i) = std::sin(3.0f * x(0, i));
    }
    const sac::nn::ConstBatchMap<1> pred = net.forward(x);
    dy = (pred - y) * (2.0f / batch);  // L = mean((pred - y)^2), dL/dpred = 2 (pred - y) / B
    const float mse = (pred - y).squaredNorm() / batch;
    net.backward(dy);
    adam.step(net.parameters(), net.gradients());
    if (step == 0) first = mse;
    last = mse;
    if (step % 500 == 0) std::printf("step %5d  mse %.5f\n", step, double(mse));
  }
  std::printf("mse %.5f -> %.5f\n", double(first), double(last));
  return last < 0.5f * first ? EXIT_SUCCESS : EXIT_FAILURE;
}
