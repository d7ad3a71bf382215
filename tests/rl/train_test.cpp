// The training loop's set-up: TrainOptions::validate_with, make_trainer and train() refuse, as
// Errors, a replay buffer that could never hold a batch and one that cannot be allocated. Its
// run: what a task returns that cannot be learnt from, and a training that diverged, are Errors
// naming the step, and nothing of them is stored. A stop request ends a run early, with no Error.
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <limits>
#include <stdexcept>
#include <stop_token>
#include <string>
#include <thread>
#include <type_traits>
#include <utility>

#include "../support/agent_hash.hpp"
#include "../support/contract_throw.hpp"
#include "test_envs.hpp"

import sac.rl;

namespace train_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SAC_TEST_SANITIZER_ALLOCATOR 1  // ASan and TSan end the process on a failed operator new instead of throwing
#endif
#endif

namespace {
using sac::nn::Hidden;
using sac::test::Fault;
using sac::test::TargetBandit;
using FaultyBandit = sac::test::Faulty<TargetBandit>;
using SmallAgent = sac::rl::Agent<2, 1, Hidden<8, 8>>;

SmallAgent small_agent(int batch_size) {
  sac::rl::SacOptions o;
  o.batch_size = batch_size;
  return SmallAgent::create(o, 0).value();
}

sac::rl::TrainOptions small_train() {
  sac::rl::TrainOptions t;
  t.total_steps = 60;
  t.start_steps = 20;
  t.buffer_capacity = 100;
  t.eval_episodes = 2;
  return t;
}

bool names(const sac::Error& e, const std::string& text) { return e.detail.find(text) != std::string::npos; }

template <class Buffer>
bool all_finite(const Buffer& b) {
  for (auto column : {b.raw_states(), b.raw_actions(), b.raw_rewards(), b.raw_next_states()}) {
    for (float x : column) {
      if (!std::isfinite(x)) return false;
    }
  }
  return true;
}
}  // namespace

TEST_CASE("a replay buffer smaller than one batch is refused: no update would ever run") {
  SmallAgent agent = small_agent(32);
  TargetBandit env, eval_env;
  sac::rl::TrainOptions t = small_train();
  t.buffer_capacity = 31;
  CHECK(t.validate().has_value());  // on their own the loop's options are fine
  const sac::Expected<void> valid = t.validate_with(32);
  REQUIRE_FALSE(valid.has_value());
  CHECK(valid.error().code == sac::ErrorCode::invalid_options);
  CHECK(names(valid.error(), "buffer_capacity (31) must hold one batch (batch_size 32)"));

  const auto made = sac::rl::make_trainer(agent, env, eval_env, t);
  REQUIRE_FALSE(made.has_value());
  CHECK(made.error().detail == valid.error().detail);
  const auto trained = sac::rl::train(agent, env, eval_env, t);
  REQUIRE_FALSE(trained.has_value());
  CHECK(trained.error().detail == valid.error().detail);

  // One batch exactly is enough: updates start once the buffer holds 32 transitions.
  t.buffer_capacity = 32;
  CHECK(t.validate_with(32).has_value());
  const auto summary = sac::rl::train(agent, env, eval_env, t);
  REQUIRE(summary.has_value());
  CHECK(summary->steps == 60);
  CHECK(summary->updates == 60 - 31);
}

TEST_CASE("make_trainer checks the options first, naming the field") {
  SmallAgent agent = small_agent(16);
  TargetBandit env, eval_env;
  sac::rl::TrainOptions t = small_train();
  t.eval_episodes = 0;
  const auto made = sac::rl::make_trainer(agent, env, eval_env, t);
  REQUIRE_FALSE(made.has_value());
  CHECK(made.error().code == sac::ErrorCode::invalid_options);
  CHECK(names(made.error(), "eval_episodes"));
}

