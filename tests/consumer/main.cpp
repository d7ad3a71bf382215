// Uses the installed modules: a small network, one forward and backward, one Adam step.
#include <Eigen/Core>
#include <cstdio>

import sac.nn;

int main() {
  sac::Rng rng(1);
  sac::nn::Mlp<3, 1, sac::nn::Hidden<16, 16>> net(rng, 4);
  sac::nn::Batch<3> x = sac::nn::Batch<3>::Ones(3, 4);
  const float before = net.forward(x)(0, 0);
  sac::nn::Batch<1> dy = sac::nn::Batch<1>::Ones(1, 4);
  net.backward(dy);
  sac::nn::Adam<float> adam(net.parameter_count, {.lr = 1e-2});
  adam.step(net.parameters(), net.gradients());
  const float after = net.forward(x)(0, 0);
  std::printf("consumer: output %.6f -> %.6f after one Adam step\n", double(before), double(after));
  return after < before ? 0 : 1;  // the step descends dL/dy = 1
}
