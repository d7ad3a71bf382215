// Must not compile: a 3 -> 64 layer followed by a 32 -> 1 layer.
import sac.nn;

int main() {
  sac::Rng rng(0);
  sac::nn::Sequential<float, sac::nn::Relu, sac::nn::Dense<3, 64>, sac::nn::Dense<32, 1>> net(rng, 1);
  (void)net;
}