TEST_CASE("a replay buffer that cannot be allocated is an out_of_memory Error, and the agent still trains") {
  SmallAgent agent = small_agent(16);
  TargetBandit env, eval_env;
  sac::rl::TrainOptions t = small_train();
  // 2 x capacity floats of states: the byte count does not fit a size_t, refused before allocating.
  t.buffer_capacity = std::numeric_limits<std::size_t>::max() / 2;
  auto made = sac::rl::make_trainer(agent, env, eval_env, t);
  REQUIRE_FALSE(made.has_value());
  CHECK(made.error().code == sac::ErrorCode::out_of_memory);
  CHECK(made.error().message() ==
        "out_of_memory: a replay buffer of " + std::to_string(t.buffer_capacity) + " transitions could not be allocated");
#ifndef SAC_TEST_SANITIZER_ALLOCATOR
  // 2^45 transitions: 2^48 bytes of states alone, more than the address space, so operator new throws.
  t.buffer_capacity = std::size_t{1} << 45;
  const auto trained = sac::rl::train(agent, env, eval_env, t);
  REQUIRE_FALSE(trained.has_value());
  CHECK(trained.error().code == sac::ErrorCode::out_of_memory);
#endif
  t.buffer_capacity = 100;
  const auto summary = sac::rl::train(agent, env, eval_env, t);
  REQUIRE(summary.has_value());
  CHECK(summary->updates == 60 - 20);  // from the first step after the 20 random ones
}

TEST_CASE("a stop request ends a run before its next step, with no Error; a later run goes on in the same bits") {
  SmallAgent whole = small_agent(8), parts = small_agent(8);
  TargetBandit env_w, eval_w, env_p, eval_p;
  sac::rl::Trainer<TargetBandit, 2, 1, Hidden<8, 8>> uninterrupted(whole, env_w, eval_w, small_train());
  REQUIRE(uninterrupted.run(60).has_value());
  sac::rl::Trainer<TargetBandit, 2, 1, Hidden<8, 8>> trainer(parts, env_p, eval_p, small_train());
  // Each TargetBandit episode is one step: the stop asked for at the end of step 30 (an update
  // step) is the last step taken.
  std::stop_source stop;
  sac::rl::TrainCallbacks callbacks;
  callbacks.on_episode = [&](const sac::rl::EpisodeRecord& e) {
    if (e.step == 30) stop.request_stop();
  };
  REQUIRE(trainer.run(60, callbacks, stop.get_token()).has_value());
  CHECK(trainer.steps() == 30);
  CHECK(trainer.updates() == 30 - 20);
  CHECK(trainer.episodes() == 30);
  REQUIRE(trainer.run(60, {}, stop.get_token()).has_value());  // still asked to stop: no step
  CHECK(trainer.steps() == 30);
  REQUIRE(trainer.run(60).has_value());
  CHECK(trainer.steps() == 60);
  CHECK(trainer.updates() == uninterrupted.updates());
  CHECK(sac::test::agent_hash(parts) == sac::test::agent_hash(whole));
}

TEST_CASE("train() stopped early says so and evaluates at the step reached; a stop from another thread ends a long run") {
  {
    SmallAgent agent = small_agent(8);
    TargetBandit env, eval_env;
    std::stop_source stop;
    sac::rl::TrainCallbacks callbacks;
    long long last_eval = -1;
    callbacks.on_episode = [&](const sac::rl::EpisodeRecord& e) {
      if (e.step == 25) stop.request_stop();
    };
    callbacks.on_eval = [&](const sac::rl::EvalRecord& e) { last_eval = e.step; };
    const auto summary = sac::rl::train(agent, env, eval_env, small_train(), callbacks, stop.get_token());
    REQUIRE(summary.has_value());
    CHECK(summary->stopped);
    CHECK(summary->steps == 25);
    CHECK(summary->updates == 5);
    CHECK(summary->final_eval.step == 25);
    CHECK(last_eval == 25);
    const auto whole = sac::rl::train(agent, env, eval_env, small_train());  // no stop asked for
    REQUIRE(whole.has_value());
    CHECK_FALSE(whole->stopped);
    CHECK(whole->steps == 60);
  }
  // A million steps, stopped by another thread once the first update has run.
  SmallAgent agent = small_agent(8);
  TargetBandit env, eval_env;
  sac::rl::TrainOptions t = small_train();
  t.total_steps = 1'000'000;
  t.log_interval = 1;
  std::atomic<bool> updated{false};
  sac::rl::TrainCallbacks callbacks;
  callbacks.on_update = [&](long long, const sac::rl::UpdateStats&) { updated.store(true); };
  std::stop_source stop;
  // (Its own stop token ends its wait if train() returns without an update: the join then ends.)
  std::jthread stopper([&](std::stop_token own) {
    while (!updated.load() && !own.stop_requested()) std::this_thread::yield();
    stop.request_stop();
  });
  const auto summary = sac::rl::train(agent, env, eval_env, t, callbacks, stop.get_token());
  REQUIRE(summary.has_value());
  CHECK(summary->stopped);
  CHECK(summary->updates >= 1);
  CHECK(summary->steps < t.total_steps);
  CHECK(summary->final_eval.step == summary->steps);
}

