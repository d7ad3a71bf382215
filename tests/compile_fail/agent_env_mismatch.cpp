// Must not compile: an agent for 4-dimensional states trained on Pendulum (3-dimensional).
#include <Eigen/Core>
import sac.envs;

int main() {
  auto agent = sac::rl::Agent<4, 1, sac::nn::Hidden<8, 8>>::create({}, 0).value();
  sac::envs::Pendulum env, eval_env;
  (void)sac::rl::train(agent, env, eval_env, {});
}
