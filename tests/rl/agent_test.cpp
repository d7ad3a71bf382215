#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "../support/agent_hash.hpp"
#include "../support/contract_throw.hpp"
#include "../support/gradcheck.hpp"
#include "../support/invalid_options.hpp"
#include "../support/non_finite_act.hpp"
#include "batches.hpp"

import sac.rl;

namespace agent_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::nn::Hidden;
using sac::rl::SacOptions;
using SmallAgent = sac::rl::Agent<3, 2, Hidden<7, 5>, double>;

SacOptions small_options() {
  SacOptions o;
  o.batch_size = 6;
  o.policy.log_std_min = -5.0;
  return o;
}

using sac::test::fill_batch;
using sac::test::fill_float_batch;

}  // namespace

TEST_CASE("every invalid option is refused with an error naming its field") {
  using O = SacOptions;
  sac::test::check_invalid_options<O>(
      {
          {"actor_lr", [](O& o) { o.actor_lr = 0; }},
          {"critic_lr", [](O& o) { o.critic_lr = -1e-3; }},
          {"alpha_lr", [](O& o) { o.alpha_lr = std::nan(""); }},
          {"gamma", [](O& o) { o.gamma = 1.5; }},
          {"gamma", [](O& o) { o.gamma = -0.1; }},
          {"tau", [](O& o) { o.tau = 0.0; }},
          {"tau", [](O& o) { o.tau = 1.01; }},
          {"batch_size", [](O& o) { o.batch_size = 0; }},
          {"batch_size must be in [1, 65536], not 65537", [](O& o) { o.batch_size = sac::rl::max_batch_size + 1; }},
          {"alpha must", [](O& o) { o.alpha = -0.2; }},
          {"initial_log_alpha", [](O& o) { o.initial_log_alpha = INFINITY; }},
          {"target_entropy", [](O& o) { o.target_entropy = NAN; }},
          {"log_std_min must be <", [](O& o) { o.policy.log_std_min = 2.0; }},
          {"adam_beta1", [](O& o) { o.adam_beta1 = 1.0; }},
          {"adam_beta2", [](O& o) { o.adam_beta2 = -0.5; }},
          {"adam_eps", [](O& o) { o.adam_eps = -1.0; }},
          // Finite doubles that the float32 agent could not hold: each ran before, and most failed
          // later as a "diverged" training or an unsaveable log_alpha, after the run folder was
          // written; a rate of 1e-50 (0 in float32) learnt nothing.
          {"actor_lr must be > 0 and finite in float32", [](O& o) { o.actor_lr = 1e39; }},
          {"alpha_lr must be > 0 and finite in float32", [](O& o) { o.alpha_lr = 1e-50; }},
          {"critic_lr / (1 - adam_beta1)", [](O& o) { o.critic_lr = 1e38; }},
          {"alpha must", [](O& o) { o.alpha = 1e39; }},
          {"initial_log_alpha", [](O& o) { o.initial_log_alpha = 89.0; }},
          {"initial_log_alpha", [](O& o) { o.initial_log_alpha = -1e300; }},
          {"target_entropy", [](O& o) { o.target_entropy = -1e39; }},
          {"log_std_max", [](O& o) { o.policy.log_std_max = 1000.0; }},
          {"log_std_min", [](O& o) { o.policy.log_std_min = -100.0; }},
          {"adam_eps", [](O& o) { o.adam_eps = 1e39; }},
      },
      [](const O& o) { return sac::rl::Agent<3, 1, Hidden<4>>::create(o, 0); });
}

TEST_CASE("options at the edges of their float32 ranges make an agent whose alpha is finite and above 0") {
  for (double log_alpha : {-sac::nn::float32_exp_bound, sac::nn::float32_exp_bound}) {
    SacOptions o;
    o.initial_log_alpha = log_alpha;
    auto agent = sac::rl::Agent<3, 1, Hidden<4>>::create(o, 0);
    REQUIRE(agent.has_value());
    CAPTURE(log_alpha);
    CHECK(std::isfinite(agent->alpha()));
    CHECK(agent->alpha() > 0.0f);
  }
  SacOptions fixed;
  fixed.alpha_mode = sac::rl::AlphaMode::fixed;
  fixed.alpha = sac::nn::float32_max;
  auto agent = sac::rl::Agent<3, 1, Hidden<4>>::create(fixed, 0);
  REQUIRE(agent.has_value());
  CHECK(agent->alpha() == std::numeric_limits<float>::max());
}

