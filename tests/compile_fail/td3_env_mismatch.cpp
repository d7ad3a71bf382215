// Must not compile: a TD3 agent for 2-dimensional actions trained on Pendulum (1-dimensional).
#include <Eigen/Core>
import sac.envs;

int main() {
  auto agent = sac::rl::Td3Agent<3, 2, sac::nn::Hidden<8, 8>>::create({}, 0).value();
  sac::envs::Pendulum env, eval_env;
  (void)sac::rl::train(agent, env, eval_env, {});
}
