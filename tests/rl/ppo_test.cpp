// PpoAgent and train_ppo: the options, GAE against its sum form, the Gaussian's log-probability
// and entropy, the loss's gradient against central differences in double precision (clipped and
// unclipped ratios and values), the gradient-norm clip, the learning-rate schedule, the time-limit
// bootstrap, and bitwise determinism.
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <stop_token>
#include <string>
#include <vector>

#include "../support/contract_throw.hpp"
#include "../support/gradcheck.hpp"
#include "../support/invalid_options.hpp"
#include "../support/non_finite_act.hpp"
#include "test_envs.hpp"

import sac.rl;

namespace ppo_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::nn::Hidden;
using sac::rl::PpoOptions;
using SmallPpo = sac::rl::PpoAgent<3, 2, Hidden<7, 5>, double>;

PpoOptions small_options() {
  PpoOptions o;
  o.rollout_steps = 16;
  o.minibatch_size = 8;
  return o;
}

// Rollouts of 8 steps in minibatches of 4, for the loop's tests on small tasks.
PpoOptions tiny_rollouts() {
  PpoOptions o;
  o.rollout_steps = 8;
  o.minibatch_size = 4;
  return o;
}

// `steps` steps of train_ppo, evaluated over two episodes.
sac::rl::PpoTrainOptions short_train(long long steps) {
  sac::rl::PpoTrainOptions t;
  t.total_steps = steps;
  t.eval_episodes = 2;
  return t;
}

template <class Span>
std::vector<double> copy(Span s) {
  return std::vector<double>(s.begin(), s.end());
}

// A task of 3-dimensional states and 1-dimensional actions whose episodes are cut by a time limit
// after `limit` steps: s_t = (t, 0.5, -0.5), reward 1 - a^2.
struct Countdown {
  static constexpr int observation_size = 3;
  static constexpr int action_size = 1;
  using ObservationType = sac::rl::Observation<3>;
  using ActionType = sac::rl::Action<1>;
  ObservationType reset(std::uint64_t) {
    t = 0;
    return ObservationType(0.0f, 0.5f, -0.5f);
  }
  sac::Expected<sac::rl::Step<3>> step(const ActionType& a) {
    ++t;
    if (!std::isfinite(a[0])) return sac::fail(sac::ErrorCode::invalid_argument, "non-finite action");
    return sac::rl::Step<3>{ObservationType(float(t), 0.5f, -0.5f), 1.0 - double(a[0]) * double(a[0]), false, t >= limit};
  }
  [[nodiscard]] ActionType action_low() const { return ActionType::Constant(-1.0f); }
  [[nodiscard]] ActionType action_high() const { return ActionType::Constant(1.0f); }
  int t = 0;
  int limit = 5;
};
}  // namespace

TEST_CASE("PPO act() on a NaN observation returns NaN and leaves the agent as it was; Inf acts as any huge value") {
  using Agent = sac::rl::PpoAgent<3, 1, Hidden<64, 64>>;
  const sac::rl::Observation<3> good(0.3f, -0.2f, 0.7f);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  for (const bool normalize : {false, true}) {
    CAPTURE(normalize);
    auto make = [normalize] {
      PpoOptions o;
      o.normalize_observations = normalize;
      auto agent = Agent::create(o, 4).value();
      for (float x : {0.1f, -0.4f, 0.9f}) agent.observe(sac::rl::Observation<3>(x, 2 * x, -x));  // statistics that normalise
      return agent;
    };
    sac::test::check_non_finite_act(make, good, {nan});
    // +-Inf is no NaN here: normalised, an observation is clipped to +-observation_clip standard
    // deviations (CleanRL's clip); raw, the tanh layers saturate at +-1 as for any huge input.
    auto agent = make();
    for (int at = 0; at < 3; ++at) {
      for (const float sign : {1.0f, -1.0f}) {
        CAPTURE(at);
        CAPTURE(sign);
        sac::rl::Observation<3> infinite = good, huge = good;
        infinite[at] = sign * inf;
        huge[at] = sign * 1e30f;
        CHECK(agent.act(infinite, sac::rl::ActMode::deterministic) == agent.act(huge, sac::rl::ActMode::deterministic));
      }
    }
  }
}

