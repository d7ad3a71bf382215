// `sac train`, `sac eval` and `sac ablate`: the templated runs behind the command line.
#include <Eigen/Core>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "config.hpp"

import sac;

namespace sac_cli {
namespace {
namespace fs = std::filesystem;

std::string g17(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", x);
  return buf;
}

// Live progress: a rewritten line on a terminal, plain periodic lines otherwise, nothing if quiet.
class Progress {
 public:
  Progress(long long total, bool quiet) : total_(total), quiet_(quiet), tty_(::isatty(STDOUT_FILENO) != 0) {}
  void episode(long long step, double ret) {
    last_ = ret;
    recent_[n_++ % 10] = ret;
    show(step, false);
  }
  void update(const sac::rl::UpdateStats& s) {
    alpha_ = s.alpha;
    entropy_ = s.entropy;
  }
  void show(long long step, bool force) {
    if (quiet_) return;
    const auto now = std::chrono::steady_clock::now();
    const double since = std::chrono::duration<double>(now - shown_).count();
    if (!force && ((tty_ && since < 0.25) || (!tty_ && step < next_plain_))) return;
    shown_ = now;
    next_plain_ = (step / 1000 + 1) * 1000;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = double(step - first_step_) / std::max(elapsed, 1e-9);
    const double mean = n_ == 0 ? 0.0 : [&] {
      double s = 0;
      const int k = int(std::min<long long>(n_, 10));
      for (int i = 0; i < k; ++i) s += recent_[i];
      return s / k;
    }();
    const double eta = rate > 0 ? double(total_ - step) / rate : 0.0;
    std::printf("%sstep %lld/%lld  %.0f steps/s  return last %.1f mean(10) %.1f  alpha %.3f  entropy %.2f  ETA %.0fs%s",
                tty_ ? "\r\033[K" : "", step, total_, rate, last_, mean, alpha_, entropy_, eta, tty_ ? "" : "\n");
    std::fflush(stdout);
  }
  void done() {
    if (!quiet_ && tty_) std::printf("\n");
  }
  void set_first_step(long long s) { first_step_ = s; }

 private:
  long long total_;
  bool quiet_, tty_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(), shown_{};
  long long next_plain_ = 0, first_step_ = 0, n_ = 0;
  double recent_[10] = {};
  double last_ = 0, alpha_ = 0, entropy_ = 0;
};

template <class Env, class H>
int train_on(const RunConfig& c) {
  constexpr int S = Env::observation_size, A = Env::action_size;
  using Agent = sac::rl::Agent<S, A, H>;
  auto agent = Agent::create(c.sac, c.train.seed);
  if (!agent) {
    std::fprintf(stderr, "sac train: %s\n", agent.error().message().c_str());
    return 2;
  }
  Env env, eval_env;
  sac::rl::Trainer<Env, S, A, H> trainer(*agent, env, eval_env, c.train);
  const fs::path out = c.out;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) {
    std::fprintf(stderr, "sac train: cannot create %s: %s\n", out.c_str(), ec.message().c_str());
    return 1;
  }
  const bool resuming = !c.resume.empty();
  if (resuming) {
    if (auto r = sac::rl::load_checkpoint(c.resume, trainer); !r) {
      std::fprintf(stderr, "sac train: cannot resume from %s: %s\n", c.resume.c_str(), r.error().message().c_str());
      return 1;
    }
  }
  const auto mode = resuming ? std::ios::app : std::ios::trunc;
  std::ofstream metrics(out / "metrics.csv", mode), evals(out / "eval.csv", mode);
  if (!metrics || !evals) {
    std::fprintf(stderr, "sac train: cannot write in %s\n", out.c_str());
    return 1;
  }
  if (!resuming) {
    metrics << "kind,step,return,length,critic_loss,actor_loss,alpha,entropy,mean_q\n";
    evals << "step,mean_return,std_return,success_rate\n";
  }
  std::ofstream(out / "options.ini") << config_text(c);

