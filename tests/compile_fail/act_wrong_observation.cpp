// Must not compile: an agent for 3-dimensional states asked to act on a 4-dimensional observation.
#include <Eigen/Core>
import sac.rl;

int main() {
  auto agent = sac::rl::Agent<3, 1, sac::nn::Hidden<8, 8>>::create({}, 0).value();
  const sac::rl::Observation<4> observation = sac::rl::Observation<4>::Zero();
  (void)agent.act(observation, sac::rl::ActMode::deterministic);
}
