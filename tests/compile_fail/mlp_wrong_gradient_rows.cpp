// Must not compile: the backward of an Mlp with 1 output given a 2-row dL/dy.
#include <Eigen/Core>
import sac.nn;

int main() {
  sac::Rng rng(0);
  sac::nn::Mlp<3, 1, sac::nn::Hidden<64, 64>> net(rng, 8);
  (void)net.forward(sac::nn::Batch<3>::Zero(3, 8));
  sac::nn::Batch<2> dy = sac::nn::Batch<2>::Zero(2, 8);
  net.backward(dy);
}