TEST_CASE("PPO: every invalid option is refused with an error naming its field") {
  using O = PpoOptions;
  sac::test::check_invalid_options<O>(
      {
          {"lr", [](O& o) { o.lr = 0; }},
          {"gamma", [](O& o) { o.gamma = 1.01; }},
          {"gae_lambda", [](O& o) { o.gae_lambda = -0.1; }},
          {"rollout_steps", [](O& o) { o.rollout_steps = 0; }},
          {"minibatch_size", [](O& o) { o.minibatch_size = 100; }},
          {"minibatch_size", [](O& o) { o.minibatch_size = 1; }},
          {"epochs", [](O& o) { o.epochs = 0; }},
          {"clip_coef", [](O& o) { o.clip_coef = 0; }},
          {"ent_coef", [](O& o) { o.ent_coef = -0.01; }},
          {"vf_coef", [](O& o) { o.vf_coef = std::nan(""); }},
          {"max_grad_norm", [](O& o) { o.max_grad_norm = 0; }},
          {"target_kl", [](O& o) { o.target_kl = -1; }},
          {"initial_log_std", [](O& o) { o.initial_log_std = INFINITY; }},
          {"observation_clip", [](O& o) { o.observation_clip = 0; }},
          {"reward_clip", [](O& o) { o.reward_clip = -1; }},
          {"adam_beta1", [](O& o) { o.adam_beta1 = 1; }},
          {"adam_beta2", [](O& o) { o.adam_beta2 = -0.5; }},
          {"adam_eps", [](O& o) { o.adam_eps = -1; }},
          {"lr must be > 0 and finite in float32", [](O& o) { o.lr = 1e-50; }},
          {"lr / (1 - adam_beta1)", [](O& o) { o.lr = 1e38; }},
          {"clip_coef", [](O& o) { o.clip_coef = 1e39; }},
          {"vf_coef", [](O& o) { o.vf_coef = 1e300; }},
          {"initial_log_std", [](O& o) { o.initial_log_std = 100; }},
          {"reward_clip", [](O& o) { o.reward_clip = 1e39; }},
      },
      [](const O& o) { return sac::rl::PpoAgent<3, 1, Hidden<8, 8>>::create(o, 0); });
  sac::rl::PpoTrainOptions t;
  CHECK(t.validate().has_value());
  t.eval_episodes = 0;
  REQUIRE_FALSE(t.validate().has_value());
  CHECK(t.validate().error().detail.find("eval_episodes") != std::string::npos);
  t.eval_episodes = 1;
  t.eval_max_episode_steps = 0;
  REQUIRE_FALSE(t.validate().has_value());
  CHECK(t.validate().error().detail == "eval_max_episode_steps must be >= 1");
}

TEST_CASE("train_ppo's evaluation of a task that never ends an episode is an error after eval_max_episode_steps") {
  PpoOptions o = tiny_rollouts();
  o.epochs = 1;
  auto agent = sac::rl::PpoAgent<2, 1, Hidden<8, 8>>::create(o, 3).value();
  sac::test::Endless env, eval_env;
  sac::rl::PpoTrainOptions t;
  t.total_steps = 16;
  t.eval_episodes = 1;
  t.eval_max_episode_steps = 40;
  const auto trained = sac::rl::train_ppo(agent, env, eval_env, t);
  REQUIRE_FALSE(trained.has_value());
  CHECK(trained.error().message() ==
        "invalid_argument: evaluation episode 0 did not end within 40 steps: the task has no time limit (wrap it in TimeLimit), or raise the limit");
  CHECK(eval_env.t == 40);
}