TEST_CASE("act() on an observation with NaN or Inf returns NaN and leaves the agent as it was, at hidden 64 and 256") {
  const sac::rl::Observation<3> good(0.3f, -0.2f, 0.7f);
  sac::test::check_non_finite_act([] { return sac::rl::Agent<3, 1, Hidden<64, 64>>::create(SacOptions{}, 4).value(); }, good);
  sac::test::check_non_finite_act([] { return sac::rl::Agent<3, 1>::create(SacOptions{}, 4).value(); }, good);
}

TEST_CASE("batch_size takes every value up to max_batch_size") {
  SacOptions o;
  for (int b : {1, 255, sac::rl::max_batch_size}) {
    o.batch_size = b;
    CHECK(o.validate().has_value());
  }
}

TEST_CASE("the defaults are the tutorial's table") {
  const SacOptions o;
  CHECK(o.actor_lr == 3e-4);
  CHECK(o.critic_lr == 3e-4);
  CHECK(o.alpha_lr == 3e-4);
  CHECK(o.gamma == 0.99);
  CHECK(o.tau == 0.005);
  CHECK(o.batch_size == 256);
  CHECK(o.alpha_mode == sac::rl::AlphaMode::automatic);
  CHECK(o.policy.log_std_min == -20.0);
  CHECK(o.policy.log_std_max == 2.0);
  auto agent = sac::rl::Agent<3, 1>::create(o, 0);
  REQUIRE(agent.has_value());
  CHECK(agent->target_entropy() == -1.0f);
  CHECK(agent->log_alpha() == 0.0f);
  CHECK(agent->alpha() == 1.0f);
}

TEST_CASE("the target is r + gamma (1 - d) (min Q' - alpha log pi')") {
  auto agent = SmallAgent::create(small_options(), 1).value();
  SmallAgent::Batch batch(6);
  fill_batch(batch, 2);
  const sac::Rng saved = agent.rng();
  agent.compute_target(batch);
  // Recompute by hand from the pieces with the same noise.
  sac::Rng r = saved;
  agent.policy().sample(batch.next_states(), r);
  agent.target_critic().forward(batch.next_states(), agent.policy().actions());
  for (int i = 0; i < 6; ++i) {
    const double qmin = std::min(agent.target_critic().q1()(0, i), agent.target_critic().q2()(0, i));
    const double y = batch.rewards()(0, i) +
                     0.99 * (1.0 - batch.dones()(0, i)) * (qmin - agent.alpha() * agent.policy().log_probs()(0, i));
    CHECK(agent.target_values()(0, i) == doctest::Approx(y).epsilon(1e-12));
  }
  CHECK(agent.target_values()(0, 0) == batch.rewards()(0, 0));  // done: no bootstrap
}

TEST_CASE("a NaN in either critic reaches the target and the actor loss, as through torch.min") {
  for (int nan_critic : {0, 1}) {
    auto agent = SmallAgent::create(small_options(), 1).value();
    SmallAgent::Batch batch(6);
    fill_batch(batch, 2);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    agent.target_critic().network(nan_critic).parameters().back() = nan;  // Q_i' = NaN everywhere
    agent.critic().network(nan_critic).parameters().back() = nan;         // Q_i = NaN everywhere
    agent.compute_target(batch);
    INFO("NaN in Q" << nan_critic + 1);
    for (int i = 0; i < 6; ++i) CHECK(std::isnan(agent.target_values()(0, i)));
    CHECK(std::isnan(agent.actor_loss_backward(batch)));
  }
}

