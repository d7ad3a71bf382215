// Td3Agent: TD3's and DDPG's update, each piece against its equation or central differences in
// double precision, the policy delay, the target networks, and bitwise determinism.
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "../support/gradcheck.hpp"
#include "../support/invalid_options.hpp"
#include "../support/non_finite_act.hpp"
#include "batches.hpp"

import sac.rl;

namespace td3_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::nn::Hidden;
using sac::rl::Td3Options;
using SmallTd3 = sac::rl::Td3Agent<3, 2, Hidden<7, 5>, double>;

Td3Options small_options() {
  Td3Options o;
  o.batch_size = 6;
  return o;
}

using sac::test::fill_batch;
using sac::test::fill_float_batch;

template <class Span>
std::vector<double> copy(Span s) {
  return std::vector<double>(s.begin(), s.end());
}

// f(x) of a copy of `net` for one column, through the network's own forward.
template <class Net>
Eigen::Matrix<double, Net::out, 1> output_of(Net net, const Eigen::Matrix<double, Net::in, 1>& x) {
  return net.forward(x).col(0);
}

// Four updates of a hidden-(256, 256) TD3 (or DDPG) agent on batches of 256, on `threads`
// threads with `products`: per update L_Q, L_mu and a stochastic act, then the actor's, the
// target critics' and Q1's parameters, for bit-for-bit comparisons.
std::vector<float> td3_trace(bool ddpg, std::uint64_t seed, int threads, sac::nn::Products products = sac::nn::Products::float32) {
  using Agent = sac::rl::Td3Agent<3, 1>;
  Td3Options o = ddpg ? sac::rl::ddpg_options() : Td3Options{};
  o.threads = threads;
  o.products = products;
  auto agent = Agent::create(o, seed).value();
  CHECK(agent.actor().products() == products);
  CHECK(agent.target_actor().products() == products);
  CHECK(agent.target_critic().q1_network().products() == products);
  Agent::Batch batch(256);
  sac::Rng data(5);
  std::vector<float> trace;
  for (int u = 0; u < 4; ++u) {
    fill_float_batch(batch, data, 11);
    const sac::rl::UpdateStats s = agent.update(batch);
    trace.push_back(float(s.critic_loss));
    trace.push_back(float(s.actor_loss));
    trace.push_back(agent.act(sac::rl::Observation<3>(0.1f, -0.2f, 0.3f), sac::rl::ActMode::stochastic)[0]);
  }
  for (float p : agent.actor().parameters()) trace.push_back(p);
  for (float p : agent.target_critic().q1_network().parameters()) trace.push_back(p);
  for (float p : agent.target_critic().q2_network().parameters()) trace.push_back(p);
  for (float p : agent.critic().q1_network().parameters()) trace.push_back(p);
  return trace;
}

}  // namespace

TEST_CASE("TD3: every invalid option is refused with an error naming its field; DDPG's preset") {
  using O = Td3Options;
  sac::test::check_invalid_options<O>(
      {
          {"actor_lr", [](O& o) { o.actor_lr = 0; }},
          {"critic_lr", [](O& o) { o.critic_lr = std::nan(""); }},
          {"gamma", [](O& o) { o.gamma = 1.5; }},
          {"tau", [](O& o) { o.tau = 0; }},
          {"batch_size", [](O& o) { o.batch_size = 0; }},
          {"batch_size must be in [1, 65536]", [](O& o) { o.batch_size = sac::rl::max_batch_size + 1; }},
          {"policy_delay", [](O& o) { o.policy_delay = 0; }},
          {"target_noise", [](O& o) { o.target_noise = -0.1; }},
          {"target_noise_clip", [](O& o) { o.target_noise_clip = INFINITY; }},
          {"exploration_noise", [](O& o) { o.exploration_noise = -1; }},
          {"adam_beta1", [](O& o) { o.adam_beta1 = 1; }},
          {"adam_beta2", [](O& o) { o.adam_beta2 = -0.1; }},
          {"adam_eps", [](O& o) { o.adam_eps = -1; }},
          {"threads", [](O& o) { o.threads = 3; }},
          {"actor_lr must be > 0 and finite in float32", [](O& o) { o.actor_lr = 1e39; }},
          {"critic_lr / (1 - adam_beta1)", [](O& o) { o.critic_lr = 1e38; }},
          {"target_noise must", [](O& o) { o.target_noise = 1e39; }},
          {"exploration_noise", [](O& o) { o.exploration_noise = 1e300; }},
          {"adam_eps", [](O& o) { o.adam_eps = 1e39; }},
      },
      [](const O& o) { return sac::rl::Td3Agent<3, 1, Hidden<8, 8>>::create(o, 0); });
  const Td3Options ddpg = sac::rl::ddpg_options();
  CHECK(ddpg.validate().has_value());
  CHECK_FALSE(ddpg.twin_critics);
  CHECK(ddpg.policy_delay == 1);
  CHECK(ddpg.target_noise == 0.0);
}

