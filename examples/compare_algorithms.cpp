// The tutorial's comparison table (section 5) and its exercise 2, measured where they can be here:
// SAC, TD3 and DDPG on Pendulum-v1 (or Box2dReacher) with the same loop (5000 random start
// steps, one update per step, replay 1M), the same networks (hidden (256, 256)), batch 256 and
// learning rates 3e-4, and PPO with CleanRL's settings (hidden (64, 64) tanh, rollouts of 2048,
// 10 epochs of minibatches of 64, lr 3e-4 annealed, normalised observations and rewards) for
// --ppo-steps steps (10x --steps unless given: the tutorial expects SAC to need about 5x fewer), over
// several seeds. Each evaluation (every --eval-every steps, 10 episodes of the deterministic
// policy) is printed as a CSV row; a summary gives, per algorithm, the mean and spread over seeds
// of the final return, the first step whose mean return over the seeds reaches --threshold
// (sample efficiency), the worst seed (stability) and the wall time per run and per step.
// --threads and --products apply to the off-policy agents (PPO's small networks run on one
// thread, in float32).
// Usage: compare_algorithms [--env pendulum|box2d-reacher] [--steps N] [--ppo-steps N] [--start-steps N]
//                           [--seeds N] [--eval-every N] [--threads 1|2] [--threshold R]
//                           [--products float32|bfloat16] [--only sac|td3|ddpg|ppo]
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <initializer_list>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "flags.hpp"

import sac;