TEST_CASE("critic loss gradient w.r.t. both critics matches central differences") {
  auto agent = SmallAgent::create(small_options(), 3).value();
  SmallAgent::Batch batch(6);
  fill_batch(batch, 4);
  agent.compute_target(batch);
  (void)agent.critic_loss_backward(batch);
  const std::vector<double> g1(agent.critic().q1_network().gradients().begin(), agent.critic().q1_network().gradients().end());
  const std::vector<double> g2(agent.critic().q2_network().gradients().begin(), agent.critic().q2_network().gradients().end());
  auto loss = [&] { return agent.critic_loss_backward(batch); };
  const auto r1 = sac::test::check_gradient(agent.critic().q1_network().parameters(), g1, loss);
  const auto r2 = sac::test::check_gradient(agent.critic().q2_network().parameters(), g2, loss);
  CHECK(r1.max_rel_error < 1e-6);
  CHECK(r2.max_rel_error < 1e-6);
  CHECK(r1.max_abs_numeric > 0.0);
}

TEST_CASE("actor loss gradient through the sample, the log-prob and the critics matches central differences") {
  for (auto form : {sac::rl::LogProbForm::tutorial, sac::rl::LogProbForm::exact}) {
    SacOptions o = small_options();
    o.policy.log_prob = form;
    o.alpha_mode = sac::rl::AlphaMode::fixed;
    o.alpha = 0.3;
    auto agent = SmallAgent::create(o, 5).value();
    SmallAgent::Batch batch(6);
    fill_batch(batch, 6);
    const sac::Rng saved = agent.rng();
    (void)agent.actor_loss_backward(batch);
    const std::vector<double> analytic(agent.policy().network().gradients().begin(),
                                       agent.policy().network().gradients().end());
    // The critics' weight gradients are not computed in the actor step.
    for (double g : agent.critic().q1_network().gradients()) REQUIRE(g == 0.0);
    auto loss = [&] {
      agent.rng() = saved;  // the same eps for every evaluation
      return agent.actor_loss_backward(batch);
    };
    const auto r = sac::test::check_gradient(agent.policy().network().parameters(), analytic, loss);
    CHECK(r.max_rel_error < 1e-5);
    CHECK(r.max_abs_numeric > 0.0);
  }
}

TEST_CASE("alpha loss gradient w.r.t. log_alpha matches central differences") {
  SacOptions o = small_options();
  o.alpha_lr = 0.1;
  auto agent = SmallAgent::create(o, 7).value();
  SmallAgent::Batch batch(6);
  fill_batch(batch, 8);
  (void)agent.actor_loss_backward(batch);  // sets log pi
  const double h = 1e-6, la = 0.3;
  auto loss_at = [&](double log_alpha) {
    SmallAgent copy = agent;
    copy.set_log_alpha(log_alpha);
    return double(copy.temperature_step());
  };
  const double numeric = (loss_at(la + h) - loss_at(la - h)) / (2 * h);
  const double analytic = -(agent.policy().log_probs().mean() + agent.target_entropy());
  CHECK(numeric == doctest::Approx(analytic).epsilon(1e-7));
  CHECK(std::abs(analytic) > 1e-3);
  // Adam moves log_alpha against the gradient.
  agent.set_log_alpha(la);
  (void)agent.temperature_step();
  CHECK((agent.log_alpha() - la) * analytic < 0.0);
}

TEST_CASE("temperature: alpha rises when entropy is below the target and falls when above") {
  for (double target : {10.0, -10.0}) {
    SacOptions o = small_options();
    o.target_entropy = target;
    auto agent = SmallAgent::create(o, 9).value();
    SmallAgent::Batch batch(6);
    fill_batch(batch, 10);
    const double alpha0 = agent.alpha();
    sac::rl::UpdateStats stats;
    for (int i = 0; i < 20; ++i) stats = agent.update(batch);
    CAPTURE(target);
    CAPTURE(stats.entropy);
    if (target > stats.entropy) {
      CHECK(agent.alpha() > alpha0);
    } else {
      CHECK(agent.alpha() < alpha0);
    }
    CHECK(stats.alpha == agent.alpha());
  }
}

TEST_CASE("fixed alpha stays fixed; alpha = 0 removes the entropy terms") {
  SacOptions o = small_options();
  o.alpha_mode = sac::rl::AlphaMode::fixed;
  o.alpha = 0.0;
  auto agent = SmallAgent::create(o, 11).value();
  SmallAgent::Batch batch(6);
  fill_batch(batch, 12);
  const auto stats = agent.update(batch);
  CHECK(agent.alpha() == 0.0);
  CHECK(stats.alpha_loss == 0.0);
  CHECK(stats.alpha == 0.0);
}