TEST_CASE("PPO: GAE(lambda) equals its sum form, sum_k (gamma lambda)^k delta_t+k up to the episode's end") {
  const int T = 12;
  const double gamma = 0.97, lambda = 0.9;
  sac::rl::PpoRollout<3, 2, double> rollout(T);
  sac::Rng rng(4);
  std::vector<double> r(T), v(T), end(T);
  for (int t = 0; t < T; ++t) {
    r[t] = rng.normal_double();
    v[t] = rng.normal_double();
    end[t] = (t == 3 || t == 8) ? 1.0 : 0.0;
    rollout.add(Eigen::Vector3d::Constant(t), Eigen::Vector2d::Zero(), 0.0, v[t], r[t], end[t] > 0);
  }
  const double last_value = 0.7;
  rollout.compute_advantages(last_value, gamma, lambda);
  for (int t = 0; t < T; ++t) {
    double a = 0, weight = 1;
    for (int k = t; k < T; ++k) {
      const double next_v = k + 1 < T ? v[k + 1] : last_value;
      const double delta = r[k] + gamma * (1.0 - end[k]) * next_v - v[k];
      a += weight * delta;
      if (end[k] > 0) break;  // nothing flows back across an episode's end
      weight *= gamma * lambda;
    }
    CAPTURE(t);
    CHECK(rollout.advantages()(0, t) == doctest::Approx(a).epsilon(1e-12));
    CHECK(rollout.returns()(0, t) == doctest::Approx(a + v[t]).epsilon(1e-12));
  }
  CHECK(rollout.states()(0, 5) == 5.0);
  rollout.clear();
  CHECK(rollout.size() == 0);
}

TEST_CASE("PPO: the Gaussian's log-probability and entropy are the closed forms; act's modes") {
  auto agent = SmallPpo::create(small_options(), 1).value();
  agent.log_std()[0] = -0.4;
  agent.log_std()[1] = 0.3;
  const Eigen::Vector2d mu(0.2, -0.5), a(0.9, -1.4);
  double expected = 0, entropy = 0;
  for (int j = 0; j < 2; ++j) {
    const double sigma = std::exp(agent.log_std()[j]);
    expected += std::log(std::exp(-(a[j] - mu[j]) * (a[j] - mu[j]) / (2 * sigma * sigma)) / (sigma * std::sqrt(2 * std::numbers::pi)));
    entropy += 0.5 * std::log(2 * std::numbers::pi * std::numbers::e * sigma * sigma);
  }
  CHECK(agent.log_prob(a, mu) == doctest::Approx(expected).epsilon(1e-12));
  CHECK(agent.entropy() == doctest::Approx(entropy).epsilon(1e-12));

  // With no observation statistics yet, the state is normalised by mean 0, var 1: as it is.
  const sac::rl::Observation<3> obs(0.3f, -0.2f, 0.1f);
  const Eigen::Vector3d s = agent.normalize(obs);
  CHECK(s[0] == doctest::Approx(0.3 / std::sqrt(1 + 1e-8)).epsilon(1e-6));
  const Eigen::Vector2d mean = agent.actor().forward(s).col(0);
  const auto det = agent.act(obs, sac::rl::ActMode::deterministic);
  CHECK(det[0] == float(mean[0]));  // the head starts at gain 0.01, so the mean is well inside [-1, 1]
  CHECK(det[1] == float(mean[1]));
  // Stochastic: mean mu, std sigma per dimension (before the clip, rare here).
  double sum0 = 0, sq0 = 0;
  const int n = 20000;
  agent.log_std()[0] = std::log(0.2);
  for (int i = 0; i < n; ++i) {
    const double x = agent.act(obs, sac::rl::ActMode::stochastic)[0];
    CHECK(std::abs(x) <= 1.0);
    sum0 += x;
    sq0 += x * x;
  }
  CHECK(sum0 / n == doctest::Approx(mean[0]).epsilon(0.02).scale(1.0));
  CHECK(std::sqrt(sq0 / n - (sum0 / n) * (sum0 / n)) == doctest::Approx(0.2).epsilon(0.03));
  // sample(): log_prob is log pi(a|s) of its own action, value is V(s).
  const auto smp = agent.sample(s);
  CHECK(smp.log_prob == doctest::Approx(agent.log_prob(smp.action, mean)).epsilon(1e-12));
  CHECK(smp.value == agent.critic().forward(s)(0, 0));
}

