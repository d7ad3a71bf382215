// Labelled `learning`: SAC solves the tutorial's exercise 4 (PointReach) within a bounded budget.
#include <Eigen/Core>
#include <doctest/doctest.h>

import sac.envs;

TEST_CASE("after 20k steps, at least 95% of evaluation episodes reach the target") {
  sac::rl::TrainOptions train;
  train.total_steps = 20000;
  train.start_steps = 1000;
  train.eval_episodes = 100;
  sac::rl::SacOptions options;
  options.batch_size = 128;
  options.actor_lr = options.critic_lr = options.alpha_lr = 1e-3;
  auto agent = sac::rl::Agent<4, 2, sac::nn::Hidden<64, 64>>::create(options, 0).value();
  sac::envs::PointReach env, eval_env;
  const auto result = sac::rl::train(agent, env, eval_env, train);
  REQUIRE(result.has_value());
  CHECK(result->final_eval.success_rate >= 0.95);
  CHECK(result->updates == 20000 - 1000);
}