TEST_CASE("update moves every network, and the targets by tau only") {
  auto agent = sac::rl::Agent<3, 2, Hidden<7, 5>>::create([] {
    SacOptions o;
    o.batch_size = 6;
    return o;
  }(), 13).value();
  sac::rl::TransitionBatch<3, 2> batch(6);
  batch.states().setRandom();
  batch.next_states().setRandom();
  batch.actions().setRandom();
  batch.rewards().setRandom();
  batch.dones().setZero();
  const std::vector<float> p0(agent.policy().network().parameters().begin(), agent.policy().network().parameters().end());
  const std::vector<float> q0(agent.critic().q1_network().parameters().begin(), agent.critic().q1_network().parameters().end());
  const std::vector<float> t0(agent.target_critic().q1_network().parameters().begin(),
                              agent.target_critic().q1_network().parameters().end());
  const auto stats = agent.update(batch);
  CHECK(std::isfinite(stats.critic_loss));
  CHECK(std::isfinite(stats.actor_loss));
  CHECK_FALSE(sac::nn::bitwise_equal(p0, agent.policy().network().parameters()));
  CHECK_FALSE(sac::nn::bitwise_equal(q0, agent.critic().q1_network().parameters()));
  // theta' = tau theta_new + (1 - tau) theta'_old, coordinate by coordinate
  const auto q1 = agent.critic().q1_network().parameters();
  const auto t1 = agent.target_critic().q1_network().parameters();
  for (std::size_t i = 0; i < t1.size(); ++i) {
    REQUIRE(t1[i] == doctest::Approx(0.005f * q1[i] + 0.995f * t0[i]).epsilon(1e-6));
  }
}

TEST_CASE("determinism: twin agents from one seed stay bitwise equal; another seed differs") {
  SacOptions o;
  o.batch_size = 32;
  using Agent = sac::rl::Agent<3, 1, Hidden<32, 32>>;
  auto a = Agent::create(o, 21).value();
  auto b = Agent::create(o, 21).value();
  auto c = Agent::create(o, 22).value();
  sac::rl::ReplayBuffer<3, 1> buffer(500);
  sac::Rng data(1);
  for (int k = 0; k < 500; ++k) {
    const sac::rl::Observation<3> s(data.normal_float(), data.normal_float(), data.normal_float());
    buffer.add(s, sac::rl::Action<1>(data.uniform(-1.0f, 1.0f)), data.normal_float(), s * 0.9f, k % 50 == 49);
  }
  sac::rl::TransitionBatch<3, 1> batch(32);
  sac::Rng sample_a(3), sample_b(3);
  for (int step = 0; step < 25; ++step) {
    const sac::rl::Observation<3> s(data.normal_float(), 0.5f, -0.5f);
    const auto act_a = a.act(s, sac::rl::ActMode::stochastic);
    const auto act_b = b.act(s, sac::rl::ActMode::stochastic);
    REQUIRE(sac::nn::bits_of(act_a[0]) == sac::nn::bits_of(act_b[0]));
    (void)c.act(s, sac::rl::ActMode::stochastic);
    buffer.sample(sample_a, batch);
    (void)a.update(batch);
    (void)c.update(batch);
    buffer.sample(sample_b, batch);
    (void)b.update(batch);
  }
  CHECK(sac::nn::bitwise_equal(a.policy().network().parameters(), b.policy().network().parameters()));
  CHECK(sac::nn::bitwise_equal(a.critic().q2_network().parameters(), b.critic().q2_network().parameters()));
  CHECK(sac::nn::bitwise_equal(a.target_critic().q1_network().parameters(), b.target_critic().q1_network().parameters()));
  CHECK(sac::nn::bitwise_equal(a.actor_optimizer().second_moments(), b.actor_optimizer().second_moments()));
  CHECK(sac::nn::bits_of(a.log_alpha()) == sac::nn::bits_of(b.log_alpha()));
  CHECK_FALSE(sac::nn::bitwise_equal(a.policy().network().parameters(), c.policy().network().parameters()));
}