TEST_CASE("PPO: the loss's gradient matches central differences, with clipped and unclipped ratios and values") {
  for (const bool clip_v : {true, false}) {
    for (const bool normalize : {true, false}) {
      PpoOptions o = small_options();
      o.clip_value_loss = clip_v;
      o.normalize_advantages = normalize;
      o.ent_coef = 0.01;
      auto agent = SmallPpo::create(o, 2).value();
      agent.log_std()[0] = -0.3;
      agent.log_std()[1] = 0.2;
      // larger weights than the 0.01 head gain so that every parameter matters
      sac::Rng w(9);
      for (double& p : agent.actor().parameters()) p += 0.3 * w.normal_double();
      for (double& p : agent.critic().parameters()) p += 0.3 * w.normal_double();
      SmallPpo::Minibatch mb(8);
      sac::Rng data(5);
      // ratios well inside [0.8, 1.2] and well outside it on both sides, advantages of both signs;
      // V_old within and beyond eps of V, so each branch of both maxima is taken
      const double ratios[8] = {0.9, 1.1, 0.5, 1.6, 1.05, 0.6, 1.4, 0.95};
      const double v_offsets[8] = {0.05, -0.1, 0.5, -0.6, 0.02, 0.4, -0.45, -0.03};
      for (int i = 0; i < 8; ++i) {
        for (int j = 0; j < 3; ++j) mb.states()(j, i) = data.normal_double();
        const Eigen::Vector2d mu = agent.actor().forward(Eigen::Vector3d(mb.states().col(i))).col(0);
        const Eigen::Vector2d a(mu[0] + 0.7 * data.normal_double(), mu[1] + 0.7 * data.normal_double());
        mb.actions().col(i) = a;
        mb.log_probs()(0, i) = agent.log_prob(a, mu) - std::log(ratios[i]);  // r_i = ratios[i]
        mb.advantages()(0, i) = (i % 2 == 0 ? 1.0 : -1.0) * (0.5 + data.uniform_double());
        const double v = agent.critic().forward(Eigen::Vector3d(mb.states().col(i)))(0, 0);
        mb.values()(0, i) = v - v_offsets[i];
        mb.returns()(0, i) = v + data.normal_double();
      }
      const sac::rl::PpoLoss loss = agent.loss_backward(mb);
      CHECK(loss.clip_fraction == doctest::Approx(4.0 / 8.0));
      CHECK(std::isfinite(loss.total));
      const std::vector<double> analytic = copy(agent.gradients());
      auto total = [&] { return agent.loss_backward(mb).total; };
      const std::size_t na = SmallPpo::Actor::parameter_count;
      const auto actor = sac::test::check_gradient(agent.actor().parameters(), std::span(analytic).first(na), total);
      const auto log_std = sac::test::check_gradient(agent.log_std(), std::span(analytic).subspan(na, 2), total);
      const auto critic = sac::test::check_gradient(agent.critic().parameters(), std::span(analytic).subspan(na + 2), total);
      CAPTURE(clip_v);
      CAPTURE(normalize);
      CHECK(actor.max_rel_error < 1e-6);
      CHECK(log_std.max_rel_error < 1e-6);
      CHECK(critic.max_rel_error < 1e-6);
      CHECK(actor.max_abs_numeric > 1e-3);
      CHECK(log_std.max_abs_numeric > 1e-3);
      CHECK(critic.max_abs_numeric > 1e-3);
    }
  }
}