TEST_CASE("a callback or task that throws leaves its step half done: every later run() is an invalid_state Error naming it") {
  // Each TargetBandit episode is one step; step 29 (the 30th) ends an episode and updates.
  enum class Thrower { on_episode, on_update, task, evaluation };
  for (const Thrower thrower : {Thrower::on_episode, Thrower::on_update, Thrower::task, Thrower::evaluation}) {
    CAPTURE(int(thrower));
    SmallAgent agent = small_agent(8);
    FaultyBandit env, eval_env;
    if (thrower == Thrower::task) {
      env.fault = Fault::exception;
      env.at = 29;
    }
    sac::rl::TrainOptions t = small_train();
    t.log_interval = 1;
    sac::rl::Trainer<FaultyBandit, 2, 1, Hidden<8, 8>> trainer(agent, env, eval_env, t);
    sac::rl::TrainCallbacks callbacks;
    callbacks.on_episode = [&](const sac::rl::EpisodeRecord& e) {
      if (thrower == Thrower::on_episode && e.step == 30) throw std::runtime_error("the callback failed");
    };
    callbacks.on_update = [&](long long step, const sac::rl::UpdateStats&) {
      if (thrower == Thrower::on_update && step == 30) throw std::runtime_error("the callback failed");
    };
    long long torn_at = 29;
    if (thrower == Thrower::evaluation) {
      REQUIRE(trainer.run(40, callbacks).has_value());
      eval_env.fault = Fault::exception;
      eval_env.at = eval_env.calls;  // the evaluation's first step throws, its seeds half drawn
      CHECK_THROWS_AS((void)trainer.evaluate_now(), std::runtime_error);
      torn_at = 40;
    } else {
      CHECK_THROWS_AS((void)trainer.run(60, callbacks), std::runtime_error);
    }
    REQUIRE(trainer.torn_step().has_value());
    CHECK(*trainer.torn_step() == torn_at);
    CHECK(trainer.steps() == torn_at);
    for (int again = 0; again < 2; ++again) {
      const auto r = trainer.run(60, callbacks);
      REQUIRE_FALSE(r.has_value());
      CHECK(r.error().code == sac::ErrorCode::invalid_state);
      CHECK(r.error().message() == "invalid_state: run: training step " + std::to_string(torn_at) +
                                       " was left half done by an exception (from a callback or the task): load a checkpoint into "
                                       "this Trainer, or make a new one");
      CHECK(trainer.steps() == torn_at);
    }
  }
  // Without a throw nothing is torn.
  SmallAgent agent = small_agent(8);
  TargetBandit env, eval_env;
  sac::rl::Trainer<TargetBandit, 2, 1, Hidden<8, 8>> trainer(agent, env, eval_env, small_train());
  REQUIRE(trainer.run(60).has_value());
  CHECK_FALSE(trainer.torn_step().has_value());
}

