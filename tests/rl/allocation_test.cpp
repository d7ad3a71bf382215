#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cstddef>
#include <utility>

#include "../support/allocation_counter.hpp"
#include "test_envs.hpp"

import sac.rl;

namespace {
// Allocations during `rounds` rounds of act (stochastic and deterministic), replay add and
// sampling, and update, after one warm-up update, for an agent at Pendulum sizes and batch 256.
template <class AgentT>
std::size_t hot_path_allocations(AgentT& agent, int rounds) {
  sac::rl::ReplayBuffer<3, 1> buffer(1000);
  sac::rl::TransitionBatch<3, 1> batch(256);
  sac::Rng rng(2);
  const sac::rl::Observation<3> s(0.1f, 0.2f, 0.3f);
  for (int k = 0; k < 300; ++k) buffer.add(s, sac::rl::Action<1>(0.5f), -1.0f, s, false);
  buffer.sample(rng, batch);
  (void)agent.update(batch);
  sac::test::AllocationScope scope;
  for (int i = 0; i < rounds; ++i) {
    (void)agent.act(s, sac::rl::ActMode::stochastic);
    (void)agent.act(s, sac::rl::ActMode::deterministic);
    buffer.add(s, sac::rl::Action<1>(0.5f), -1.0f, s, false);
    buffer.sample(rng, batch);
    (void)agent.update(batch);
  }
  return scope.count();
}
}  // namespace

TEST_CASE("act, replay sampling and update allocate nothing after construction, on 1 and 2 threads") {
  for (const auto [threads, twin] : {std::pair{1, true}, std::pair{1, false}, std::pair{2, true}, std::pair{2, false}}) {
    sac::rl::SacOptions options;
    options.twin_critics = twin;
    options.threads = threads;
    auto agent = sac::rl::Agent<3, 1>::create(options, 1).value();  // hidden (256, 256), batch 256
    const std::size_t allocations = hot_path_allocations(agent, 3);  // read before doctest's CAPTURE, which allocates
    CAPTURE(twin);
    CAPTURE(threads);
    CHECK(allocations == 0);
  }
}

TEST_CASE("with bfloat16 products too, act, replay sampling and update allocate nothing after construction") {
  if (!sac::nn::bf16_gemm_available) return;
  for (const int threads : {1, 2}) {
    sac::rl::SacOptions options;
    options.threads = threads;
    options.products = sac::nn::Products::bfloat16;
    auto agent = sac::rl::Agent<3, 1>::create(options, 1).value();
    const std::size_t allocations = hot_path_allocations(agent, 3);
    CAPTURE(threads);
    CHECK(allocations == 0);
  }
}

TEST_CASE("TD3 and DDPG: act and update allocate nothing after construction, on 1 and 2 threads, in float32 and bfloat16") {
  for (const auto [threads, ddpg] : {std::pair{1, false}, std::pair{1, true}, std::pair{2, false}, std::pair{2, true}}) {
    for (const bool bf16 : {false, true}) {
      if (bf16 && !sac::nn::bf16_gemm_available) continue;
      sac::rl::Td3Options options = ddpg ? sac::rl::ddpg_options() : sac::rl::Td3Options{};
      options.threads = threads;
      options.products = bf16 ? sac::nn::Products::bfloat16 : sac::nn::Products::float32;
      auto agent = sac::rl::Td3Agent<3, 1>::create(options, 1).value();  // hidden (256, 256), batch 256
      // four rounds: both kinds of TD3 update (critics only; critics, actor and targets)
      const std::size_t allocations = hot_path_allocations(agent, 4);
      CAPTURE(ddpg);
      CAPTURE(threads);
      CAPTURE(bf16);
      CHECK(allocations == 0);
    }
  }
}

TEST_CASE("PPO: act, the rollout's sample and the update allocate nothing after construction") {
  sac::rl::PpoOptions options;  // CleanRL's: hidden (64, 64), rollouts of 2048, minibatches of 64
  auto agent = sac::rl::PpoAgent<3, 1>::create(options, 1).value();
  sac::rl::PpoRollout<3, 1> rollout(2048);
  const sac::rl::Observation<3> s(0.1f, 0.2f, 0.3f);
  auto fill = [&] {
    rollout.clear();
    for (int t = 0; t < 2048; ++t) {
      agent.observe(s);
      const sac::nn::Vector<3, float> x = agent.normalize(s);
      const auto smp = agent.sample(x);
      rollout.add(x, smp.action, smp.log_prob, smp.value, -1.0f, t % 200 == 199);
    }
    rollout.compute_advantages(0.0f, 0.99, 0.95);
  };
  fill();
  (void)agent.update(rollout);
  sac::test::AllocationScope scope;
  (void)agent.act(s, sac::rl::ActMode::stochastic);
  (void)agent.act(s, sac::rl::ActMode::deterministic);
  fill();
  (void)agent.update(rollout);
  const std::size_t allocations = scope.count();
  CHECK(allocations == 0);
}

TEST_CASE("the training loop allocates nothing per step once it runs: its checks of what the task returns, of the actions and of each update's measures too") {
  for (const int threads : {1, 2}) {
    sac::rl::SacOptions options;
    options.batch_size = 32;
    options.threads = threads;
    auto agent = sac::rl::Agent<2, 1, sac::nn::Hidden<64, 64>>::create(options, 1).value();
    sac::test::TargetBandit env, eval_env;  // one-step episodes: a reset after every step
    sac::rl::TrainOptions t;
    t.total_steps = 400;
    t.start_steps = 50;
    t.buffer_capacity = 1000;
    t.eval_interval = 100;  // evaluate() inside the loop too
    t.eval_episodes = 3;
    auto trainer = sac::rl::make_trainer(agent, env, eval_env, t).value();
    REQUIRE(trainer.run(100).has_value());  // random actions, then the policy's and the first updates
    sac::test::AllocationScope scope;
    const bool ran = trainer.run(400).has_value();
    const std::size_t allocations = scope.count();
    CAPTURE(threads);
    CHECK(ran);
    CHECK(trainer.updates() == 400 - 50);
    CHECK(allocations == 0);
  }
}
