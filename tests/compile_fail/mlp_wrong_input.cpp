// Must not compile: an Mlp with 3 inputs given a 4-row batch.
#include <Eigen/Core>
import sac.nn;

int main() {
  sac::Rng rng(0);
  sac::nn::Mlp<3, 1, sac::nn::Hidden<64, 64>> net(rng, 8);
  sac::nn::Batch<4> x = sac::nn::Batch<4>::Zero(4, 8);
  (void)net.forward(x);
}