TEST_CASE("two threads give the same bits as one (Q1 and Q2 share no data)") {
  using Agent = sac::rl::Agent<3, 1, Hidden<64, 64>>;
  SacOptions one;
  one.batch_size = 64;
  SacOptions two = one;
  two.threads = 2;
  auto a = Agent::create(one, 5).value();
  auto b = Agent::create(two, 5).value();
  sac::rl::TransitionBatch<3, 1> batch(64);
  sac::Rng data(2);
  for (int step = 0; step < 20; ++step) {
    fill_float_batch(batch, data, 0);
    (void)a.update(batch);
    (void)b.update(batch);
  }
  CHECK(sac::nn::bitwise_equal(a.policy().network().parameters(), b.policy().network().parameters()));
  CHECK(sac::nn::bitwise_equal(a.critic().q2_network().parameters(), b.critic().q2_network().parameters()));
  CHECK(sac::nn::bitwise_equal(a.target_critic().q1_network().parameters(), b.target_critic().q1_network().parameters()));
  Agent copy = b;  // a copy gets its own helper thread and carries on identically
  (void)copy.update(batch);
  (void)b.update(batch);
  CHECK(sac::nn::bitwise_equal(copy.critic().q1_network().parameters(), b.critic().q1_network().parameters()));
  SacOptions bad = one;
  bad.threads = 3;
  CHECK_FALSE(Agent::create(bad, 0).has_value());
}

// An agent is one thread's at a time (act and update write its workspaces and draw from its
// generator); copies share nothing, so threads that each own one act and learn as one thread would.
template <class AgentT>
void check_copies_on_two_threads(const AgentT& original) {
  auto act_and_learn = [](AgentT& agent, std::vector<float>& out) {
    sac::Rng data(2);
    sac::rl::TransitionBatch<3, 1> batch(32);
    for (int round = 0; round < 3; ++round) {
      for (int k = 0; k < 40; ++k) {
        const sac::rl::Observation<3> s(data.uniform(-1.0f, 1.0f), data.uniform(-1.0f, 1.0f), data.uniform(-8.0f, 8.0f));
        out.push_back(agent.act(s, sac::rl::ActMode::deterministic)[0]);
        out.push_back(agent.act(s, sac::rl::ActMode::stochastic)[0]);
      }
      fill_float_batch(batch, data, 0);
      const sac::rl::UpdateStats stats = agent.update(batch);
      out.push_back(float(stats.critic_loss));
    }
  };
  AgentT a = original, b = original, alone = original;
  std::vector<float> on_a, on_b, on_alone;
  {
    std::jthread first([&] { act_and_learn(a, on_a); });
    std::jthread second([&] { act_and_learn(b, on_b); });
  }
  act_and_learn(alone, on_alone);
  CHECK(on_a == on_alone);
  CHECK(on_b == on_alone);
  CHECK(sac::test::agent_hash(a) == sac::test::agent_hash(alone));
  CHECK(sac::test::agent_hash(b) == sac::test::agent_hash(alone));
}

TEST_CASE("copies of an agent act and update on two threads at once in the bits of one thread") {
  SacOptions o;
  o.batch_size = 32;
  check_copies_on_two_threads(sac::rl::Agent<3, 1, Hidden<64, 64>>::create(o, 8).value());
  check_copies_on_two_threads(sac::rl::Agent<3, 1>::create(o, 8).value());
  o.threads = 2;  // each copy with its own helper thread: four threads at once
  check_copies_on_two_threads(sac::rl::Agent<3, 1>::create(o, 8).value());
}