  Progress progress(c.train.total_steps, c.quiet);
  progress.set_first_step(trainer.steps());
  sac::rl::TrainCallbacks cb;
  cb.on_episode = [&](const sac::rl::EpisodeRecord& e) {
    metrics << "episode," << e.step << ',' << g17(e.episode_return) << ',' << e.length << ",,,,,\n";
    progress.episode(e.step, e.episode_return);
  };
  cb.on_update = [&](long long step, const sac::rl::UpdateStats& s) {
    metrics << "update," << step << ",,," << g17(s.critic_loss) << ',' << g17(s.actor_loss) << ',' << g17(s.alpha) << ','
            << g17(s.entropy) << ',' << g17(s.mean_q) << '\n';
    progress.update(s);
  };
  cb.on_eval = [&](const sac::rl::EvalRecord& e) {
    evals << e.step << ',' << g17(e.mean_return) << ',' << g17(e.std_return) << ',' << g17(e.success_rate) << '\n';
  };
  const auto start = std::chrono::steady_clock::now();
  const fs::path checkpoint = out / "checkpoint.safetensors";
  while (trainer.steps() < c.train.total_steps) {
    const long long until = c.checkpoint_every > 0 ? std::min(c.train.total_steps, trainer.steps() + c.checkpoint_every)
                                                   : c.train.total_steps;
    if (auto r = trainer.run(until, cb); !r) {
      progress.done();
      std::fprintf(stderr, "sac train: %s\n", r.error().message().c_str());
      return 1;
    }
    if (auto r = sac::rl::save_checkpoint(checkpoint, trainer, c.save_buffer, {{"env", c.env}}); !r) {
      std::fprintf(stderr, "sac train: %s\n", r.error().message().c_str());
      return 1;
    }
    metrics.flush();
  }
  progress.show(trainer.steps(), true);
  progress.done();
  auto final_eval = trainer.evaluate_now();
  if (!final_eval) {
    std::fprintf(stderr, "sac train: evaluation failed: %s\n", final_eval.error().message().c_str());
    return 1;
  }
  cb.on_eval(*final_eval);
  evals.flush();
  metrics.flush();
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!c.quiet) {
    std::printf("%s: %lld steps, %lld updates in %.1f s; final deterministic return %.1f +- %.1f over %d episodes",
                c.env.c_str(), trainer.steps(), trainer.updates(), secs, final_eval->mean_return, final_eval->std_return,
                c.train.eval_episodes);
    if (c.env == "point-reach") std::printf(", %.0f%% reached the target", 100 * final_eval->success_rate);
    std::printf("\nwrote %s/{metrics.csv,eval.csv,options.ini,checkpoint.safetensors}\n", out.c_str());
  }
  if (c.plot) (void)run_plot({c.out}, (out / "learning_curve").string(), 10, c.env);
  return 0;
}

template <class H>
int train_hidden(const RunConfig& c) {
  if (c.env == "pendulum") return train_on<sac::envs::Pendulum, H>(c);
  if (c.env == "point-reach") return train_on<sac::envs::PointReach, H>(c);
  if (c.env == "box2d-pendulum") return train_on<sac::envs::Box2dPendulum, H>(c);
  if (c.env == "box2d-reacher") return train_on<sac::envs::Box2dReacher, H>(c);
  std::fprintf(stderr, "sac: unknown environment '%s' (sac list-envs shows the names)\n", c.env.c_str());
  return 2;
}

template <class Env, class H>
int eval_on(const std::string& path, int episodes, std::uint64_t seed, bool quiet) {
  constexpr int S = Env::observation_size, A = Env::action_size;
  auto agent = sac::rl::Agent<S, A, H>::create({}, 0).value();
  if (auto r = sac::rl::load_agent(path, agent); !r) {
    std::fprintf(stderr, "sac eval: %s\n", r.error().message().c_str());
    return 1;
  }
  Env env;
  sac::Rng seeds(seed, 3);
  auto e = sac::rl::evaluate(agent, env, episodes, seeds);
  if (!e) {
    std::fprintf(stderr, "sac eval: %s\n", e.error().message().c_str());
    return 1;
  }
  if (!quiet) std::printf("mean return %.2f +- %.2f over %d episodes (success rate %.2f)\n", e->mean_return, e->std_return, episodes, e->success_rate);
  return 0;
}