namespace {
// An agent that the options cannot make (bfloat16 products where the CPU lacks AVX512-BF16): a
// usage error, exit code 2.
int cannot_create(const sac::Error& e) {
  std::fprintf(stderr, "compare_algorithms: %s\n", e.message().c_str());
  return 2;
}
bool parse_number(const char* text, double& out) {
  char* end = nullptr;
  out = std::strtod(text, &end);
  return end != text && *end == '\0' && std::isfinite(out);
}

struct Curve {
  std::vector<long long> steps;  // evaluation steps, in order
  std::vector<double> returns;   // mean deterministic return at each
  double seconds = 0;            // wall time of the run
};

// One run on a fresh pair of tasks: `train(env, eval_env, on_eval)` is train() or train_ppo()
// with the callbacks of its kind; each evaluation is printed and kept.
template <class Env, class Train>
sac::Expected<Curve> run(const std::string& name, std::uint64_t seed, Train&& train) {
  Env env, eval_env;
  Curve curve;
  auto on_eval = [&](const sac::rl::EvalRecord& e) {
    curve.steps.push_back(e.step);
    curve.returns.push_back(e.mean_return);
    std::printf("%s,%llu,%lld,%.2f,%.2f\n", name.c_str(), static_cast<unsigned long long>(seed), e.step, e.mean_return,
                e.std_return);
    std::fflush(stdout);
  };
  const auto start = std::chrono::steady_clock::now();
  const auto result = train(env, eval_env, on_eval);
  if (!result) return sac::Unexpected<sac::Error>(result.error());
  curve.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return curve;
}
// SAC's, TD3's and DDPG's loop.
template <class Env, class AgentT>
sac::Expected<Curve> run_off_policy(AgentT& agent, const std::string& name, std::uint64_t seed, const sac::rl::TrainOptions& options) {
  return run<Env>(name, seed, [&](Env& env, Env& eval_env, const auto& on_eval) {
    sac::rl::TrainCallbacks callbacks;
    callbacks.on_eval = on_eval;
    return sac::rl::train(agent, env, eval_env, options, callbacks);
  });
}
// PPO's loop, on the same tasks and evaluation points.
template <class Env, class AgentT>
sac::Expected<Curve> run_ppo(AgentT& agent, std::uint64_t seed, const sac::rl::PpoTrainOptions& options) {
  return run<Env>("ppo", seed, [&](Env& env, Env& eval_env, const auto& on_eval) {
    sac::rl::PpoCallbacks<Env::observation_size, Env::action_size> callbacks;
    callbacks.on_eval = on_eval;
    return sac::rl::train_ppo(agent, env, eval_env, options, callbacks);
  });
}

struct Settings {
  sac::rl::TrainOptions train;  // the tutorial's loop: 5000 start steps, one update per step
  long long ppo_steps = 0;      // PPO's environment steps
  long long seeds = 3;
  int threads = 1;
  sac::nn::Products products = sac::nn::Products::float32;  // the off-policy agents' hidden-by-hidden products
  double threshold = -200;  // the tutorial's exercise 1 on Pendulum: "about -200 within 20K steps"
  std::string only;         // one algorithm, or all four
};

// Every algorithm's runs on Env, then the summary table.
template <class Env>
int compare(Settings c) {
  constexpr int S = Env::observation_size, A = Env::action_size;
  std::printf("algorithm,seed,step,mean_return,std_return\n");
  std::map<std::string, std::vector<Curve>> curves;
  const std::vector<std::string> names = {"sac", "td3", "ddpg", "ppo"};
  for (const std::string& name : names) {
    if (!c.only.empty() && name != c.only) continue;
    for (long long k = 0; k < c.seeds; ++k) {
      const std::uint64_t seed = std::uint64_t(k);
      c.train.seed = seed;
      sac::Expected<Curve> curve = sac::fail(sac::ErrorCode::invalid_options, "no run");
      if (name == "sac") {
        sac::rl::SacOptions o;  // the tutorial's
        o.threads = c.threads;
        o.products = c.products;
        auto agent = sac::rl::Agent<S, A>::create(o, seed);
        if (!agent) return cannot_create(agent.error());
        curve = run_off_policy<Env>(*agent, name, seed, c.train);
      } else if (name == "ppo") {
        auto agent = sac::rl::PpoAgent<S, A>::create(sac::rl::PpoOptions{}, seed);  // CleanRL's
        if (!agent) return cannot_create(agent.error());
        sac::rl::PpoTrainOptions t;
        t.total_steps = c.ppo_steps;
        t.eval_interval = c.train.eval_interval;
        t.eval_episodes = c.train.eval_episodes;
        t.seed = seed;
        curve = run_ppo<Env>(*agent, seed, t);
      } else {
        sac::rl::Td3Options o = name == "td3" ? sac::rl::Td3Options{} : sac::rl::ddpg_options();
        o.threads = c.threads;
        o.products = c.products;
        auto agent = sac::rl::Td3Agent<S, A>::create(o, seed);
        if (!agent) return cannot_create(agent.error());
        curve = run_off_policy<Env>(*agent, name, seed, c.train);
      }
      if (!curve) {
        std::fprintf(stderr, "compare_algorithms: %s seed %lld: %s\n", name.c_str(), k, curve.error().message().c_str());
        return 1;
      }
      curves[name].push_back(*curve);
    }
  }

  std::printf("\n%-5s %8s %22s %14s %24s %12s %12s\n", "algo", "steps", "final return mean+-std", "worst seed",
              "first step mean >= thr", "wall/run s", "us/step");
  for (const std::string& name : names) {
    const auto it = curves.find(name);
    if (it == curves.end()) continue;
    const std::vector<Curve>& runs = it->second;
    double sum = 0, sum_sq = 0, worst = INFINITY, wall = 0;
    for (const Curve& r : runs) {
      const double ret = r.returns.back();
      sum += ret;
      sum_sq += ret * ret;
      worst = std::min(worst, ret);
      wall += r.seconds;
    }
    const double n = double(runs.size());
    const double mean = sum / n, sd = std::sqrt(std::max(0.0, sum_sq / n - mean * mean));
    long long first = -1;  // the first evaluation step where the mean over seeds reaches the threshold
    for (std::size_t e = 0; e < runs.front().steps.size() && first < 0; ++e) {
      double m = 0;
      for (const Curve& r : runs) m += r.returns[e] / n;
      if (m >= c.threshold) first = runs.front().steps[e];
    }
    const long long steps = runs.front().steps.back();
    std::printf("%-5s %8lld %14.1f +- %5.1f %14.1f %24s %12.1f %12.1f\n", name.c_str(), steps, mean, sd, worst,
                first < 0 ? "not reached" : std::to_string(first).c_str(), wall / n, 1e6 * wall / n / double(steps));
  }
  return 0;
}
}  // namespace