TEST_CASE("a Trainer is moved, not copied: the new one trains on, and the moved-from one refuses to run") {
  static_assert(!std::is_copy_constructible_v<sac::rl::Trainer<TargetBandit, 2, 1, Hidden<8, 8>>>,
                "a copy would drive the same agent from a second loop state");
  sac::test::ThrowOnContract throwing;
  SmallAgent whole = small_agent(8), parts = small_agent(8);
  TargetBandit env_w, eval_w, env_p, eval_p;
  sac::rl::Trainer<TargetBandit, 2, 1, Hidden<8, 8>> uninterrupted(whole, env_w, eval_w, small_train());
  REQUIRE(uninterrupted.run(60).has_value());
  sac::rl::Trainer<TargetBandit, 2, 1, Hidden<8, 8>> first(parts, env_p, eval_p, small_train());
  REQUIRE(first.run(30).has_value());
  sac::rl::Trainer<TargetBandit, 2, 1, Hidden<8, 8>> second = std::move(first);
  CHECK_THROWS_AS((void)first.run(60), sac::test::ContractBroken);
  CHECK(second.steps() == 30);
  REQUIRE(second.run(60).has_value());
  CHECK(second.updates() == uninterrupted.updates());
  CHECK(sac::test::agent_hash(parts) == sac::test::agent_hash(whole));
}

TEST_CASE("a task whose action bounds cannot be rescaled to is refused by the training loop and by evaluate(), before a step") {
  // Gymnasium's Box(-inf, inf): every action was rescaled to NaN and given to the task, which
  // blamed the action (or returned NaN, blamed on the task).
  sac::test::Rebounded<TargetBandit> env, eval_env;
  env.low = eval_env.low = TargetBandit::ActionType::Constant(-std::numeric_limits<float>::infinity());
  env.high = eval_env.high = TargetBandit::ActionType::Constant(std::numeric_limits<float>::infinity());
  SmallAgent agent = small_agent(16);
  auto made = sac::rl::make_trainer(agent, env, eval_env, small_train());
  REQUIRE(made.has_value());
  const auto run = made->run(30);
  REQUIRE_FALSE(run.has_value());
  CHECK(run.error().code == sac::ErrorCode::invalid_argument);
  CHECK(run.error().detail.rfind("training: the task's action_low[0] = -inf, action_high[0] = inf: each bound must be finite", 0) == 0);
  CHECK(made->steps() == 0);
  CHECK(made->buffer().size() == 0);
  sac::Rng seeds(7);
  const auto e = sac::rl::evaluate(agent, eval_env, 2, seeds);
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == sac::ErrorCode::invalid_argument);
  CHECK(names(e.error(), "evaluate: the task's action_low[0] = -inf"));
  // Bounds the task corrects are taken from the next run on.
  env.low = eval_env.low = TargetBandit::ActionType::Constant(-1.0f);
  env.high = eval_env.high = TargetBandit::ActionType::Constant(1.0f);
  REQUIRE(made->run(30).has_value());
  CHECK(made->steps() == 30);
}

TEST_CASE("evaluate() over no episodes is an error, not a NaN mean") {
  SmallAgent agent = small_agent(16);
  TargetBandit env;
  sac::Rng seeds(7);
  const auto none = sac::rl::evaluate(agent, env, 0, seeds);
  REQUIRE_FALSE(none.has_value());
  CHECK(none.error().code == sac::ErrorCode::invalid_argument);
  CHECK(names(none.error(), "episodes must be >= 1, not 0"));
  const auto three = sac::rl::evaluate(agent, env, 3, seeds);
  REQUIRE(three.has_value());
  CHECK(std::isfinite(three->mean_return));
  CHECK(three->success_rate == 1.0);  // every bandit episode ends terminated after one step
}