template <class H>
int eval_hidden(const std::string& env, const std::string& path, int episodes, std::uint64_t seed, bool quiet) {
  if (env == "pendulum") return eval_on<sac::envs::Pendulum, H>(path, episodes, seed, quiet);
  if (env == "point-reach") return eval_on<sac::envs::PointReach, H>(path, episodes, seed, quiet);
  if (env == "box2d-pendulum") return eval_on<sac::envs::Box2dPendulum, H>(path, episodes, seed, quiet);
  if (env == "box2d-reacher") return eval_on<sac::envs::Box2dReacher, H>(path, episodes, seed, quiet);
  std::fprintf(stderr, "sac eval: the checkpoint names an unknown environment '%s'\n", env.c_str());
  return 1;
}
}  // namespace

int run_train(const RunConfig& c) {
  if (c.hidden == 256) return train_hidden<sac::nn::Hidden<256, 256>>(c);
  return train_hidden<sac::nn::Hidden<64, 64>>(c);
}

int run_eval(const std::string& checkpoint, int episodes, std::uint64_t seed, bool quiet) {
  auto file = sac::TensorFile::read(checkpoint);
  if (!file) {
    std::fprintf(stderr, "sac eval: %s\n", file.error().message().c_str());
    return 1;
  }
  const std::string* env = file->metadata("env");
  const std::string* hidden = file->metadata("hidden");
  if (env == nullptr || hidden == nullptr) {
    std::fprintf(stderr, "sac eval: %s was not written by `sac train` (no env in its metadata)\n", checkpoint.c_str());
    return 1;
  }
  if (*hidden == "256,256") return eval_hidden<sac::nn::Hidden<256, 256>>(*env, checkpoint, episodes, seed, quiet);
  if (*hidden == "64,64") return eval_hidden<sac::nn::Hidden<64, 64>>(*env, checkpoint, episodes, seed, quiet);
  std::fprintf(stderr, "sac eval: hidden sizes (%s) are not built into this command\n", hidden->c_str());
  return 1;
}

std::string config_text(const RunConfig& c) {
  std::ostringstream o;
  const auto& s = c.sac;
  const auto& t = c.train;
  o << "# sac train options (read back with --config)\n"
    << "env = " << c.env << "\nhidden = " << c.hidden << "\nsteps = " << t.total_steps << "\nseed = " << t.seed
    << "\nstart-steps = " << t.start_steps << "\nupdates-per-step = " << t.updates_per_step << "\nbuffer-size = " << t.buffer_capacity
    << "\neval-every = " << t.eval_interval << "\neval-episodes = " << t.eval_episodes << "\nbatch-size = " << s.batch_size
    << "\nactor-lr = " << g17(s.actor_lr) << "\ncritic-lr = " << g17(s.critic_lr) << "\nalpha-lr = " << g17(s.alpha_lr)
    << "\ngamma = " << g17(s.gamma) << "\ntau = " << g17(s.tau)
    << "\nthreads = " << s.threads << "\nalpha-mode = " << (s.alpha_mode == sac::rl::AlphaMode::automatic ? "auto" : "fixed") << "\nalpha = " << g17(s.alpha)
    << "\ninitial-log-alpha = " << g17(s.initial_log_alpha) << "\n";
  if (s.target_entropy) o << "target-entropy = " << g17(*s.target_entropy) << "\n";
  o << "twin-critics = " << (s.twin_critics ? "true" : "false") << "\nlog-std-min = " << g17(s.policy.log_std_min)
    << "\nlog-std-max = " << g17(s.policy.log_std_max)
    << "\nlog-prob = " << (s.policy.log_prob == sac::rl::LogProbForm::tutorial ? "tutorial" : "exact") << "\n";
  return o.str();
}