TEST_CASE("TD3 and DDPG act() on an observation with NaN or Inf returns NaN and leaves the agent as it was") {
  using Agent = sac::rl::Td3Agent<3, 1, Hidden<64, 64>>;
  const sac::rl::Observation<3> good(0.3f, -0.2f, 0.7f);
  sac::test::check_non_finite_act([] { return Agent::create(Td3Options{}, 4).value(); }, good);
  sac::test::check_non_finite_act([] { return Agent::create(sac::rl::ddpg_options(), 4).value(); }, good);
}

TEST_CASE("TD3 target: a' = clip(mu'(s') + clip(eps, -c, c), -1, 1), y = r + gamma (1 - d) min Q'(s', a')") {
  for (const bool twin : {true, false}) {
    CAPTURE(twin);
    Td3Options o = small_options();
    o.twin_critics = twin;
    o.target_noise = 0.7;  // wide enough that the clip at c = 0.5 and at the action bounds both happen
    auto agent = SmallTd3::create(o, 11).value();
    SmallTd3::Batch batch(6);
    fill_batch(batch, 12);
    sac::Rng noise = agent.rng();  // the draws compute_target will make, in the same order
    agent.compute_target(batch);
    int clipped_noise = 0;
    for (int i = 0; i < 6; ++i) {
      const Eigen::Vector2d f = output_of(agent.target_actor(), batch.next_states().col(i));
      Eigen::Vector2d a;
      for (int j = 0; j < 2; ++j) {
        const double eps = 0.7 * noise.normal_double();
        clipped_noise += std::abs(eps) > 0.5 ? 1 : 0;
        a[j] = std::clamp(std::tanh(f[j]) + std::clamp(eps, -0.5, 0.5), -1.0, 1.0);
        CHECK(agent.next_actions()(j, i) == doctest::Approx(a[j]).epsilon(1e-12));
      }
      Eigen::Matrix<double, 5, 1> x;
      x << batch.next_states().col(i), a;
      const double q1 = output_of(agent.target_critic().q1_network(), x)[0];
      const double q2 = output_of(agent.target_critic().q2_network(), x)[0];
      const double q = twin ? std::min(q1, q2) : q1;
      const double y = batch.rewards()(0, i) + 0.99 * (1.0 - batch.dones()(0, i)) * q;
      CHECK(agent.target_values()(0, i) == doctest::Approx(y).epsilon(1e-12));
    }
    CHECK(clipped_noise > 0);
  }
}

TEST_CASE("DDPG target has no smoothing noise and draws nothing: a' = mu'(s')") {
  auto agent = SmallTd3::create([] {
    Td3Options o = sac::rl::ddpg_options();
    o.batch_size = 6;
    return o;
  }(), 13).value();
  SmallTd3::Batch batch(6);
  fill_batch(batch, 14);
  const sac::RngState before = agent.rng().state();
  agent.compute_target(batch);
  CHECK(agent.rng().state() == before);
  for (int i = 0; i < 6; ++i) {
    const Eigen::Vector2d f = output_of(agent.target_actor(), batch.next_states().col(i));
    for (int j = 0; j < 2; ++j) CHECK(agent.next_actions()(j, i) == doctest::Approx(std::tanh(f[j])).epsilon(1e-12));
  }
}

