// Must not compile: a replay buffer for 1-dimensional actions given a 2-dimensional one.
#include <Eigen/Core>
import sac.rl;

int main() {
  sac::rl::ReplayBuffer<3, 1> buffer(16);
  const sac::rl::Observation<3> s = sac::rl::Observation<3>::Zero();
  const sac::rl::Action<2> a = sac::rl::Action<2>::Zero();
  buffer.add(s, a, 0.0f, s, false);
}