int run_ablate(const RunConfig& base, int seeds, int jobs) {
  struct Mode {
    std::string name;
    RunConfig config;
  };
  std::vector<Mode> modes;
  auto add = [&](const std::string& name, auto change) {
    RunConfig c = base;
    change(c.sac);
    modes.push_back({name, c});
  };
  add("auto-alpha", [](sac::rl::SacOptions&) {});
  add("fixed-alpha-0.2", [](sac::rl::SacOptions& o) {
    o.alpha_mode = sac::rl::AlphaMode::fixed;
    o.alpha = 0.2;
  });
  add("no-entropy", [](sac::rl::SacOptions& o) {
    o.alpha_mode = sac::rl::AlphaMode::fixed;
    o.alpha = 0.0;
  });
  add("single-q", [](sac::rl::SacOptions& o) { o.twin_critics = false; });
  struct Job {
    std::size_t mode;
    int seed;
    RunConfig config;
  };
  std::vector<Job> queue;
  for (std::size_t m = 0; m < modes.size(); ++m) {
    for (int k = 0; k < seeds; ++k) {
      RunConfig c = modes[m].config;
      c.train.seed = std::uint64_t(k);
      c.out = (fs::path(base.out) / (modes[m].name + "-seed" + std::to_string(k))).string();
      c.quiet = true;
      c.plot = false;
      queue.push_back({m, k, c});
    }
  }
  // Runs at once with two threads each that outnumber the cores wait for each other's cores: two
  // runs of --threads 2 on two cores took 8.6 s, two of --threads 1 6.6 s (docs/benchmarks.md).
  const int runs_at_once = std::min(std::max(1, jobs), int(queue.size()));
  cpu_set_t allowed;  // the CPUs this process may run on (taskset, cgroups), else the machine's
  const unsigned cpus = sched_getaffinity(0, sizeof allowed, &allowed) == 0 ? unsigned(CPU_COUNT(&allowed)) : std::thread::hardware_concurrency();
  if (base.sac.threads > 1 && cpus > 0 && unsigned(runs_at_once * base.sac.threads) > cpus) {
    std::fprintf(stderr, "sac ablate: %d runs at once x %d threads outnumber the CPUs this process may use (%u); --threads 1 is faster here\n",
                 runs_at_once, base.sac.threads, cpus);
  }
  std::atomic<std::size_t> next{0};
  std::atomic<int> failures{0};
  std::mutex print;
  auto worker = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < queue.size();) {
      const auto t0 = std::chrono::steady_clock::now();
      const int rc = run_train(queue[i].config);
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::lock_guard<std::mutex> lock(print);
      if (rc != 0) ++failures;
      if (!base.quiet) std::printf("%-16s seed %d: %s (%.1f s)\n", modes[queue[i].mode].name.c_str(), queue[i].seed, rc == 0 ? "done" : "FAILED", secs);
      std::fflush(stdout);
    }
  };
  std::vector<std::thread> pool;
  for (int j = 0; j < std::max(1, jobs); ++j) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (failures > 0) return 1;

  // The table: mean and spread of the final deterministic evaluation, per mode.
  std::ofstream csv(fs::path(base.out) / "ablation.csv");
  csv << "mode,seed,final_return\n";
  if (!base.quiet) std::printf("\n%-16s %10s %10s  (final deterministic return over %d seeds, %lld steps, %s)\n", "mode", "mean", "std", seeds,
                               base.train.total_steps, base.env.c_str());
  std::vector<std::string> dirs;
  for (std::size_t m = 0; m < modes.size(); ++m) {
    std::vector<double> finals;
    for (int k = 0; k < seeds; ++k) {
      const fs::path dir = fs::path(base.out) / (modes[m].name + "-seed" + std::to_string(k));
      dirs.push_back(dir.string());
      std::ifstream in(dir / "eval.csv");
      std::string line, last;
      while (std::getline(in, line)) last = line;
      const double r = std::stod(last.substr(last.find(',') + 1));
      finals.push_back(r);
      csv << modes[m].name << ',' << k << ',' << g17(r) << '\n';
    }
    double mean = 0, sq = 0;
    for (double r : finals) mean += r / double(finals.size());
    for (double r : finals) sq += (r - mean) * (r - mean) / double(finals.size());
    if (!base.quiet) std::printf("%-16s %10.1f %10.1f\n", modes[m].name.c_str(), mean, std::sqrt(sq));
  }
  csv.flush();
  if (base.plot) return run_plot(dirs, (fs::path(base.out) / "ablation").string(), 10, "SAC ablation on " + base.env);
  return 0;
}

}  // namespace sac_cli