TEST_CASE("PPO: clip_gradients scales the global norm down to max_grad_norm and leaves a smaller one alone") {
  for (const double max_norm : {1e-3, 1e6}) {
    PpoOptions o = small_options();
    o.max_grad_norm = max_norm;
    auto agent = SmallPpo::create(o, 3).value();
    SmallPpo::Minibatch mb(8);
    sac::Rng data(6);
    for (int i = 0; i < 8; ++i) {
      for (int j = 0; j < 3; ++j) mb.states()(j, i) = data.normal_double();
      mb.actions()(0, i) = data.normal_double();
      mb.actions()(1, i) = data.normal_double();
      mb.log_probs()(0, i) = -2.0;
      mb.advantages()(0, i) = data.normal_double();
      mb.values()(0, i) = 0.0;
      mb.returns()(0, i) = 3.0 * data.normal_double();
    }
    (void)agent.loss_backward(mb);
    const std::vector<double> before = copy(agent.gradients());
    double sq = 0;
    for (double g : before) sq += g * g;
    const double norm = agent.clip_gradients();
    CHECK(norm == doctest::Approx(std::sqrt(sq)).epsilon(1e-12));
    REQUIRE(norm > 1e-3);
    const double scale = max_norm < norm ? max_norm / (norm + 1e-6) : 1.0;
    double after = 0;
    for (std::size_t i = 0; i < before.size(); ++i) {
      CHECK(agent.gradients()[i] == doctest::Approx(before[i] * scale).epsilon(1e-12));
      after += agent.gradients()[i] * agent.gradients()[i];
    }
    CHECK(std::sqrt(after) == doctest::Approx(std::min(max_norm, norm)).epsilon(1e-5));
  }
}

TEST_CASE("PPO: update takes epochs x T / m steps (fewer under target_kl), the same bits for the same seed") {
  auto fill = [](SmallPpo::Rollout& rollout, std::uint64_t seed) {
    sac::Rng data(seed);
    for (int t = 0; t < 16; ++t) {
      rollout.add(Eigen::Vector3d(data.normal_double(), data.normal_double(), data.normal_double()),
                  Eigen::Vector2d(data.normal_double(), data.normal_double()), -2.0 + 0.1 * data.normal_double(),
                  data.normal_double(), data.normal_double(), t % 7 == 6);
    }
    rollout.compute_advantages(0.3, 0.99, 0.95);
  };
  SmallPpo::Rollout rollout(16);
  {
    // a rollout without its advantages is a programmer error, caught by the contract check
    SmallPpo::Rollout raw(16);
    for (int t = 0; t < 16; ++t) raw.add(Eigen::Vector3d::Zero(), Eigen::Vector2d::Zero(), 0.0, 0.0, 0.0, false);
    CHECK_FALSE(raw.advantages_ready());
    auto agent = SmallPpo::create(small_options(), 4).value();
    sac::test::ThrowOnContract guard;
    CHECK_THROWS_AS((void)agent.update(raw), sac::test::ContractBroken);
  }
  fill(rollout, 8);
  CHECK(rollout.advantages_ready());
  auto a = SmallPpo::create(small_options(), 4).value();
  auto b = SmallPpo::create(small_options(), 4).value();
  auto c = SmallPpo::create(small_options(), 5).value();
  const sac::rl::PpoStats sa = a.update(rollout);
  const sac::rl::PpoStats sb = b.update(rollout);
  (void)c.update(rollout);
  CHECK(sa.minibatches == 10 * 2);
  CHECK(a.optimizer().steps() == 20);
  CHECK(sa.learning_rate == 3e-4);
  CHECK(sac::nn::bitwise_equal(a.actor().parameters(), b.actor().parameters()));
  CHECK(sac::nn::bitwise_equal(a.critic().parameters(), b.critic().parameters()));
  CHECK(sac::nn::bitwise_equal(a.log_std(), b.log_std()));
  CHECK(sa.policy_loss == sb.policy_loss);
  CHECK_FALSE(sac::nn::bitwise_equal(a.actor().parameters(), c.actor().parameters()));

  PpoOptions early = small_options();
  early.target_kl = 1e-12;  // any change of the policy exceeds it: one epoch only
  auto d = SmallPpo::create(early, 4).value();
  const sac::rl::PpoStats sd = d.update(rollout);
  CHECK(sd.minibatches == 2);
  CHECK(sd.approx_kl > 1e-12);
}