TEST_CASE("evaluate() on a task that never ends an episode is an error after max_episode_steps, not a loop without end") {
  SmallAgent agent = small_agent(16);
  sac::test::Endless env;
  sac::Rng seeds(7);
  const auto endless = sac::rl::evaluate(agent, env, 2, seeds, 500);
  REQUIRE_FALSE(endless.has_value());
  CHECK(endless.error().code == sac::ErrorCode::invalid_argument);
  CHECK(names(endless.error(), "evaluation episode 0 did not end within 500 steps: the task has no time limit (wrap it in TimeLimit)"));
  CHECK(env.t == 500);  // 500 steps taken, not one more
  const auto zero = sac::rl::evaluate(agent, env, 2, seeds, 0);
  REQUIRE_FALSE(zero.has_value());
  CHECK(names(zero.error(), "max_episode_steps must be >= 1, not 0"));
  // Within a time limit the same task evaluates.
  sac::rl::TimeLimit<sac::test::Endless> limited(sac::test::Endless{}, 500);
  const auto ended = sac::rl::evaluate(agent, limited, 2, seeds, 500);
  REQUIRE(ended.has_value());
  CHECK(ended->success_rate == 0.0);  // truncated, not terminated
  // The training loop's evaluations take the limit from TrainOptions.
  sac::test::Endless train_env, eval_env;
  sac::rl::TrainOptions t = small_train();
  t.eval_max_episode_steps = 300;
  const auto trained = sac::rl::train(agent, train_env, eval_env, t);
  REQUIRE_FALSE(trained.has_value());
  CHECK(names(trained.error(), "evaluation episode 0 did not end within 300 steps"));
  t.eval_max_episode_steps = 0;
  const auto invalid = sac::rl::make_trainer(agent, train_env, eval_env, t);
  REQUIRE_FALSE(invalid.has_value());
  CHECK(names(invalid.error(), "eval_max_episode_steps must be >= 1"));
}

TEST_CASE("the training loop refuses a task's NaN or Inf, and a reward beyond float, naming the step, and stores none of it") {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  struct Case {
    Fault fault;
    long long at;
    double value;
    std::string detail;
  };
  // Steps 0-19 are random actions; the updates begin at step 20.
  for (const Case& c : {Case{Fault::observation, 12, nan, "training step 12: the task's observation[1] is NaN (not stored)"},
                        Case{Fault::observation, 30, -inf, "training step 30: the task's observation[1] is Inf (not stored)"},
                        Case{Fault::reward, 30, nan, "training step 30: the task's reward is NaN (not stored)"},
                        Case{Fault::reward, 5, inf, "training step 5: the task's reward is Inf (not stored)"},
                        Case{Fault::reward, 30, -1e39, "training step 30: the task's reward -1e+39 is beyond float's range (not stored)"}}) {
    CAPTURE(c.detail);
    SmallAgent agent = small_agent(16);
    FaultyBandit env, eval_env;
    env.fault = c.fault;
    env.at = c.at;
    env.value = c.value;
    auto trainer = sac::rl::make_trainer(agent, env, eval_env, small_train()).value();
    const sac::Expected<void> r = trainer.run(60);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == sac::ErrorCode::non_finite);
    CHECK(r.error().detail == c.detail);
    CHECK(trainer.steps() == c.at);
    CHECK(trainer.buffer().size() == std::size_t(c.at));  // the steps before it, and not it
    CHECK(trainer.updates() == std::max(0LL, c.at - 20));
    CHECK(all_finite(trainer.buffer()));
  }
  // A reward within float's range is stored (no updates here: the critics' squares would overflow).
  SmallAgent agent = small_agent(16);
  FaultyBandit env, eval_env;
  env.fault = Fault::reward;
  env.at = 30;
  env.value = -3e38;
  sac::rl::TrainOptions t = small_train();
  t.start_steps = t.total_steps;
  auto trainer = sac::rl::make_trainer(agent, env, eval_env, t).value();
  REQUIRE(trainer.run(60).has_value());
  CHECK(trainer.buffer().raw_rewards()[30] == -3e38f);
}

TEST_CASE("a NaN first observation from a reset stops the run after the step before it; the next run resets again") {
  SmallAgent agent = small_agent(16);
  FaultyBandit env, eval_env;  // every bandit episode is one step, so a reset follows every step
  env.fault = Fault::reset;
  env.at = 30;
  env.value = std::numeric_limits<double>::quiet_NaN();
  auto trainer = sac::rl::make_trainer(agent, env, eval_env, small_train()).value();
  const sac::Expected<void> r = trainer.run(60);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == sac::ErrorCode::non_finite);
  CHECK(r.error().detail == "training step 31: the task's reset observation[0] is NaN");
  CHECK(trainer.steps() == 31);  // step 30 was taken and stored; its update was not
  CHECK(trainer.buffer().size() == 31);
  CHECK(trainer.updates() == 10);
  CHECK(trainer.episodes() == 31);
  CHECK(trainer.loop_state().observation.allFinite());
  REQUIRE(trainer.run(60).has_value());  // the fault fires once: this run resets and goes on
  CHECK(trainer.steps() == 60);
  CHECK(trainer.updates() == 10 + 29);
  CHECK(all_finite(trainer.buffer()));
}

