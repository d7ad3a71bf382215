// Labelled `learning`: SAC really learns a trivial continuous task in every ablation mode that
// should solve it, and so do TD3, DDPG and PPO (bounded steps, no wall-clock thresholds).
#include <Eigen/Core>
#include <doctest/doctest.h>

#include "test_envs.hpp"

import sac.rl;

namespace {
// One-step episodes (terminated every step, so the target is the reward): the optimum is 0 and a
// uniform random policy scores about -0.42.
template <class AgentT>
double run_bandit(AgentT& agent, std::uint64_t seed) {
  sac::test::TargetBandit env;
  sac::rl::ReplayBuffer<2, 1> buffer(10000);
  sac::rl::TransitionBatch<2, 1> batch(64);
  sac::Rng sampler(seed + 100);
  auto obs = env.reset(seed);
  for (int step = 0; step < 3000; ++step) {
    const auto a = step < 200 ? sac::rl::Action<1>(sampler.uniform(-1.0f, 1.0f)) : agent.act(obs, sac::rl::ActMode::stochastic);
    const auto s = env.step(a).value();
    buffer.add(obs, a, float(s.reward), s.observation, s.terminated);
    obs = s.observation;
    if (step >= 200) {
      buffer.sample(sampler, batch);
      (void)agent.update(batch);
    }
  }
  double total = 0;
  sac::test::TargetBandit eval;
  auto o = eval.reset(seed + 7);
  for (int i = 0; i < 500; ++i) {
    const auto s = eval.step(agent.act(o, sac::rl::ActMode::deterministic)).value();
    total += s.reward;
    o = s.observation;
  }
  return total / 500;
}
double train_and_evaluate(sac::rl::SacOptions options, std::uint64_t seed) {
  options.batch_size = 64;
  options.actor_lr = options.critic_lr = options.alpha_lr = 1e-3;
  auto agent = sac::rl::Agent<2, 1, sac::nn::Hidden<64, 64>>::create(options, seed).value();
  return run_bandit(agent, seed);
}
}  // namespace

TEST_CASE("SAC reaches near-optimal reward on a one-step continuous task in every ablation mode") {
  sac::rl::SacOptions automatic;
  sac::rl::SacOptions fixed;
  fixed.alpha_mode = sac::rl::AlphaMode::fixed;
  fixed.alpha = 0.2;
  sac::rl::SacOptions no_entropy = fixed;
  no_entropy.alpha = 0.0;
  sac::rl::SacOptions single_q;
  single_q.twin_critics = false;
  // fixed alpha = 0.2 keeps a wide policy, but its mean still finds the target
  for (auto [name, options] : {std::pair{"auto", automatic}, std::pair{"fixed 0.2", fixed},
                               std::pair{"alpha 0", no_entropy}, std::pair{"single Q", single_q}}) {
    const double reward = train_and_evaluate(options, 1);
    CAPTURE(name);
    CHECK(reward > -0.01);  // random: about -0.42; optimum 0
  }
}

TEST_CASE("TD3 and DDPG reach near-optimal reward on the same one-step task") {
  for (auto [name, options] : {std::pair{"td3", sac::rl::Td3Options{}}, std::pair{"ddpg", sac::rl::ddpg_options()}}) {
    options.batch_size = 64;
    options.actor_lr = options.critic_lr = 1e-3;
    auto agent = sac::rl::Td3Agent<2, 1, sac::nn::Hidden<64, 64>>::create(options, 1).value();
    const double reward = run_bandit(agent, 1);
    CAPTURE(name);
    CHECK(reward > -0.01);  // random: about -0.42; optimum 0
  }
}

TEST_CASE("PPO reaches near-optimal reward on the same one-step task, through train_ppo") {
  sac::rl::PpoOptions options;  // CleanRL's, with shorter rollouts for a task of one-step episodes
  options.rollout_steps = 512;
  options.minibatch_size = 64;
  auto agent = sac::rl::PpoAgent<2, 1>::create(options, 1).value();  // hidden (64, 64), tanh
  sac::test::TargetBandit env, eval_env;
  sac::rl::PpoTrainOptions train;
  train.total_steps = 60000;
  train.eval_episodes = 500;
  const auto summary = sac::rl::train_ppo(agent, env, eval_env, train);
  REQUIRE(summary.has_value());
  CHECK(summary->updates == 60000 / 512);
  CHECK(summary->final_eval.mean_return > -0.01);  // random: about -0.42; optimum 0
}