TEST_CASE("train_ppo: the learning rate falls linearly, truncation bootstraps, same seed same bits, errors carry the step") {
  PpoOptions o = tiny_rollouts();
  o.epochs = 2;
  o.normalize_observations = false;  // so that V(s_final) can be recomputed after the rollout
  o.normalize_rewards = false;
  using Agent = sac::rl::PpoAgent<3, 1, Hidden<8, 8>>;
  auto agent = Agent::create(o, 7).value();
  Countdown env, eval_env;
  sac::rl::PpoTrainOptions t;
  t.total_steps = 36;  // four rollouts and 4 steps not learnt from
  t.eval_episodes = 2;
  std::vector<double> rates;
  int rollouts = 0;
  sac::rl::PpoCallbacks<3, 1> callbacks;
  callbacks.on_update = [&](long long, const sac::rl::PpoStats& s) { rates.push_back(s.learning_rate); };
  callbacks.on_rollout = [&](const sac::rl::PpoRollout<3, 1>& r) {
    ++rollouts;
    for (int k = 0; k < 8; ++k) {
      const float time = r.states()(0, k);
      const bool last = time == 4.0f;  // the fifth step of an episode hits the limit
      CAPTURE(k);
      CHECK(r.ends()(0, k) == (last ? 1.0f : 0.0f));
      const float a = std::clamp(r.actions()(0, k), -1.0f, 1.0f);
      float reward = float(1.0 - double(a) * double(a));
      if (last) reward = float(double(reward) + 0.99 * double(agent.value(Eigen::Vector3f(5.0f, 0.5f, -0.5f))));
      CHECK(r.rewards()(0, k) == doctest::Approx(reward).epsilon(1e-6));
    }
  };
  const auto summary = sac::rl::train_ppo(agent, env, eval_env, t, callbacks);
  REQUIRE(summary.has_value());
  CHECK(summary->updates == 4);
  CHECK(rollouts == 4);
  CHECK(summary->episodes == 36 / 5);
  REQUIRE(rates.size() == 4);
  for (int k = 0; k < 4; ++k) CHECK(rates[std::size_t(k)] == doctest::Approx(3e-4 * (1.0 - k / 4.0)).epsilon(1e-12));

  auto again = Agent::create(o, 7).value();
  Countdown env2, eval2;
  REQUIRE(sac::rl::train_ppo(again, env2, eval2, t).has_value());
  CHECK(sac::nn::bitwise_equal(agent.actor().parameters(), again.actor().parameters()));
  CHECK(sac::nn::bitwise_equal(agent.critic().parameters(), again.critic().parameters()));

  auto broken = Agent::create(o, 7).value();
  broken.log_std()[0] = std::nanf("");
  Countdown env3, eval3;
  const auto failed = sac::rl::train_ppo(broken, env3, eval3, t);
  REQUIRE_FALSE(failed.has_value());
  CHECK(failed.error().code == sac::ErrorCode::non_finite);
  CHECK(failed.error().detail == "training step 0: the policy's action[0] is NaN: training diverged (the agent's parameters are no longer finite)");
  t.total_steps = 0;
  CHECK_FALSE(sac::rl::train_ppo(agent, env, eval_env, t).has_value());
}

