// One full SAC update (the tutorial's six steps) at the sizes, TD3's and DDPG's updates
// at SAC's Pendulum sizes, act() at batch 1, environment steps per second, and the training loop's
// steps without updates (LoopSteps: what its bookkeeping and checks cost). FLOPs per update are
// counted from the layer shapes (see docs/benchmarks.md): forward/backward GEMMs only, 2 flops per
// multiply-add.
#include <Eigen/Core>
#include <benchmark/benchmark.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <span>
#include <utility>

#include "gemm_roofline.hpp"

import sac;

namespace {

// Multiply-adds of one update per sample, for Q nets of In = S + A inputs and a policy of S
// inputs and 2A outputs, hidden (h, h):
//   target: policy forward + 2 target-Q forwards
//   critic: 2 Q forwards + 2 Q backwards (weight grads; input grads of layers 2 and 3)
//   actor:  policy forward + 2 Q forwards + 1 Q input-backward + policy backward (each column goes
//           back through the critic that gave min(Q1, Q2) only: TwinCritic::backward_min_actions)
template <int S, int A, int H>
constexpr double update_macs_per_sample() {
  const double q = double(S + A) * H + double(H) * H + H;   // one Q forward
  const double q_dx = double(H) * H + H + double(S + A) * H;  // one Q input backward (all layers)
  const double q_dw = q;                                       // one Q weight backward
  const double q_dx_inner = double(H) * H + H;                 // input grads of the upper layers
  const double pi = double(S) * H + double(H) * H + double(H) * 2 * A;
  const double pi_dw = pi, pi_dx_inner = double(H) * H + double(H) * 2 * A;
  return (pi + 2 * q) + (2 * q + 2 * q_dw + 2 * q_dx_inner) + (pi + 2 * q + q_dx + pi_dw + pi_dx_inner);
}

// An agent at the given sizes with the tutorial's other options.
template <int S, int A, int H, int B, int Threads, bool Twin = true, sac::nn::Products P = sac::nn::Products::float32>
sac::rl::Agent<S, A, sac::nn::Hidden<H, H>> bench_agent() {
  sac::rl::SacOptions options;
  options.batch_size = B;
  options.threads = Threads;
  options.twin_critics = Twin;
  options.products = P;
  return sac::rl::Agent<S, A, sac::nn::Hidden<H, H>>::create(options, 1).value();
}

// 10,000 random transitions (episodes of 200 steps) to sample batches from.
template <int S, int A>
sac::rl::ReplayBuffer<S, A> filled_buffer(sac::Rng& rng) {
  sac::rl::ReplayBuffer<S, A> buffer(10000);
  for (int k = 0; k < 10000; ++k) {
    sac::rl::Observation<S> s;
    for (int j = 0; j < S; ++j) s[j] = rng.normal_float();
    sac::rl::Action<A> a;
    for (int j = 0; j < A; ++j) a[j] = rng.uniform(-1.0f, 1.0f);
    buffer.add(s, a, rng.normal_float(), s, k % 200 == 199);
  }
  return buffer;
}

// A replay sample and an update per iteration, and the updates/s counter.
template <int S, int A, class AgentT>
void time_updates(benchmark::State& state, AgentT& agent, int batch_size) {
  sac::Rng rng(2);
  sac::rl::ReplayBuffer<S, A> buffer = filled_buffer<S, A>(rng);
  sac::rl::TransitionBatch<S, A> batch(batch_size);
  for (auto _ : state) {
    buffer.sample(rng, batch);
    benchmark::DoNotOptimize(agent.update(batch));
  }
  state.counters["updates/s"] = benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
}

template <int S, int A, int H, int B, int Threads = 1, sac::nn::Products P = sac::nn::Products::float32>
void BM_Update(benchmark::State& state) {
  if (P == sac::nn::Products::bfloat16 && !sac::nn::bf16_gemm_available) {
    state.SkipWithError("built without AVX512-BF16");
    return;
  }
  auto agent = bench_agent<S, A, H, B, Threads, true, P>();
  time_updates<S, A>(state, agent, B);
  state.counters["FLOPS"] = benchmark::Counter(2.0 * update_macs_per_sample<S, A, H>() * B,
                                               benchmark::Counter::kIsIterationInvariantRate);
}

// SAC's single-Q ablation (one critic: with two threads it splits its own work).
template <int S, int A, int H, int B, int Threads = 1>
void BM_SingleQUpdate(benchmark::State& state) {
  auto agent = bench_agent<S, A, H, B, Threads, false>();
  time_updates<S, A>(state, agent, B);
}

// One Td3Agent update (TD3's defaults, or DDPG's preset) at SAC's sizes: the actor and the
// targets move on every policy_delay-th update, so the rate is the mean over both kinds.
template <int S, int A, int H, int B, int Threads = 1, bool Ddpg = false, sac::nn::Products P = sac::nn::Products::float32>
void BM_Td3Update(benchmark::State& state) {
  if (P == sac::nn::Products::bfloat16 && !sac::nn::bf16_gemm_available) {
    state.SkipWithError("built without AVX512-BF16");
    return;
  }
  sac::rl::Td3Options options = Ddpg ? sac::rl::ddpg_options() : sac::rl::Td3Options{};
  options.batch_size = B;
  options.threads = Threads;
  options.products = P;
  auto agent = sac::rl::Td3Agent<S, A, sac::nn::Hidden<H, H>>::create(options, 1).value();
  time_updates<S, A>(state, agent, B);
}

// One PpoAgent update with CleanRL's settings (a rollout of 2048 steps, 10 epochs of 32
// minibatches of 64, hidden (64, 64) tanh): the rollout is filled once, from the agent's own
// samples at normal states, and learnt from again on every iteration.
template <int S, int A>
void BM_PpoUpdate(benchmark::State& state) {
  auto agent = sac::rl::PpoAgent<S, A>::create(sac::rl::PpoOptions{}, 1).value();
  sac::rl::PpoRollout<S, A> rollout(agent.options().rollout_steps);
  sac::Rng rng(2);
  for (int t = 0; t < agent.options().rollout_steps; ++t) {
    sac::nn::Vector<S, float> x;
    for (int j = 0; j < S; ++j) x[j] = rng.normal_float();
    const auto smp = agent.sample(x);
    rollout.add(x, smp.action, smp.log_prob, smp.value, rng.normal_float(), t % 200 == 199);
  }
  rollout.compute_advantages(0.0f, 0.99, 0.95);
  for (auto _ : state) benchmark::DoNotOptimize(agent.update(rollout));
  const double steps = double(agent.options().epochs) * agent.options().rollout_steps / agent.options().minibatch_size;
  state.counters["minibatch_steps/s"] = benchmark::Counter(steps, benchmark::Counter::kIsIterationInvariantRate);
}
// A rollout step's policy work: a ~ N(mu(s), sigma^2), log pi(a|s) and V(s) for one state.
template <int S, int A>
void BM_PpoSample(benchmark::State& state) {
  auto agent = sac::rl::PpoAgent<S, A>::create(sac::rl::PpoOptions{}, 1).value();
  sac::nn::Vector<S, float> x = sac::nn::Vector<S, float>::Constant(0.3f);
  for (auto _ : state) benchmark::DoNotOptimize(agent.sample(x));
}

// update() timed step by step (the same calls in the same order), so the docs can say where an
// update's time goes: step 1 (target), steps 2 and 5 (critics and Polyak), step 3 (actor loss
// and backward), the actor's Adam step, step 4 (temperature).
template <int S, int A, int H, int B, int Threads = 1>
void BM_UpdateSteps(benchmark::State& state) {
  auto agent = bench_agent<S, A, H, B, Threads>();
  sac::Rng rng(2);
  sac::rl::ReplayBuffer<S, A> buffer = filled_buffer<S, A>(rng);
  sac::rl::TransitionBatch<S, A> batch(B);
  using Clock = std::chrono::steady_clock;
  std::array<double, 6> seconds{};
  double q1_columns = 0;
  for (auto _ : state) {
    const Clock::time_point t0 = Clock::now();
    buffer.sample(rng, batch);
    const Clock::time_point t1 = Clock::now();
    agent.compute_target(batch);
    const Clock::time_point t2 = Clock::now();
    benchmark::DoNotOptimize(agent.critic_update(batch));
    const Clock::time_point t3 = Clock::now();
    benchmark::DoNotOptimize(agent.actor_loss_backward(batch));
    const Clock::time_point t4 = Clock::now();
    agent.actor_step();
    const Clock::time_point t5 = Clock::now();
    benchmark::DoNotOptimize(agent.temperature_step());
    const Clock::time_point t6 = Clock::now();
    const std::array<Clock::time_point, 7> t{t0, t1, t2, t3, t4, t5, t6};
    for (std::size_t k = 0; k < seconds.size(); ++k) seconds[k] += std::chrono::duration<double>(t[k + 1] - t[k]).count();
    // Step 3's columns that go back through Q1 (see TwinCritic::backward_min_actions), untimed.
    for (sac::nn::Index j = 0; j < B; ++j) q1_columns += agent.critic().q1()(0, j) < agent.critic().q2()(0, j) ? 1.0 : 0.0;
  }
  const std::array<const char*, 6> names{"sample_us", "target_us", "critics_us", "actor_loss_us", "actor_adam_us", "alpha_us"};
  for (std::size_t k = 0; k < seconds.size(); ++k) state.counters[names[k]] = 1e6 * seconds[k] / double(state.iterations());
  state.counters["q1_share"] = q1_columns / (double(B) * double(state.iterations()));
}

// One action for one state at hidden 256: Pendulum sizes (3, 1) or HalfCheetah sizes (17, 6),
// with float32 or bfloat16 products (whose copy of W is packed at the first act and kept: the
// parameters do not change here). With Repack each act follows a change of the parameters (as in
// training, one update per step), so with bfloat16 it packs W's pairs again: the difference to
// the row without it is that cost.
template <sac::rl::ActMode Mode, int S = 3, int A = 1, sac::nn::Products P = sac::nn::Products::float32, bool Repack = false>
void BM_Act(benchmark::State& state) {
  if (P == sac::nn::Products::bfloat16 && !sac::nn::bf16_gemm_available) {
    state.SkipWithError("built without AVX512-BF16");
    return;
  }
  sac::rl::SacOptions options;
  options.products = P;
  auto agent = sac::rl::Agent<S, A>::create(options, 1).value();
  sac::rl::Observation<S> s;
  for (int i = 0; i < S; ++i) s(i) = i < 3 ? std::array<float, 3>{0.1f, -0.9f, 0.3f}[std::size_t(i)] : 0.1f * float(i % 7) - 0.3f;
  {  // the share of zeros in the 256 x 256 layer's input, relu(W0 s + b0): what its lane-major copy skips
    const std::span<const float> p = std::as_const(agent.policy().network()).parameters();
    int zeros = 0;
    for (int i = 0; i < 256; ++i) {
      float h = p[std::size_t(256 * S + i)];
      for (int j = 0; j < S; ++j) h += p[std::size_t(i * S + j)] * s(j);
      zeros += h <= 0.0f ? 1 : 0;
    }
    state.counters["input_zeros"] = double(zeros) / 256.0;
  }
  for (auto _ : state) {
    if constexpr (Repack) benchmark::DoNotOptimize(agent.policy().network().parameters().data());  // handed out for writing
    benchmark::DoNotOptimize(agent.act(s, Mode));
  }
}

// One fork/join of the two-thread runner with empty tasks: the caller usually finishes its own
// before the helper has seen the request, and then runs the second task itself.
void BM_PairRunner(benchmark::State& state) {
  sac::PairRunner runner(2);
  int a = 0, b = 0;
  for (auto _ : state) {
    runner.run([&] { benchmark::DoNotOptimize(++a); }, [&] { benchmark::DoNotOptimize(++b); });
  }
}

// One hand-over and back: the first task waits (up to 1 s) until the helper has run the second,
// so each iteration is a round trip between the cores, the least a split task costs.
void BM_PairRunnerHandOver(benchmark::State& state) {
  sac::PairRunner runner(2);
  std::atomic<std::uint64_t> done{0};
  std::uint64_t n = 0, taken_back = 0;
  for (auto _ : state) {
    ++n;
    runner.run(
        [&] {
          const auto start = std::chrono::steady_clock::now();
          while (done.load(std::memory_order_acquire) != n && std::chrono::steady_clock::now() - start < std::chrono::seconds(1)) {
          }
          if (done.load(std::memory_order_acquire) != n) ++taken_back;
        },
        [&] { done.store(n, std::memory_order_release); });
  }
  state.counters["taken_back"] = double(taken_back);  // runs the helper missed for a whole second: 0 expected
}

template <class Env>
void BM_EnvStep(benchmark::State& state) {
  Env env;
  (void)env.reset(0);
  sac::Rng rng(1);
  typename Env::ActionType a;
  std::uint64_t episode = 1;
  for (auto _ : state) {
    for (int j = 0; j < Env::action_size; ++j) a[j] = rng.uniform(-1.0f, 1.0f);
    const auto s = env.step(a);
    benchmark::DoNotOptimize(s);
    if (s->terminated || s->truncated) (void)env.reset(episode++);
  }
  state.counters["steps/s"] = benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
}

// Training-loop steps without updates at Pendulum's sizes, hidden (64, 64): a stochastic act, the
// task's step and the store, per step. With `Loop`, Trainer::run does them, with its bookkeeping
// and its checks of the action, the observation and the reward; without, a bare loop does the same
// three calls, and with `Checks` the loop's checks too (so the three rows give the checks' cost and
// the rest of the loop's). 1000 steps per iteration, 60 iterations: the batch of 65536 is never
// reached, so no update runs (the agent's workspaces are that wide, which act does not read).
template <bool Loop, bool Checks = false>
void BM_LoopSteps(benchmark::State& state) {
  constexpr int steps = 1000;
  sac::rl::SacOptions options;
  options.batch_size = 65536;
  auto agent = sac::rl::Agent<3, 1, sac::nn::Hidden<64, 64>>::create(options, 1).value();
  sac::envs::Pendulum env, eval_env;
  sac::rl::TrainOptions t;
  t.total_steps = 1'000'000;
  t.start_steps = 0;
  t.buffer_capacity = 65536;
  auto trainer = sac::rl::make_trainer(agent, env, eval_env, t).value();
  sac::rl::ReplayBuffer<3, 1> buffer(65536);
  const sac::rl::Action<1> low = env.action_low(), high = env.action_high();
  sac::rl::Observation<3> obs = env.reset(0);
  std::uint64_t episode = 1;
  for (auto _ : state) {
    if constexpr (Loop) {
      if (!trainer.run(trainer.steps() + steps).has_value()) state.SkipWithError("the loop failed");
    } else {
      for (int k = 0; k < steps; ++k) {
        const sac::rl::Action<1> a = agent.act(obs, sac::rl::ActMode::stochastic);
        if constexpr (Checks) {
          if (sac::rl::non_finite_entry<1>(a, "action")) state.SkipWithError("a NaN action");
        }
        const auto s = env.step(sac::rl::rescale_action<1>(a, low, high));
        if constexpr (Checks) {
          if (sac::rl::unlearnable_step<3>(*s)) state.SkipWithError("a NaN step");
        }
        buffer.add(obs, a, float(s->reward), s->observation, s->terminated);
        obs = s->observation;
        if (s->terminated || s->truncated) obs = env.reset(episode++);
      }
    }
  }
  state.counters["steps/s"] = benchmark::Counter(steps, benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace

// The roofline of the update's dominant shape (256 x 256 layers at batch 256 and 100, 64 x 64 at 100).
BENCHMARK(sac_bench::BM_GemmForwardBackward<256, 256>)->Name("GemmRoofline/h256/b256")->Arg(256);
BENCHMARK(sac_bench::BM_GemmForwardBackward<64, 64>)->Name("GemmRoofline/h64/b100")->Arg(100);
BENCHMARK(BM_Update<3, 1, 256, 256>)->Name("Update/pendulum/h256/b256")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Update<17, 6, 256, 256>)->Name("Update/halfcheetah/h256/b256")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Update<3, 1, 64, 100>)->Name("Update/pendulum/h64/b100")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 256, 2>)->Name("Update/pendulum/h256/b256/threads:2")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Update<17, 6, 256, 256, 2>)->Name("Update/halfcheetah/h256/b256/threads:2")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Update<3, 1, 64, 100, 2>)->Name("Update/pendulum/h64/b100/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
// The same updates with bfloat16 products (SacOptions::products; AVX512-BF16 builds).
constexpr sac::nn::Products bf16 = sac::nn::Products::bfloat16;
BENCHMARK(BM_Update<3, 1, 256, 256, 1, bf16>)->Name("Update/pendulum/h256/b256/bf16")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Update<17, 6, 256, 256, 1, bf16>)->Name("Update/halfcheetah/h256/b256/bf16")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Update<3, 1, 64, 100, 1, bf16>)->Name("Update/pendulum/h64/b100/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 256, 2, bf16>)->Name("Update/pendulum/h256/b256/bf16/threads:2")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Update<17, 6, 256, 256, 2, bf16>)->Name("Update/halfcheetah/h256/b256/bf16/threads:2")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Update<3, 1, 64, 100, 2, bf16>)->Name("Update/pendulum/h64/b100/bf16/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Td3Update<3, 1, 256, 256>)->Name("Td3Update/pendulum/h256/b256")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Td3Update<3, 1, 256, 256, 2>)->Name("Td3Update/pendulum/h256/b256/threads:2")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Td3Update<3, 1, 256, 256, 1, true>)->Name("DdpgUpdate/pendulum/h256/b256")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Td3Update<3, 1, 256, 256, 2, true>)->Name("DdpgUpdate/pendulum/h256/b256/threads:2")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Td3Update<3, 1, 256, 256, 1, false, bf16>)->Name("Td3Update/pendulum/h256/b256/bf16")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Td3Update<3, 1, 256, 256, 1, true, bf16>)->Name("DdpgUpdate/pendulum/h256/b256/bf16")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SingleQUpdate<3, 1, 256, 256>)->Name("SingleQUpdate/pendulum/h256/b256")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SingleQUpdate<3, 1, 256, 256, 2>)->Name("SingleQUpdate/pendulum/h256/b256/threads:2")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_PpoUpdate<3, 1>)->Name("PpoUpdate/pendulum/h64/rollout2048")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PpoSample<3, 1>)->Name("PpoSample/pendulum/h64")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_UpdateSteps<3, 1, 64, 100>)->Name("UpdateSteps/pendulum/h64/b100")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_UpdateSteps<3, 1, 64, 100, 2>)->Name("UpdateSteps/pendulum/h64/b100/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_UpdateSteps<3, 1, 256, 256>)->Name("UpdateSteps/pendulum/h256/b256")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_UpdateSteps<3, 1, 256, 256, 2>)->Name("UpdateSteps/pendulum/h256/b256/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_UpdateSteps<17, 6, 256, 256>)->Name("UpdateSteps/halfcheetah/h256/b256")->Unit(benchmark::kMicrosecond);
// How the cost grows: hidden 64..512 at batch 256, batch 64..1024 at hidden 256 (one thread).
BENCHMARK(BM_Update<3, 1, 64, 256>)->Name("Scaling/h64/b256")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 128, 256>)->Name("Scaling/h128/b256")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 256>)->Name("Scaling/h256/b256")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 512, 256>)->Name("Scaling/h512/b256")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 64>)->Name("Scaling/h256/b64")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 1024>)->Name("Scaling/h256/b1024")->Unit(benchmark::kMicrosecond);
// The same with two threads (SacOptions::threads = 2), in wall time.
BENCHMARK(BM_Update<3, 1, 64, 256, 2>)->Name("Scaling/h64/b256/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Update<3, 1, 128, 256, 2>)->Name("Scaling/h128/b256/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Update<3, 1, 256, 256, 2>)->Name("Scaling/h256/b256/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Update<3, 1, 512, 256, 2>)->Name("Scaling/h512/b256/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Update<3, 1, 256, 64, 2>)->Name("Scaling/h256/b64/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_Update<3, 1, 256, 1024, 2>)->Name("Scaling/h256/b1024/threads:2")->Unit(benchmark::kMicrosecond)->UseRealTime();
// The one-thread rows with bfloat16 products: how the gain grows with the hidden-by-hidden layer's share.
BENCHMARK(BM_Update<3, 1, 64, 256, 1, bf16>)->Name("Scaling/h64/b256/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 128, 256, 1, bf16>)->Name("Scaling/h128/b256/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 256, 1, bf16>)->Name("Scaling/h256/b256/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 512, 256, 1, bf16>)->Name("Scaling/h512/b256/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 64, 1, bf16>)->Name("Scaling/h256/b64/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Update<3, 1, 256, 1024, 1, bf16>)->Name("Scaling/h256/b1024/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Act<sac::rl::ActMode::stochastic>)->Name("Act/stochastic/h256");
BENCHMARK(BM_Act<sac::rl::ActMode::deterministic>)->Name("Act/deterministic/h256");
BENCHMARK(BM_Act<sac::rl::ActMode::stochastic, 17, 6>)->Name("Act/stochastic/halfcheetah/h256");
BENCHMARK(BM_Act<sac::rl::ActMode::deterministic, 17, 6>)->Name("Act/deterministic/halfcheetah/h256");
BENCHMARK(BM_Act<sac::rl::ActMode::stochastic, 3, 1, bf16>)->Name("Act/stochastic/h256/bf16");
BENCHMARK(BM_Act<sac::rl::ActMode::deterministic, 3, 1, bf16>)->Name("Act/deterministic/h256/bf16");
BENCHMARK(BM_Act<sac::rl::ActMode::deterministic, 3, 1, sac::nn::Products::float32, true>)->Name("Act/deterministic/h256/after_change");
BENCHMARK(BM_Act<sac::rl::ActMode::deterministic, 3, 1, bf16, true>)->Name("Act/deterministic/h256/bf16/after_change");
BENCHMARK(sac_bench::BM_Gemv<256, 1>)->Name("GemvRoofline/256x256");
BENCHMARK(sac_bench::BM_Gemv<64, 16>)->Name("GemvRoofline/64x64x16");
BENCHMARK(BM_PairRunner)->Name("PairRunner/fork_join")->UseRealTime();
BENCHMARK(BM_PairRunnerHandOver)->Name("PairRunner/hand_over")->UseRealTime();
BENCHMARK(BM_EnvStep<sac::envs::Pendulum>)->Name("EnvStep/Pendulum");
BENCHMARK(BM_EnvStep<sac::envs::PointReach>)->Name("EnvStep/PointReach");
BENCHMARK(BM_EnvStep<sac::envs::Box2dPendulum>)->Name("EnvStep/Box2dPendulum");
BENCHMARK(BM_EnvStep<sac::envs::Box2dReacher>)->Name("EnvStep/Box2dReacher");
BENCHMARK(BM_LoopSteps<false>)->Name("LoopSteps/pendulum/h64/bare")->Iterations(60)->Repetitions(5)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LoopSteps<false, true>)->Name("LoopSteps/pendulum/h64/bare+checks")->Iterations(60)->Repetitions(5)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LoopSteps<true>)->Name("LoopSteps/pendulum/h64/trainer")->Iterations(60)->Repetitions(5)->Unit(benchmark::kMicrosecond);
BENCHMARK_MAIN();