TEST_CASE("TD3 critic loss gradient w.r.t. both critics matches central differences") {
  auto agent = SmallTd3::create(small_options(), 3).value();
  SmallTd3::Batch batch(6);
  fill_batch(batch, 4);
  agent.compute_target(batch);
  (void)agent.critic_loss_backward(batch);
  const std::vector<double> g1 = copy(agent.critic().q1_network().gradients());
  const std::vector<double> g2 = copy(agent.critic().q2_network().gradients());
  auto loss = [&] { return agent.critic_loss_backward(batch); };
  const auto r1 = sac::test::check_gradient(agent.critic().q1_network().parameters(), g1, loss);
  const auto r2 = sac::test::check_gradient(agent.critic().q2_network().parameters(), g2, loss);
  CHECK(r1.max_rel_error < 1e-5);  // 1.2e-6 and 1.9e-6 here: the differences' own rounding, h = 1e-6
  CHECK(r2.max_rel_error < 1e-5);
  CHECK(r1.max_abs_numeric > 0.0);
  CHECK(r2.max_abs_numeric > 0.0);
}

TEST_CASE("TD3 actor loss -mean(Q1(s, tanh(f(s)))): gradient through Q1 matches central differences") {
  auto agent = SmallTd3::create(small_options(), 5).value();
  SmallTd3::Batch batch(6);
  fill_batch(batch, 6);
  const double loss0 = agent.actor_loss_backward(batch);
  const std::vector<double> analytic = copy(agent.actor().gradients());
  // The critics' weight gradients are not computed in the actor step.
  for (double g : agent.critic().q1_network().gradients()) REQUIRE(g == 0.0);
  for (double g : agent.critic().q2_network().gradients()) REQUIRE(g == 0.0);
  // The loss is Q1's alone: -mean over the batch of Q1(s, mu(s)).
  double expected = 0;
  for (int i = 0; i < 6; ++i) {
    const Eigen::Vector2d f = output_of(agent.actor(), batch.states().col(i));
    Eigen::Matrix<double, 5, 1> x;
    x << batch.states().col(i), f.array().tanh().matrix();
    expected -= output_of(agent.critic().q1_network(), x)[0] / 6.0;
  }
  CHECK(loss0 == doctest::Approx(expected).epsilon(1e-12));
  auto loss = [&] { return agent.actor_loss_backward(batch); };
  const auto r = sac::test::check_gradient(agent.actor().parameters(), analytic, loss);
  CHECK(r.max_rel_error < 1e-6);
  CHECK(r.max_abs_numeric > 0.0);
}