TEST_CASE("train_ppo stopped early says so, learns no rollout in progress and evaluates at the step reached") {
  using Agent = sac::rl::PpoAgent<3, 1, Hidden<8, 8>>;
  auto agent = Agent::create(tiny_rollouts(), 7).value();
  Countdown env, eval_env;
  std::stop_source stop;
  sac::rl::PpoCallbacks<3, 1> callbacks;
  long long last_eval = -1;
  callbacks.on_episode = [&](const sac::rl::EpisodeRecord& e) {
    if (e.step == 10) stop.request_stop();  // Countdown's second episode ends at step 10
  };
  callbacks.on_eval = [&](const sac::rl::EvalRecord& e) { last_eval = e.step; };
  const auto summary = sac::rl::train_ppo(agent, env, eval_env, short_train(36), callbacks, stop.get_token());
  REQUIRE(summary.has_value());
  CHECK(summary->stopped);
  CHECK(summary->steps == 10);
  CHECK(summary->episodes == 2);
  CHECK(summary->updates == 1);  // the rollout of steps 0-7; steps 8 and 9 are not learnt from
  CHECK(summary->final_eval.step == 10);
  CHECK(last_eval == 10);
  // Asked to stop before it starts: no step, the evaluation of the agent as it is.
  const auto none = sac::rl::train_ppo(agent, env, eval_env, short_train(36), {}, stop.get_token());
  REQUIRE(none.has_value());
  CHECK(none->stopped);
  CHECK(none->steps == 0);
  CHECK(none->updates == 0);
  const auto whole = sac::rl::train_ppo(agent, env, eval_env, short_train(36));
  REQUIRE(whole.has_value());
  CHECK_FALSE(whole->stopped);
  CHECK(whole->steps == 36);
  CHECK(whole->updates == 4);
}

TEST_CASE("train_ppo refuses a task whose action bounds cannot be rescaled to, before the normaliser sees a reset") {
  auto agent = sac::rl::PpoAgent<2, 1, Hidden<8, 8>>::create(tiny_rollouts(), 3).value();
  const sac::rl::PpoTrainOptions t = short_train(16);
  sac::test::Rebounded<sac::test::TargetBandit> env, eval_env;
  env.low = sac::rl::Action<1>::Constant(2.0f);  // above high = 1
  const auto r = sac::rl::train_ppo(agent, env, eval_env, t);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == sac::ErrorCode::invalid_argument);
  CHECK(r.error().detail.rfind("train_ppo: the task's action_low[0] = 2, action_high[0] = 1: each bound must be finite", 0) == 0);
  CHECK(agent.observation_statistics().count() == doctest::Approx(1e-4));  // it saw no observation
}

TEST_CASE("train_ppo refuses a task's NaN or Inf, and a reward beyond float, before the normaliser or the rollout sees it") {
  using sac::test::Fault;
  using Agent = sac::rl::PpoAgent<2, 1, Hidden<8, 8>>;
  const PpoOptions o = tiny_rollouts();
  const sac::rl::PpoTrainOptions t = short_train(24);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    Fault fault;
    long long at;
    double value;
    std::string detail;
  };
  for (const Case& c : {Case{Fault::observation, 3, nan, "training step 3: the task's observation[1] is NaN (not stored)"},
                        Case{Fault::reward, 10, 1e39, "training step 10: the task's reward 1e+39 is beyond float's range (not stored)"},
                        Case{Fault::reset, 12, nan, "training step 13: the task's reset observation[0] is NaN"}}) {
    CAPTURE(c.detail);
    auto agent = Agent::create(o, 3).value();
    sac::test::Faulty<sac::test::TargetBandit> env, eval_env;
    env.fault = c.fault;
    env.at = c.at;
    env.value = c.value;
    long long rollouts = 0;
    sac::rl::PpoCallbacks<2, 1> callbacks;
    callbacks.on_rollout = [&](const sac::rl::PpoRollout<2, 1>& r) {
      ++rollouts;
      CHECK(r.rewards().allFinite());
      CHECK(r.states().allFinite());
    };
    const auto r = sac::rl::train_ppo(agent, env, eval_env, t, callbacks);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == sac::ErrorCode::non_finite);
    CHECK(r.error().detail == c.detail);
    CHECK(rollouts == c.at / 8);  // the rollouts that ended before the fault
    // The normaliser saw every observation before the bad one (it starts from a count of 1e-4).
    CHECK(agent.observation_statistics().count() == doctest::Approx(double(c.at + 1) + 1e-4).epsilon(1e-12));
    CHECK(agent.observation_statistics().mean().allFinite());
  }
}

}  // namespace ppo_test
