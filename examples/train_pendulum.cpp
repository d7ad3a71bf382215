// The tutorial's exercise 1: SAC on Pendulum-v1 with its settings (hidden (256, 256), batch 256,
// lr 3e-4, 5000 random start steps, one update per step). Prints one line per 10 episodes and
// writes metrics.csv (per episode) and eval.csv to --out.
// Usage: train_pendulum [--steps N] [--start-steps N] [--seed N] [--out DIR] [--eval-every N]
#include <Eigen/Core>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>

#include "flags.hpp"

import sac;

int main(int argc, char** argv) {
  sac::rl::TrainOptions train;  // tutorial defaults: 20000 steps, 5000 start steps
  train.eval_interval = 2000;
  std::string out = "runs/pendulum";
  using sac_examples::whole_at_least;
  const sac_examples::Flag flags[] = {
      {"--steps", "N", "a whole number of at least 1", std::to_string(train.total_steps), whole_at_least(train.total_steps, 1LL)},
      {"--start-steps", "N", "a whole number", std::to_string(train.start_steps), whole_at_least(train.start_steps, 0LL)},
      {"--seed", "N", "a whole number", std::to_string(train.seed), whole_at_least(train.seed, std::uint64_t{0})},
      {"--out", "DIR", "a folder's path (made if missing)", out,
       [&](std::string_view v) {
         out = v;
         return !v.empty();
       }},
      {"--eval-every", "N", "a whole number, 0 for at the end only", std::to_string(train.eval_interval),
       whole_at_least(train.eval_interval, 0LL)},
  };
  if (const std::optional<int> code = sac_examples::parse_flags("train_pendulum", argc, argv, flags)) {
    return *code;
  }
  auto agent = sac::rl::Agent<3, 1>::create(sac::rl::SacOptions{}, train.seed);
  if (!agent) {
    std::fprintf(stderr, "train_pendulum: %s\n", agent.error().message().c_str());
    return 1;
  }
  sac::envs::Pendulum env, eval_env;
  std::error_code ec;
  std::filesystem::create_directories(out, ec);  // the throwing overload ended the process on --out /proc/x
  if (ec) {
    std::fprintf(stderr, "train_pendulum: cannot create %s: %s\n", out.c_str(), ec.message().c_str());
    return 1;
  }
  std::ofstream metrics(out + "/metrics.csv"), evals(out + "/eval.csv");
  if (!metrics || !evals) {
    std::fprintf(stderr, "train_pendulum: cannot write in %s\n", out.c_str());
    return 1;
  }
  metrics << "step,return,length\n";
  evals << "step,mean_return,std_return\n";
  int episodes = 0;
  double recent = 0;
  const auto start = std::chrono::steady_clock::now();
  sac::rl::TrainCallbacks callbacks;
  callbacks.on_episode = [&](const sac::rl::EpisodeRecord& e) {
    metrics << e.step << ',' << e.episode_return << ',' << e.length << '\n';
    recent += e.episode_return;
    if (++episodes % 10 == 0) {
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      std::printf("step %6lld  episode %4d  mean return (last 10) %8.1f  alpha %.3f  %.0f steps/s\n", e.step, episodes,
                  recent / 10, double(agent->alpha()), double(e.step) / secs);
      std::fflush(stdout);
      recent = 0;
    }
  };
  callbacks.on_eval = [&](const sac::rl::EvalRecord& e) {
    evals << e.step << ',' << e.mean_return << ',' << e.std_return << '\n';
  };
  const auto result = sac::rl::train(*agent, env, eval_env, train, callbacks);
  if (!result) {
    std::fprintf(stderr, "train_pendulum: %s\n", result.error().message().c_str());
    return 1;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("done: %lld steps, %lld updates in %.1f s; final deterministic return %.1f +- %.1f over %d episodes\n",
              result->steps, result->updates, secs, result->final_eval.mean_return, result->final_eval.std_return,
              train.eval_episodes);
  if (!metrics.flush() || !evals.flush()) {
    std::fprintf(stderr, "train_pendulum: writing %s/metrics.csv or %s/eval.csv failed\n", out.c_str(), out.c_str());
    return 1;
  }
  std::printf("wrote %s/metrics.csv and %s/eval.csv\n", out.c_str(), out.c_str());
  return 0;
}
