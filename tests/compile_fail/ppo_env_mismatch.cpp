// Must not compile: a PPO agent for 2-dimensional states trained on Pendulum (3-dimensional).
#include <Eigen/Core>
import sac.envs;

int main() {
  auto agent = sac::rl::PpoAgent<2, 1>::create({}, 0).value();
  sac::envs::Pendulum env, eval_env;
  (void)sac::rl::train_ppo(agent, env, eval_env, {});
}