TEST_CASE("a moved-from agent refuses act() and update() (its networks went with the move); assigned to, it acts again") {
  sac::test::ThrowOnContract throwing;
  const sac::rl::Observation<3> s(0.3f, -0.2f, 0.7f);
  {
    using Agent = sac::rl::Agent<3, 1, Hidden<64, 64>>;
    SacOptions o;
    o.batch_size = 8;
    Agent a = Agent::create(o, 1).value();
    const Agent twin = a;
    Agent b = std::move(a);
    CHECK(b.act(s, sac::rl::ActMode::deterministic) == Agent(twin).act(s, sac::rl::ActMode::deterministic));
    CHECK_THROWS_AS((void)a.act(s, sac::rl::ActMode::deterministic), sac::test::ContractBroken);
    sac::rl::TransitionBatch<3, 1> batch(8);
    sac::Rng data(1);
    fill_float_batch(batch, data, 0);
    CHECK_THROWS_AS((void)a.update(batch), sac::test::ContractBroken);
    a = twin;
    CHECK(a.act(s, sac::rl::ActMode::deterministic) == b.act(s, sac::rl::ActMode::deterministic));
  }
  {
    using Agent = sac::rl::Td3Agent<3, 1, Hidden<64, 64>>;
    Agent a = Agent::create(sac::rl::Td3Options{}, 1).value();
    Agent b = std::move(a);
    (void)b.act(s, sac::rl::ActMode::deterministic);
    CHECK_THROWS_AS((void)a.act(s, sac::rl::ActMode::stochastic), sac::test::ContractBroken);
  }
  {
    using Agent = sac::rl::PpoAgent<3, 1, Hidden<64, 64>>;
    Agent a = Agent::create(sac::rl::PpoOptions{}, 1).value();
    Agent b = std::move(a);
    (void)b.act(s, sac::rl::ActMode::deterministic);
    CHECK_THROWS_AS((void)a.act(s, sac::rl::ActMode::stochastic), sac::test::ContractBroken);
    CHECK_THROWS_AS((void)a.sample(Eigen::Vector3f(0.1f, 0.2f, 0.3f)), sac::test::ContractBroken);
    CHECK_THROWS_AS((void)a.value(Eigen::Vector3f(0.1f, 0.2f, 0.3f)), sac::test::ContractBroken);
  }
}

TEST_CASE("update() gives the bits of the tutorial's steps called one by one, in order") {
  using Agent = sac::rl::Agent<3, 2, Hidden<32, 16>>;
  for (bool twin : {true, false}) {
    for (int threads : {1, 2}) {
      SacOptions o;
      o.batch_size = 24;
      o.twin_critics = twin;
      o.threads = threads;
      auto fused = Agent::create(o, 31).value();
      auto steps = Agent::create(o, 31).value();
      sac::rl::TransitionBatch<3, 2> batch(24);
      sac::Rng data(4);
      for (int update = 0; update < 5; ++update) {
        fill_float_batch(batch, data, 5);
        const sac::rl::UpdateStats stats = fused.update(batch);
        steps.compute_target(batch);                            // 1
        const float critic_loss = steps.critic_loss_backward(batch);  // 2
        steps.critic_step();
        const float actor_loss = steps.actor_loss_backward(batch);    // 3
        steps.actor_step();
        (void)steps.temperature_step();                         // 4
        sac::rl::polyak_update(steps.target_critic(), steps.critic(), float(o.tau));  // 5
        CAPTURE(twin);
        CAPTURE(threads);
        CHECK(sac::nn::bits_of(float(stats.critic_loss)) == sac::nn::bits_of(critic_loss));
        CHECK(sac::nn::bits_of(float(stats.actor_loss)) == sac::nn::bits_of(actor_loss));
      }
      CHECK(sac::nn::bitwise_equal(fused.policy().network().parameters(), steps.policy().network().parameters()));
      CHECK(sac::nn::bitwise_equal(fused.critic().q1_network().parameters(), steps.critic().q1_network().parameters()));
      CHECK(sac::nn::bitwise_equal(fused.critic().q2_network().parameters(), steps.critic().q2_network().parameters()));
      CHECK(sac::nn::bitwise_equal(fused.target_critic().q1_network().parameters(),
                                   steps.target_critic().q1_network().parameters()));
      CHECK(sac::nn::bitwise_equal(fused.target_critic().q2_network().parameters(),
                                   steps.target_critic().q2_network().parameters()));
      CHECK(sac::nn::bitwise_equal(fused.critic_optimizer().second_moments(), steps.critic_optimizer().second_moments()));
      CHECK(sac::nn::bits_of(fused.log_alpha()) == sac::nn::bits_of(steps.log_alpha()));
    }
  }
}

