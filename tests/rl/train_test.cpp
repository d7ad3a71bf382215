// The training loop's set-up: TrainOptions::validate_with, make_trainer and train() refuse, as
// Errors, a replay buffer that could never hold a batch and one that cannot be allocated.
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <cstddef>
#include <limits>
#include <string>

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
using sac::test::TargetBandit;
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

}  // namespace train_test