int main(int argc, char** argv) {
  Settings c;
  long long steps = 20000, ppo_steps = 0, start_steps = 5000, eval_every = 2000;
  std::string env = "pendulum";
  bool threshold_given = false;
  constexpr double reacher_threshold = -10;  // 50 steps of -distance - |a|^2
  using sac_examples::whole_at_least;
  // Sets `out` to the word when it is one of `names`.
  const auto one_of = [](std::string& out, std::initializer_list<std::string_view> names) {
    return [&out, names = std::vector<std::string_view>(names)](std::string_view v) {
      if (std::find(names.begin(), names.end(), v) == names.end()) return false;
      out = v;
      return true;
    };
  };
  const sac_examples::Flag flags[] = {
      {"--env", "pendulum|box2d-reacher", "pendulum or box2d-reacher", env, one_of(env, {"pendulum", "box2d-reacher"})},
      {"--steps", "N", "a whole number of at least 1", std::to_string(steps), whole_at_least(steps, 1LL)},
      {"--ppo-steps", "N", "a whole number of at least 1", "10x --steps", whole_at_least(ppo_steps, 1LL)},
      {"--start-steps", "N", "a whole number", std::to_string(start_steps), whole_at_least(start_steps, 0LL)},
      {"--seeds", "N", "a whole number of at least 1", std::to_string(c.seeds), whole_at_least(c.seeds, 1LL)},
      {"--eval-every", "N", "a whole number of at least 1", std::to_string(eval_every), whole_at_least(eval_every, 1LL)},
      {"--threads", "1|2", "1 or 2", std::to_string(c.threads),
       [&](std::string_view v) {
         int t = 0;
         if (!sac_examples::parse_whole(v, t) || t < 1 || t > 2) return false;
         c.threads = t;
         return true;
       }},
      {"--threshold", "R", "a finite number",
       sac_examples::shortest(c.threshold) + "; " + sac_examples::shortest(reacher_threshold) + " on box2d-reacher",
       [&](std::string_view v) {
         double r = 0;
         if (!parse_number(std::string(v).c_str(), r)) return false;
         c.threshold = r;
         threshold_given = true;
         return true;
       }},
      {"--products", "float32|bfloat16", "float32 or bfloat16", std::string(sac::nn::products_name(c.products)),
       [&](std::string_view v) {
         const std::optional<sac::nn::Products> p = sac::nn::parse_products(v);
         if (p) c.products = *p;
         return p.has_value();
       }},
      {"--only", "sac|td3|ddpg|ppo", "sac, td3, ddpg or ppo", "all four", one_of(c.only, {"sac", "td3", "ddpg", "ppo"})},
  };
  if (const std::optional<int> code = sac_examples::parse_flags("compare_algorithms", argc, argv, flags)) {
    return *code;
  }
  c.train.total_steps = steps;
  c.train.start_steps = start_steps;
  c.train.eval_interval = eval_every;
  constexpr long long most = std::numeric_limits<long long>::max();
  c.ppo_steps = ppo_steps > 0 ? ppo_steps : (steps > most / 10 ? most : 10 * steps);  // 10 * steps overflowed for --steps > 9.2e17
  if (env == "box2d-reacher") {
    if (!threshold_given) c.threshold = reacher_threshold;
    return compare<sac::envs::Box2dReacher>(c);
  }
  return compare<sac::envs::Pendulum>(c);
}