TEST_CASE("policy_delay: the actor and every target move on every d-th update only, the targets by tau") {
  for (const int delay : {1, 2, 3}) {
    CAPTURE(delay);
    Td3Options o = small_options();
    o.policy_delay = delay;
    o.tau = 0.25;
    auto agent = SmallTd3::create(o, 7).value();
    SmallTd3::Batch batch(6);
    for (int u = 1; u <= 2 * delay; ++u) {
      fill_batch(batch, 100 + std::uint64_t(u));
      const std::vector<double> actor = copy(agent.actor().parameters());
      const std::vector<double> target_actor = copy(agent.target_actor().parameters());
      const std::vector<double> q1 = copy(agent.critic().q1_network().parameters());
      const std::vector<double> target_q2 = copy(agent.target_critic().q2_network().parameters());
      (void)agent.update(batch);
      CHECK(agent.updates() == u);
      CHECK(copy(agent.critic().q1_network().parameters()) != q1);  // the critics every update
      const bool policy_step = u % delay == 0;
      CAPTURE(u);
      CHECK((copy(agent.actor().parameters()) != actor) == policy_step);
      if (!policy_step) {
        CHECK(copy(agent.target_actor().parameters()) == target_actor);
        CHECK(copy(agent.target_critic().q2_network().parameters()) == target_q2);
        continue;
      }
      // phi' <- tau phi + (1 - tau) phi' from the actor just updated; the same for Q2'
      const auto new_actor = agent.actor().parameters();
      const auto new_target = agent.target_actor().parameters();
      for (std::size_t k = 0; k < new_target.size(); ++k) {
        REQUIRE(new_target[k] == doctest::Approx(0.25 * new_actor[k] + 0.75 * target_actor[k]).epsilon(1e-12));
      }
      const auto q2 = agent.critic().q2_network().parameters();
      const auto new_q2 = agent.target_critic().q2_network().parameters();
      for (std::size_t k = 0; k < new_q2.size(); ++k) {
        REQUIRE(new_q2[k] == doctest::Approx(0.25 * q2[k] + 0.75 * target_q2[k]).epsilon(1e-12));
      }
    }
  }
}

TEST_CASE("DDPG: one critic; Q2 is never read or trained") {
  Td3Options o = sac::rl::ddpg_options();
  o.batch_size = 6;
  auto agent = SmallTd3::create(o, 8).value();
  SmallTd3::Batch batch(6);
  const std::vector<double> q2 = copy(agent.critic().q2_network().parameters());
  const std::vector<double> target_q2 = copy(agent.target_critic().q2_network().parameters());
  const std::vector<double> actor = copy(agent.actor().parameters());
  fill_batch(batch, 9);
  SmallTd3 probe = agent;  // the agent before the update, to recompute L_Q
  const sac::rl::UpdateStats stats = agent.update(batch);
  CHECK(copy(agent.critic().q2_network().parameters()) == q2);
  CHECK(copy(agent.target_critic().q2_network().parameters()) == target_q2);
  CHECK(copy(agent.actor().parameters()) != actor);  // policy_delay 1: the actor on the first update
  // L_Q = mean((Q1(s, a) - y)^2), y from Q1' alone
  probe.compute_target(batch);
  double expected = 0;
  for (int i = 0; i < 6; ++i) {
    Eigen::Matrix<double, 5, 1> x;
    x << batch.states().col(i), batch.actions().col(i);
    const double d = output_of(probe.critic().q1_network(), x)[0] - probe.target_values()(0, i);
    expected += d * d / 6.0;
  }
  CHECK(stats.critic_loss == doctest::Approx(expected).epsilon(1e-12));
}

TEST_CASE("TD3 update() gives the bits of its steps called one by one, in order") {
  Td3Options o;
  o.batch_size = 32;  // the tiled kernels' batch
  using Agent = sac::rl::Td3Agent<3, 1, Hidden<64, 64>>;
  auto fused = Agent::create(o, 21).value();
  auto stepwise = Agent::create(o, 21).value();
  Agent::Batch batch(32);
  sac::Rng data(22);
  for (int u = 1; u <= 4; ++u) {
    fill_float_batch(batch, data, 7);
    (void)fused.update(batch);
    stepwise.compute_target(batch);
    (void)stepwise.critic_loss_backward(batch);
    stepwise.critic_step();
    if (u % 2 == 0) {
      (void)stepwise.actor_loss_backward(batch);
      stepwise.actor_step();
      stepwise.polyak_update_targets();
    }
    CAPTURE(u);
    CHECK(copy(fused.actor().parameters()) == copy(stepwise.actor().parameters()));
    CHECK(copy(fused.critic().q1_network().parameters()) == copy(stepwise.critic().q1_network().parameters()));
    CHECK(copy(fused.critic().q2_network().parameters()) == copy(stepwise.critic().q2_network().parameters()));
    CHECK(copy(fused.target_critic().q1_network().parameters()) == copy(stepwise.target_critic().q1_network().parameters()));
    CHECK(copy(fused.target_actor().parameters()) == copy(stepwise.target_actor().parameters()));
  }
}

