// Must not compile: twin critics for 1-dimensional actions given a 2-row batch of actions.
#include <Eigen/Core>
import sac.rl;

int main() {
  sac::Rng rng(0);
  sac::rl::TwinCritic<3, 1, sac::nn::Hidden<8, 8>> critic(rng, 8);
  sac::nn::Batch<3> states = sac::nn::Batch<3>::Zero(3, 8);
  sac::nn::Batch<2> actions = sac::nn::Batch<2>::Zero(2, 8);
  critic.forward(states, actions);
}
