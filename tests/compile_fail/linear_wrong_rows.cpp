// Must not compile: a Linear<3, 256> fed with a 4-row batch.
#include <Eigen/Core>
import sac.nn;

int main() {
  sac::Rng rng(0);
  sac::nn::Linear<3, 256> layer(rng);
  sac::nn::Batch<4> x = sac::nn::Batch<4>::Zero(4, 8);
  sac::nn::Batch<256> y(256, 8);
  layer.forward(x, y);
}
