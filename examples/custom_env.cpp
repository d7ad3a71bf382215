// The tutorial's exercise 4: a user-defined environment that satisfies sac::rl::Environment,
// trained with SAC. The task is written here on purpose (the library's own sac::envs::PointReach
// is the same task): a point moves by 0.1 a towards the target (0.5, 0.5).
// Usage: custom_env [steps (default 20000)]
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "whole_number.hpp"

import sac;

// A task needs: compile-time sizes, the two vector types, reset(seed), step(action) returning
// Expected<Step<S>>, and action bounds.
struct Reaching {
  static constexpr int observation_size = 4;  // position and target
  static constexpr int action_size = 2;       // velocity in [-1, 1]^2
  using ObservationType = sac::rl::Observation<4>;
  using ActionType = sac::rl::Action<2>;

  ObservationType reset(std::uint64_t seed) {
    sac::Rng rng(seed);  // the library's generator: the same numbers on every platform
    x = rng.uniform(-1.0, 1.0);
    y = rng.uniform(-1.0, 1.0);
    steps = 0;
    return obs();
  }
  sac::Expected<sac::rl::Step<4>> step(const ActionType& a) {
    if (!std::isfinite(a[0]) || !std::isfinite(a[1])) return sac::fail(sac::ErrorCode::non_finite, "Reaching: bad action");
    x = std::clamp(x + double(a[0]) * 0.1, -1.0, 1.0);
    y = std::clamp(y + double(a[1]) * 0.1, -1.0, 1.0);
    const double dist = std::hypot(x - 0.5, y - 0.5);
    const bool done = dist < 0.05;
    return sac::rl::Step<4>{obs(), -dist, done, !done && ++steps >= 100};
  }
  ActionType action_low() const { return ActionType::Constant(-1.0f); }
  ActionType action_high() const { return ActionType::Constant(1.0f); }

  ObservationType obs() const { return ObservationType(float(x), float(y), 0.5f, 0.5f); }
  double x = 0, y = 0;
  int steps = 0;
};
static_assert(sac::rl::Environment<Reaching>);

int main(int argc, char** argv) {
  sac::rl::TrainOptions train;
  constexpr const char* usage_line = "usage: custom_env [steps, a whole number >= 1 (default 20000)]\n";
  if (argc > 1) {  // the step budget, a whole number (20000 without one)
    if (std::string_view(argv[1]) == "--help" || std::string_view(argv[1]) == "-h") {
      std::fputs(usage_line, stdout);
      return 0;
    }
    if (!sac_examples::parse_whole(argv[1], train.total_steps) || train.total_steps < 1 || argc > 2) {
      std::fputs(usage_line, stderr);
      return 2;
    }
  }
  train.start_steps = std::min<long long>(1000, train.total_steps / 4);
  train.eval_episodes = 100;
  sac::rl::SacOptions options;
  options.batch_size = 128;
  options.actor_lr = options.critic_lr = options.alpha_lr = 1e-3;
  auto agent = sac::rl::Agent<4, 2, sac::nn::Hidden<64, 64>>::create(options, 0).value();
  // sac::rl::Agent<3, 2> wrong = ...; train(wrong, env, ...) would not compile:
  //   "SAC_OBSERVATION_SIZE_MISMATCH: the environment's observation_size differs from the agent's state size"
  Reaching env, eval_env;
  const auto result = sac::rl::train(agent, env, eval_env, train);
  if (!result) {
    std::fprintf(stderr, "custom_env: %s\n", result.error().message().c_str());
    return 1;
  }
  std::printf("custom_env: %lld steps; %.0f%% of %d evaluation episodes reached the target (mean return %.2f)\n",
              result->steps, 100.0 * result->final_eval.success_rate, train.eval_episodes, result->final_eval.mean_return);
  return 0;
}