TEST_CASE("a training that diverges stops with an Error naming the step, not with NaN parameters run to the end") {
  for (const double lr : {1e6, 1e12}) {
    CAPTURE(lr);
    sac::rl::SacOptions o;
    o.batch_size = 16;
    o.actor_lr = o.critic_lr = lr;
    SmallAgent agent = SmallAgent::create(o, 0).value();
    TargetBandit env, eval_env;  // checks nothing of the actions it is given
    auto trainer = sac::rl::make_trainer(agent, env, eval_env, small_train()).value();
    const sac::Expected<void> r = trainer.run(60);
    REQUIRE_FALSE(r.has_value());
    CAPTURE(r.error().detail);
    CHECK(r.error().code == sac::ErrorCode::non_finite);
    // Caught at an update's measures (its step is stored and counted), or at the next step's action
    // when the update's Adam step made the parameters NaN (its losses, computed before it, were
    // finite; that step is not taken).
    const bool at_update = r.error().detail.starts_with("training step " + std::to_string(trainer.steps() - 1) + ", update " +
                                                        std::to_string(trainer.updates()) + ": ");
    const bool at_action = r.error().detail.starts_with("training step " + std::to_string(trainer.steps()) + ": the policy's action");
    CHECK(at_update != at_action);
    CHECK(trainer.buffer().size() == std::size_t(trainer.steps()));
    CHECK(names(r.error(), "training diverged"));
    CHECK(trainer.steps() >= 20);
    CHECK(trainer.steps() < 60);
    // train() returns the same Error, not a summary with a NaN return.
    SmallAgent again = SmallAgent::create(o, 0).value();
    const auto summary = sac::rl::train(again, env, eval_env, small_train());
    REQUIRE_FALSE(summary.has_value());
    CHECK(summary.error().detail == r.error().detail);
  }
}

TEST_CASE("evaluate() refuses a NaN or Inf observation or reward, and a NaN action, naming the episode and step") {
  SmallAgent agent = small_agent(16);
  sac::Rng seeds(7);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto evaluated = [&](Fault fault, long long at, double value) {
    FaultyBandit env;  // one step per episode: step k is episode k's step 0
    env.fault = fault;
    env.at = at;
    env.value = value;
    return sac::rl::evaluate(agent, env, 5, seeds);
  };
  const auto obs = evaluated(Fault::observation, 2, std::numeric_limits<double>::infinity());
  REQUIRE_FALSE(obs.has_value());
  CHECK(obs.error().code == sac::ErrorCode::non_finite);
  CHECK(obs.error().detail == "evaluation episode 2, step 0: the task's observation[1] is Inf");
  const auto reward = evaluated(Fault::reward, 4, nan);
  REQUIRE_FALSE(reward.has_value());
  CHECK(reward.error().detail == "evaluation episode 4, step 0: the task's reward is NaN");
  const auto reset = evaluated(Fault::reset, 0, nan);
  REQUIRE_FALSE(reset.has_value());
  CHECK(reset.error().detail == "evaluation episode 1, step 0: the task's reset observation[0] is NaN");
  // A finite reward beyond float's range is summed: evaluation stores nothing.
  const auto large = evaluated(Fault::reward, 1, 1e39);
  REQUIRE(large.has_value());
  CHECK(large->mean_return > 1e38);
  // A policy that is not finite acts NaN.
  agent.policy().network().parameters()[0] = std::numeric_limits<float>::quiet_NaN();
  const auto diverged = evaluated(Fault::none, 0, 0);
  REQUIRE_FALSE(diverged.has_value());
  CHECK(diverged.error().detail == "evaluation episode 0, step 0: the policy's action[0] is NaN (the agent's parameters are not finite, or overflow)");
}

}  // namespace train_test
