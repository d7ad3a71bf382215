// Must not compile: training on a type that is not an Environment (no step()).
#include <Eigen/Core>
#include <cstdint>
import sac.rl;

struct NoStep {
  static constexpr int observation_size = 3;
  static constexpr int action_size = 1;
  using ObservationType = sac::rl::Observation<3>;
  using ActionType = sac::rl::Action<1>;
  ObservationType reset(std::uint64_t) { return ObservationType::Zero(); }
  ActionType action_low() const { return ActionType(-1.0f); }
  ActionType action_high() const { return ActionType(1.0f); }
};

int main() {
  auto agent = sac::rl::Agent<3, 1, sac::nn::Hidden<8, 8>>::create({}, 0).value();
  NoStep env, eval_env;
  (void)sac::rl::train(agent, env, eval_env, {});
}