TEST_CASE("two threads give the same bits as one at the tutorial's sizes, with an uneven column split") {
  using Agent = sac::rl::Agent<3, 1>;  // hidden (256, 256)
  // Twin critics run Q1 and Q2 at once; a single critic splits its own columns, pipelines its
  // backward and halves its Adam step (TwinCritic::splits_single).
  for (const bool twin : {true, false}) {
    SacOptions one;
    one.batch_size = 100;  // the policy's (and the single critic's) columns split 48 / 52
    one.twin_critics = twin;
    SacOptions two = one;
    two.threads = 2;
    auto a = Agent::create(one, 6).value();
    auto b = Agent::create(two, 6).value();
    sac::rl::TransitionBatch<3, 1> batch(100);
    for (int step = 0; step < 3; ++step) {
      batch.states().setRandom();
      batch.next_states().setRandom();
      batch.actions().setRandom();
      batch.rewards().setRandom();
      batch.dones().setZero();
      const auto sa = a.update(batch);
      const auto sb = b.update(batch);
      CAPTURE(twin);
      CHECK(sac::nn::bits_of(sa.actor_loss) == sac::nn::bits_of(sb.actor_loss));
      CHECK(sac::nn::bits_of(sa.critic_loss) == sac::nn::bits_of(sb.critic_loss));
    }
    CAPTURE(twin);
    CHECK(sac::nn::bitwise_equal(a.policy().network().parameters(), b.policy().network().parameters()));
    CHECK(sac::nn::bitwise_equal(a.critic().q1_network().parameters(), b.critic().q1_network().parameters()));
    CHECK(sac::nn::bitwise_equal(a.target_critic().q1_network().parameters(), b.target_critic().q1_network().parameters()));
    CHECK(sac::nn::bitwise_equal(a.target_critic().q2_network().parameters(), b.target_critic().q2_network().parameters()));
    CHECK(sac::nn::bitwise_equal(a.actor_optimizer().first_moments(), b.actor_optimizer().first_moments()));
    CHECK(sac::nn::bitwise_equal(a.critic_optimizer().second_moments(), b.critic_optimizer().second_moments()));
  }
}

TEST_CASE("bfloat16 products: refused without AVX512-BF16; else one or two threads give the same bits, float32 others") {
  SacOptions bf16;
  bf16.products = sac::nn::Products::bfloat16;
  if (!sac::test::bf16_options_usable(bf16, sac::nn::bf16_gemm_available)) return;
  using Agent = sac::rl::Agent<3, 1>;  // hidden (256, 256): the 256 x 256 layers take bfloat16
  for (const bool twin : {true, false}) {
    SacOptions one = bf16;
    one.batch_size = 101;  // an odd batch: the weight gradients' last pair of columns is half empty
    one.twin_critics = twin;
    SacOptions two = one, f32 = one;
    two.threads = 2;
    f32.products = sac::nn::Products::float32;
    auto a = Agent::create(one, 6).value();
    auto b = Agent::create(two, 6).value();
    auto c = Agent::create(f32, 6).value();
    CHECK(sac::nn::bitwise_equal(a.policy().network().parameters(), c.policy().network().parameters()));  // the same start
    sac::rl::TransitionBatch<3, 1> batch(101);
    sac::Rng data(9);
    for (int step = 0; step < 3; ++step) {
      fill_float_batch(batch, data, 0);
      const auto sa = a.update(batch);
      const auto sb = b.update(batch);
      const auto sc = c.update(batch);
      CAPTURE(twin);
      CHECK(sac::nn::bits_of(sa.critic_loss) == sac::nn::bits_of(sb.critic_loss));
      CHECK(sac::nn::bits_of(sa.actor_loss) == sac::nn::bits_of(sb.actor_loss));
      CHECK(sa.critic_loss != sc.critic_loss);
      CHECK(std::abs(sa.critic_loss - sc.critic_loss) <= 0.05 * std::abs(sc.critic_loss));  // the same update, to rounding
    }
    CAPTURE(twin);
    CHECK(sac::nn::bitwise_equal(a.policy().network().parameters(), b.policy().network().parameters()));
    CHECK(sac::nn::bitwise_equal(a.critic().q1_network().parameters(), b.critic().q1_network().parameters()));
    CHECK(sac::nn::bitwise_equal(a.target_critic().q2_network().parameters(), b.target_critic().q2_network().parameters()));
    CHECK_FALSE(sac::nn::bitwise_equal(a.policy().network().parameters(), c.policy().network().parameters()));
    CHECK(a.policy().network().products() == sac::nn::Products::bfloat16);
    CHECK(a.target_critic().q1_network().products() == sac::nn::Products::bfloat16);
  }
}

}  // namespace agent_test