TEST_CASE("TD3 and DDPG determinism: one seed gives the same bits with 1 and 2 threads; another seed differs") {
  // Hidden 256 at batch 256: the actor's work is spread over both threads too, and DDPG's one
  // critic splits its own work (TwinCritic::splits_single).
  for (const bool ddpg : {false, true}) {
    CAPTURE(ddpg);
    const std::vector<float> one = td3_trace(ddpg, 1, 1);
    CHECK(sac::nn::bitwise_equal(td3_trace(ddpg, 1, 1), one));
    CHECK(sac::nn::bitwise_equal(td3_trace(ddpg, 1, 2), one));
    CHECK_FALSE(sac::nn::bitwise_equal(td3_trace(ddpg, 2, 1), one));
  }
}

TEST_CASE("TD3 and DDPG with bfloat16 products: refused without AVX512-BF16; else one or two threads give the same bits, float32 others") {
  Td3Options bf16;
  bf16.products = sac::nn::Products::bfloat16;
  if (!sac::test::bf16_options_usable(bf16, sac::nn::bf16_gemm_available)) return;
  for (const bool ddpg : {false, true}) {
    CAPTURE(ddpg);
    const std::vector<float> one = td3_trace(ddpg, 3, 1, sac::nn::Products::bfloat16);
    const std::vector<float> two = td3_trace(ddpg, 3, 2, sac::nn::Products::bfloat16);
    const std::vector<float> f32 = td3_trace(ddpg, 3, 1, sac::nn::Products::float32);
    CHECK(sac::nn::bitwise_equal(two, one));
    CHECK_FALSE(sac::nn::bitwise_equal(f32, one));
    for (std::size_t u = 0; u < 4; ++u) {  // the losses: trace[3u] (L_Q) and trace[3u + 1] (L_mu)
      for (const std::size_t i : {3 * u, 3 * u + 1}) {
        CAPTURE(i);
        if (i == 1 && !ddpg) {  // TD3's first update moves no actor: no actor loss yet on either side
          CHECK(one[i] == 0.0f);
          CHECK(f32[i] == 0.0f);
          continue;
        }
        CHECK(one[i] != f32[i]);  // other roundings ...
        CHECK(std::abs(one[i] - f32[i]) <= 0.05f * std::abs(f32[i]) + 1e-3f);  // ... of the same update
      }
    }
  }
}

TEST_CASE("TD3 act: mu(s) = tanh(f(s)) when deterministic; N(0, 0.1^2) around it, within [-1, 1], when exploring") {
  auto agent = sac::rl::Td3Agent<3, 1, Hidden<16, 16>>::create(Td3Options{}, 4).value();
  const sac::rl::Observation<3> s(0.3f, -0.5f, 0.2f);
  const float f = agent.actor().forward(Eigen::Vector3f(0.3f, -0.5f, 0.2f))(0, 0);
  const float mu = agent.act(s, sac::rl::ActMode::deterministic)[0];
  CHECK(mu == std::tanh(f));
  REQUIRE(std::abs(mu) < 0.5f);  // far enough from the bounds for the spread below
  double sum = 0, sum_sq = 0;
  const int n = 4000;
  for (int k = 0; k < n; ++k) {
    const float a = agent.act(s, sac::rl::ActMode::stochastic)[0];
    REQUIRE(a >= -1.0f);
    REQUIRE(a <= 1.0f);
    sum += a - mu;
    sum_sq += double(a - mu) * double(a - mu);
  }
  CHECK(std::abs(sum / n) < 0.01);                          // mean 0 (standard error 0.0016)
  CHECK(std::sqrt(sum_sq / n) == doctest::Approx(0.1).epsilon(0.05));  // std 0.1
}

}  // namespace td3_test
