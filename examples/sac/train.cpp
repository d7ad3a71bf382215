// `sac train`, `sac eval` and `sac ablate`: the dispatch to the sized runs (runs.hpp), the options
// file, and the ablation.
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "../shell_word.hpp"
#include "../shortest.hpp"
#include "../whole_number.hpp"
#include "config.hpp"
#include "folder_lock.hpp"
#include "runs.hpp"

import sac;

namespace sac_cli {
namespace fs = std::filesystem;

unsigned usable_cpus() {
  cpu_set_t allowed;
  if (sched_getaffinity(0, sizeof allowed, &allowed) == 0) return unsigned(CPU_COUNT(&allowed));
  return std::thread::hardware_concurrency();
}

// Those of `names` that `dir` already holds, as "metrics.csv, checkpoint.safetensors" (empty if none).
std::string files_in(const fs::path& dir, std::initializer_list<const char*> names) {
  std::string found;
  for (const char* name : names) {
    std::error_code ec;
    if (fs::exists(fs::symlink_status(dir / name, ec))) found += (found.empty() ? "" : ", ") + std::string(name);
  }
  return found;
}

// The files of a run that `dir` already holds (empty if none).
std::string run_files_in(const fs::path& dir) { return files_in(dir, {"metrics.csv", "eval.csv", "checkpoint.safetensors"}); }

// Whether a new run may write in c.out: a fresh folder, a run resumed in its checkpoint's folder
// (which appends to its logs), or --overwrite. Otherwise says so: a second `sac train` into the
// same folder replaced the first run's checkpoint and logs without a word, and so did a resume
// into another run's folder (--out left at its default, say), appending to that run's logs.
bool may_write_run(const RunConfig& c, const fs::path& dir, const char* who) {
  if (c.overwrite || resumes_in_place(c, dir)) return true;
  const std::string found = run_files_in(dir);
  if (found.empty()) return true;
  if (!c.resume.empty()) {
    std::fprintf(stderr,
                 "%s: %s holds another run (%s), not the one of %s: resume in the checkpoint's folder (--out %s), "
                 "choose another --out, or pass --overwrite\n",
                 who, dir.c_str(), found.c_str(), c.resume.c_str(), sac_examples::shell_word(checkpoint_folder(c.resume)).c_str());
    return false;
  }
  std::fprintf(stderr, "%s: %s already holds a run (%s): resume it (--resume), choose another --out, or pass --overwrite\n", who,
               dir.c_str(), found.c_str());
  return false;
}

int run_train(const RunConfig& c) {
  // Held before the folder is looked at, and until the run ends: a second run there is refused.
  std::string error;
  const FolderLock lock(c.out, error);
  if (!error.empty()) {
    std::fprintf(stderr, "sac train: %s\n", error.c_str());
    return 1;
  }
  if (lock.outcome() == FolderLock::Outcome::in_use) {
    std::fprintf(stderr, "sac train: %s is in use by another sac train or sac ablate run (two would write the same files)\n",
                 c.out.c_str());
    return 2;
  }
  if (!may_write_run(c, c.out, "sac train")) return 2;
  (void)remove_stale_temporaries(c.out);
  return c.hidden == 256 ? train_h256(c) : train_h64(c);
}

int run_eval(const std::string& checkpoint, int episodes, std::uint64_t seed, bool quiet, const std::string& products,
             const std::string& env_given) {
  auto file = sac::TensorFile::read(checkpoint);
  if (!file) {
    std::fprintf(stderr, "sac eval: %s%s\n", file.error().message().c_str(), run_folder_hint(checkpoint).c_str());
    return 1;
  }
  // The task: --env, else the one `sac train` recorded. A checkpoint the library saved names none
  // (it was refused as "not written by sac train"); one trained on Pendulum may be evaluated on
  // box2d-pendulum, a task of the same sizes.
  const std::string* trained_on = file->metadata("env");
  if (env_given.empty() && trained_on == nullptr) {
    std::fprintf(stderr, "sac eval: %s names no task (it was not written by `sac train`): give --env (sac list-envs)\n",
                 checkpoint.c_str());
    return 2;
  }
  const std::string* env = env_given.empty() ? trained_on : &env_given;
  // A task of other sizes than the checkpoint's policy is a bad --env: said with the tasks of the
  // policy's sizes (sizes that do not read are left to load_agent's checks).
  int state_size = 0, action_size = 0;
  const std::optional<std::pair<int, int>> env_sizes = runs::task_sizes(*env);
  if (const std::string *fs = file->metadata("state_size"), *fa = file->metadata("action_size");
      env_sizes && fs != nullptr && fa != nullptr && sac_examples::parse_whole(*fs, state_size) &&
      sac_examples::parse_whole(*fa, action_size) && *env_sizes != std::pair<int, int>(state_size, action_size)) {
    std::string fits;
    for (const TaskInfo& t : tasks()) {
      if (runs::task_sizes(t.name) == std::pair<int, int>(state_size, action_size)) fits += (fits.empty() ? "" : ", ") + t.name;
    }
    std::fprintf(stderr, "sac eval: %s has observation size %d and action size %d, the policy in %s %d and %d (%s)\n",
                 env->c_str(), env_sizes->first, env_sizes->second, checkpoint.c_str(), state_size, action_size,
                 fits.empty() ? "no task here has those sizes" : ("tasks of those sizes: " + fits).c_str());
    return 2;
  }
  const std::string* hidden = file->metadata("hidden");
  if (hidden == nullptr) {
    std::fprintf(stderr, "sac eval: %s has no hidden sizes in its metadata (not a sac checkpoint)\n", checkpoint.c_str());
    return 1;
  }
  // The agent is made with the options it was trained with: with the defaults, a --single-q
  // checkpoint was refused ("1 critic(s), this agent 2"), and a bfloat16 policy acted in float32.
  sac::Expected<sac::rl::SacOptions> saved = sac::rl::saved_options<sac::rl::SacOptions>(*file);
  if (!saved) {
    std::fprintf(stderr, "sac eval: %s: %s\n", checkpoint.c_str(), saved.error().message().c_str());
    return 1;
  }
  EvalConfig e{*env, episodes, seed, quiet, *saved};
  // --products, when given, over the checkpoint's (CLI11 let through only the two names).
  if (!products.empty()) e.options.products = sac::nn::parse_products(products).value_or(e.options.products);
  if (*hidden == "256,256") return eval_h256(e, *file);
  if (*hidden == "64,64") return eval_h64(e, *file);
  std::fprintf(stderr, "sac eval: hidden sizes (%s) are not built into this command\n", sac::printable(*hidden).c_str());
  return 1;
}

std::string config_text(const RunConfig& c) {
  // Each double as the shortest text that reads back to its bits: with ten digits, --config of
  // the run's options.ini resumed with a gamma of 0.99123456789012 as 0.9912345679, another option.
  using sac_examples::shortest;
  std::ostringstream o;
  const auto& s = c.sac;
  const auto& t = c.train;
  o << "# sac train options (read back with --config)\n"
    << "env = " << c.env << "\nhidden = " << c.hidden << "\nsteps = " << t.total_steps << "\nseed = " << t.seed
    << "\nstart-steps = " << t.start_steps << "\nupdates-per-step = " << t.updates_per_step << "\nbuffer-size = " << t.buffer_capacity
    << "\neval-every = " << t.eval_interval << "\neval-episodes = " << t.eval_episodes << "\nlog-every = " << t.log_interval
    << "\ncheckpoint-every = " << c.checkpoint_every << (c.save_buffer ? "" : "\nno-buffer = true") << "\nbatch-size = " << s.batch_size
    << "\nactor-lr = " << shortest(s.actor_lr) << "\ncritic-lr = " << shortest(s.critic_lr) << "\nalpha-lr = " << shortest(s.alpha_lr)
    << "\ngamma = " << shortest(s.gamma) << "\ntau = " << shortest(s.tau)
    << "\nthreads = " << s.threads << "\nalpha-mode = " << (s.alpha_mode == sac::rl::AlphaMode::automatic ? "auto" : "fixed") << "\nalpha = " << shortest(s.alpha)
    << "\ninitial-log-alpha = " << shortest(s.initial_log_alpha) << "\n";
  if (s.target_entropy) o << "target-entropy = " << shortest(*s.target_entropy) << "\n";
  o << "twin-critics = " << (s.twin_critics ? "true" : "false") << "\nlog-std-min = " << shortest(s.policy.log_std_min)
    << "\nlog-std-max = " << shortest(s.policy.log_std_max)
    << "\nlog-prob = " << (s.policy.log_prob == sac::rl::LogProbForm::tutorial ? "tutorial" : "exact")
    << "\nproducts = " << sac::nn::products_name(s.products) << "\n";
  return o.str();
}

// For `sac ablate --resume`: run `c` goes on from the checkpoint in its folder (kept as it is when
// finished), or starts anew when the folder holds none (the run saved nothing). False, said, for a
// checkpoint of another task or of other options than the ablation's: the table would mix runs.
bool resume_in_folder(RunConfig& c) {
  const fs::path checkpoint = fs::path(c.out) / "checkpoint.safetensors";
  std::error_code ec;
  if (!fs::exists(checkpoint, ec)) {
    c.overwrite = true;
    return true;
  }
  sac::Expected<sac::TensorFile> file = sac::TensorFile::read(checkpoint.string());
  if (!file) {
    std::fprintf(stderr, "sac ablate: cannot resume from %s: %s\n", checkpoint.c_str(), file.error().message().c_str());
    return false;
  }
  if (const std::string* env = file->metadata("env"); env == nullptr || *env != c.env) {
    std::fprintf(stderr, "sac ablate: %s was not trained on --env %s\n", checkpoint.c_str(), c.env.c_str());
    return false;
  }
  const sac::Expected<sac::rl::SacOptions> saved = sac::rl::saved_options<sac::rl::SacOptions>(*file);
  if (!saved) {
    std::fprintf(stderr, "sac ablate: cannot resume from %s: %s\n", checkpoint.c_str(), saved.error().message().c_str());
    return false;
  }
  if (const std::string changed = changed_flags(*saved, c.sac); !changed.empty()) {
    std::fprintf(stderr, "sac ablate: %s was trained with other options than this ablation's: %s (give the ablation's own, or --overwrite)\n",
                 checkpoint.c_str(), changed.c_str());
    return false;
  }
  c.resume = checkpoint.string();
  c.keep_finished = true;
  return true;
}

int run_ablate(const RunConfig& base, int seeds, int jobs, bool resume) {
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
  // The table and figure of an earlier ablation in --out are not replaced without --overwrite
  // either: with its run folders gone (moved, or removed to save space), they were, unsaid.
  if (!base.overwrite && !resume) {
    const std::string found = files_in(base.out, {"ablation.csv", "ablation.dat", "ablation.svg", "ablation.png"});
    if (!found.empty()) {
      std::fprintf(stderr, "sac ablate: %s already holds an ablation (%s): choose another --out, or pass --overwrite\n",
                   base.out.c_str(), found.c_str());
      return 2;
    }
  }
  std::vector<Job> queue;
  for (std::size_t m = 0; m < modes.size(); ++m) {
    for (int k = 0; k < seeds; ++k) {
      RunConfig c = modes[m].config;
      c.train.seed = std::uint64_t(k);
      c.out = (fs::path(base.out) / (modes[m].name + "-seed" + std::to_string(k))).string();
      c.quiet = true;
      c.plot = false;
      // Every folder is checked before the first run starts, so none is half replaced.
      if (FolderLock::in_use(c.out)) {
        std::fprintf(stderr, "sac ablate: %s is in use by another sac train or sac ablate run\n", c.out.c_str());
        return 2;
      }
      if (resume && !resume_in_folder(c)) return 2;
      if (!may_write_run(c, c.out, "sac ablate")) return 2;
      queue.push_back({m, k, c});
    }
  }
  // Runs at once with two threads each that outnumber the cores wait for each other's cores: two
  // runs of --threads 2 on two cores took 5.7 s, two of --threads 1 5.5 s (docs/benchmarks.md,
  // fifteenth session; 8.6 and 6.6 s before the runner yielded its core while waiting).
  const int runs_at_once = std::min(std::max(1, jobs), int(queue.size()));
  const unsigned cpus = usable_cpus();
  if (base.sac.threads > 1 && cpus > 0 && unsigned(runs_at_once * base.sac.threads) > cpus) {
    std::fprintf(stderr, "sac ablate: %d runs at once x %d threads outnumber the CPUs this process may use (%u); --threads 1 is faster here\n",
                 runs_at_once, base.sac.threads, cpus);
  }
  std::atomic<std::size_t> next{0};
  std::atomic<int> failures{0};
  std::mutex print;
  auto worker = [&] {
    // After an interrupt no run starts; those under way save their checkpoints and stop.
    for (std::size_t i; stop_signal() == 0 && (i = next.fetch_add(1)) < queue.size();) {
      const auto t0 = std::chrono::steady_clock::now();
      const int rc = run_train(queue[i].config);
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::lock_guard<std::mutex> lock(print);
      const bool interrupted = stop_signal() != 0 && rc == exit_code_for(stop_signal());
      if (rc != 0 && !interrupted) ++failures;
      if (!base.quiet) {
        std::printf("%-16s seed %d: %s (%.1f s)\n", modes[queue[i].mode].name.c_str(), queue[i].seed,
                    rc == 0 ? "done" : interrupted ? "interrupted" : "FAILED", secs);
      }
      std::fflush(stdout);
    }
  };
  std::vector<std::thread> pool;
  for (int j = 0; j < std::max(1, jobs); ++j) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (failures > 0) return 1;
  if (const int stop = stop_signal(); stop != 0) {
    std::fprintf(stderr,
                 "sac ablate: interrupted by %s: the runs under way saved their checkpoints, the table and figure are not "
                 "written; the same sac ablate command with --resume continues the ablation\n",
                 signal_name(stop));
    return exit_code_for(stop);
  }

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
      // the last row is the final evaluation: step,mean_return,...
      const std::size_t comma = last.find(',');
      char* end = nullptr;
      const double r = comma == std::string::npos ? NAN : std::strtod(last.c_str() + comma + 1, &end);
      if (end == nullptr || end == last.c_str() + comma + 1 || !std::isfinite(r)) {
        std::fprintf(stderr, "sac ablate: %s has no final evaluation row (step,mean_return,...)\n", (dir / "eval.csv").c_str());
        return 1;
      }
      finals.push_back(r);
      csv << modes[m].name << ',' << k << ',' << g10(r) << '\n';
    }
    double mean = 0, sq = 0;
    for (double r : finals) mean += r / double(finals.size());
    for (double r : finals) sq += (r - mean) * (r - mean) / double(finals.size());
    if (!base.quiet) std::printf("%-16s %10.1f %10.1f\n", modes[m].name.c_str(), mean, std::sqrt(sq));
  }
  if (!csv.flush()) {
    std::fprintf(stderr, "sac ablate: cannot write %s\n", (fs::path(base.out) / "ablation.csv").c_str());
    return 1;
  }
  if (base.plot) return run_plot(dirs, (fs::path(base.out) / "ablation").string(), 10, "SAC ablation on " + base.env);
  return 0;
}

}  // namespace sac_cli
