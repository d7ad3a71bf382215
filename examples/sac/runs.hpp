// The templated runs behind `sac train` and `sac eval`, one instantiation per hidden size: each size
// compiles in a file of its own (runs_h64.cpp, runs_h256.cpp), so the two build side by side.
#pragma once
#include <Eigen/Core>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>
#include <optional>
#include <type_traits>
#include <utility>

#include "../shell_word.hpp"
#include "config.hpp"
#include "interrupt.hpp"
#include "logs.hpp"

import sac;

namespace sac_cli {

/// A double printed with ten significant digits (what metrics.csv, eval.csv and ablation.csv
/// hold; options.ini holds the shortest text of each value that reads back to its bits).
inline std::string g10(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", x);
  return buf;
}

/// The folder that holds `checkpoint` ("." for a file name alone).
inline std::string checkpoint_folder(const std::string& checkpoint) {
  const std::filesystem::path home = std::filesystem::path(checkpoint).parent_path();
  return home.empty() ? std::string(".") : home.string();
}

/// The flags whose values in `given` differ from `saved` (a checkpoint's options), as "gamma,
/// actor-lr" (options.ini's keys, the flags' names), empty when none do.
inline std::string changed_flags(const sac::rl::SacOptions& saved, const sac::rl::SacOptions& given) {
  std::string changed;
  for (std::string key : sac::rl::changed_options(saved, given)) {
    std::replace(key.begin(), key.end(), '_', '-');
    changed += (changed.empty() ? "" : ", ") + key;
  }
  return changed;
}

/// For a --checkpoint or --resume path that is a run folder, what to give instead, as " (a run
/// folder: its checkpoint is DIR/checkpoint.safetensors)"; empty for any other path.
inline std::string run_folder_hint(const std::string& path) {
  std::error_code ec;
  const std::filesystem::path inside = std::filesystem::path(path) / "checkpoint.safetensors";
  if (!std::filesystem::is_directory(path, ec) || !std::filesystem::is_regular_file(inside, ec)) return "";
  return " (a run folder: its checkpoint is " + inside.string() + ")";
}

/// Whether `c` resumes its checkpoint in the checkpoint's own folder `out`: the run goes on there
/// and appends to its logs. A resume into any other folder starts its logs there.
inline bool resumes_in_place(const RunConfig& c, const std::filesystem::path& out) {
  if (c.resume.empty()) return false;
  std::error_code ec;
  return std::filesystem::equivalent(checkpoint_folder(c.resume), out, ec);
}

/// `sac train` at hidden sizes (64, 64): 0 on success.
int train_h64(const RunConfig& c);
/// `sac train` at hidden sizes (256, 256): 0 on success.
int train_h256(const RunConfig& c);
/// `sac eval` of `checkpoint` (read once, by run_eval), hidden sizes (64, 64), on its task `e.env`: 0 on success.
int eval_h64(const EvalConfig& e, const sac::TensorFile& checkpoint);
/// `sac eval` of `checkpoint` (read once, by run_eval), hidden sizes (256, 256), on its task `e.env`: 0 on success.
int eval_h256(const EvalConfig& e, const sac::TensorFile& checkpoint);

namespace runs {
namespace fs = std::filesystem;

// Live progress: a rewritten line on a terminal, plain periodic lines otherwise (at the first
// episode's end at or past each 1000th step, and at the run's end; one line per step), nothing
// if quiet.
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
    if (!tty_ && step == shown_step_) return;  // a plain line of this step is printed already
    shown_ = now;
    shown_step_ = step;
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
  long long next_plain_ = 0, first_step_ = 0, n_ = 0, shown_step_ = -1;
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
  auto made = sac::rl::make_trainer(*agent, env, eval_env, c.train);
  if (!made) {
    std::fprintf(stderr, "sac train: %s\n", made.error().message().c_str());
    return 2;
  }
  auto& trainer = *made;
  const bool resuming = !c.resume.empty();
  if (resuming) {
    // The task the checkpoint was trained on (`sac train` records it): a Pendulum checkpoint, of
    // the same sizes as box2d-pendulum's, resumed there without a word, its replay buffer and all.
    // The file is read once, for that check and the load.
    sac::Expected<sac::TensorFile> file = sac::TensorFile::read(c.resume);
    if (!file) {
      std::fprintf(stderr, "sac train: cannot resume from %s: %s%s\n", c.resume.c_str(), file.error().message().c_str(),
                   run_folder_hint(c.resume).c_str());
      return 1;
    }
    if (const std::string* trained_on = file->metadata("env"); trained_on != nullptr && *trained_on != c.env) {
      std::fprintf(stderr, "sac train: %s was trained on %s, not --env %s\n", c.resume.c_str(), sac::printable(*trained_on).c_str(),
                   c.env.c_str());
      return 2;
    }
    // Other options than the checkpoint's are the user's to choose (a lower learning rate, say),
    // but said: a resume without --config went on with the defaults without a word, and one that
    // the load refuses (a --single-q run resumed with two critics) names them too.
    std::string changed;
    if (const sac::Expected<sac::rl::SacOptions> saved = sac::rl::saved_options<sac::rl::SacOptions>(*file)) {
      changed = changed_flags(*saved, c.sac);
    }
    const std::string which = "options other than the checkpoint's: " + changed + " (--config " +
                              sac_examples::shell_word((fs::path(checkpoint_folder(c.resume)) / "options.ini").string()) +
                              " resumes with the run's own)";
    if (auto r = sac::rl::load_checkpoint(*file, trainer); !r) {
      std::fprintf(stderr, "sac train: cannot resume from %s: %s\n", c.resume.c_str(), r.error().message().c_str());
      if (!changed.empty()) std::fprintf(stderr, "sac train: %s\n", which.c_str());
      return 1;
    }
    if (!changed.empty() && !c.quiet) std::fprintf(stderr, "sac train: resuming with %s\n", which.c_str());
    // Nothing to train: the run used to go on as "step 400/300", append its final evaluation to
    // eval.csv again and write --steps over the options.
    if (trainer.steps() >= c.train.total_steps && !(c.keep_finished && trainer.steps() == c.train.total_steps)) {
      std::fprintf(stderr, "sac train: %s is at step %lld already; --steps %lld would not continue it (give more)\n", c.resume.c_str(),
                   static_cast<long long>(trainer.steps()), c.train.total_steps);
      return 2;
    }
  }
  const fs::path out = c.out;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) {
    std::fprintf(stderr, "sac train: cannot create %s: %s\n", out.c_str(), ec.message().c_str());
    return 1;
  }
  // A run resumed in its checkpoint's folder appends to its logs; logs that start here (a new
  // run, or a resumed one in another folder, whose files got no header before and were appended
  // to another run's) begin with their header.
  const bool in_place = resumes_in_place(c, out);
  if (in_place) {  // rows past the checkpoint's step are the resumed run's to write (again)
    std::size_t dropped = 0;
    for (const auto& [name, column] : {std::pair{"metrics.csv", 1}, std::pair{"eval.csv", 0}}) {
      const sac::Expected<std::size_t> d = trim_log(out / name, column, trainer.steps());
      if (!d) {
        std::fprintf(stderr, "sac train: cannot resume in %s: %s\n", out.c_str(), d.error().message().c_str());
        return 1;
      }
      dropped += *d;
    }
    if (dropped > 0 && !c.quiet) {
      std::fprintf(stderr, "sac train: dropped %zu log lines past the checkpoint's step %lld (a run that stopped after its last save); "
                           "the resumed run writes those steps again\n", dropped, static_cast<long long>(trainer.steps()));
    }
  }
  auto starts_here = [&](const char* name) {
    std::error_code e;
    return !in_place || !fs::exists(out / name, e) || fs::file_size(out / name, e) == 0;
  };
  const bool new_metrics = starts_here("metrics.csv"), new_evals = starts_here("eval.csv");
  std::ofstream metrics(out / "metrics.csv", new_metrics ? std::ios::trunc : std::ios::app);
  std::ofstream evals(out / "eval.csv", new_evals ? std::ios::trunc : std::ios::app);
  if (!metrics || !evals) {
    std::fprintf(stderr, "sac train: cannot write in %s\n", out.c_str());
    return 1;
  }
  if (new_metrics) metrics << "kind,step,return,length,critic_loss,actor_loss,alpha,entropy,mean_q\n";
  if (new_evals) evals << "step,mean_return,std_return,success_rate\n";
  // Whole or not at all: a resume reads it back (--config), and a run stopped while writing it
  // left a part of it, whose missing keys the resume took at their defaults.
  if (sac::Expected<void> w = sac::write_file_atomically(out / "options.ini", {config_text(c)}); !w) {
    std::fprintf(stderr, "sac train: %s\n", w.error().message().c_str());
    return 1;
  }
  // A stream that failed (a full disk) says so here, not after the run has pretended to succeed.
  auto logs_written = [&] {
    if (metrics.flush() && evals.flush()) return true;
    std::fprintf(stderr, "sac train: writing %s or %s failed\n", (out / "metrics.csv").c_str(), (out / "eval.csv").c_str());
    return false;
  };

  Progress progress(c.train.total_steps, c.quiet);
  progress.set_first_step(trainer.steps());
  sac::rl::TrainCallbacks cb;
  cb.on_episode = [&](const sac::rl::EpisodeRecord& e) {
    metrics << "episode," << e.step << ',' << g10(e.episode_return) << ',' << e.length << ",,,,,\n";
    progress.episode(e.step, e.episode_return);
  };
  cb.on_update = [&](long long step, const sac::rl::UpdateStats& s) {
    metrics << "update," << step << ",,," << g10(s.critic_loss) << ',' << g10(s.actor_loss) << ',' << g10(s.alpha) << ','
            << g10(s.entropy) << ',' << g10(s.mean_q) << '\n';
    progress.update(s);
  };
  cb.on_eval = [&](const sac::rl::EvalRecord& e) {
    evals << e.step << ',' << g10(e.mean_return) << ',' << g10(e.std_return) << ',' << g10(e.success_rate) << '\n';
  };
  const auto start = std::chrono::steady_clock::now();
  const fs::path checkpoint = out / "checkpoint.safetensors";
  auto next_save = [&] {
    return c.checkpoint_every > 0 ? std::min(c.train.total_steps, trainer.steps() + c.checkpoint_every) : c.train.total_steps;
  };
  // The final evaluation. At a step that the periodic evaluations reach, it stands for theirs: it
  // comes before the last save, so the checkpoint holds its draws of the evaluation seeds as a
  // longer run's checkpoint of that step holds the periodic one's, and the run continued
  // evaluates as the longer run does (it drew the seeds of the evaluation again, and every later
  // evaluation differed). At another step no longer run evaluates: it comes after the save.
  const bool final_eval_saved = c.train.eval_interval > 0 && c.train.total_steps % c.train.eval_interval == 0;
  sac::Expected<sac::rl::EvalRecord> final_eval = sac::fail(sac::ErrorCode::invalid_argument, "not evaluated");
  auto evaluate_final = [&] {
    progress.show(trainer.steps(), true);
    progress.done();
    final_eval = trainer.evaluate_now();
    if (!final_eval) {
      std::fprintf(stderr, "sac train: evaluation failed: %s\n", final_eval.error().message().c_str());
      return false;
    }
    cb.on_eval(*final_eval);
    return true;
  };
  // A finished run kept (sac ablate --resume): its final evaluation is written if a stop after its
  // last save lost it (only one that came after the save can be lost: it draws the same seeds).
  if (trainer.steps() == c.train.total_steps) {
    if (last_row_step(out / "eval.csv", 0) != trainer.steps() && !evaluate_final()) return 1;
    return logs_written() ? 0 : 1;
  }
  // In chunks of interrupt_check_steps, which changes no bit of the run: after each, an interrupt
  // (Ctrl-C, SIGTERM) saves the checkpoint and the logs and stops; it ended the process before,
  // losing every step after the last checkpoint (all of them without --checkpoint-every).
  for (long long save_at = next_save(); trainer.steps() < c.train.total_steps;) {
    if (auto r = trainer.run(std::min(save_at, trainer.steps() + interrupt_check_steps), cb); !r) {
      progress.done();
      std::fprintf(stderr, "sac train: %s\n", r.error().message().c_str());
      return 1;
    }
    const int stop = trainer.steps() < c.train.total_steps ? stop_signal() : 0;  // a run that is done ends as usual
    // (A final evaluation that fails still leaves the logs and the checkpoint saved.)
    const bool eval_failed = trainer.steps() == c.train.total_steps && final_eval_saved && !evaluate_final();
    // Each chunk's rows reach the files (a `tail -f` follows the run), before the checkpoint they
    // lead up to: a run stopped after a save has every row up to it (a resume drops the rest).
    if (!logs_written()) return 1;
    if (trainer.steps() == save_at || stop != 0) {
      if (auto r = sac::rl::save_checkpoint(checkpoint, trainer, c.save_buffer, {{"env", c.env}}); !r) {
        progress.done();
        std::fprintf(stderr, "sac train: %s\n", r.error().message().c_str());
        return 1;
      }
      save_at = next_save();
    }
    if (eval_failed) return 1;
    if (stop != 0) {
      progress.done();
      std::fprintf(stderr,
                   "sac train: interrupted by %s at step %lld of %lld: saved %s; continue with\n"
                   "  sac train --config %s --resume %s --out %s\n",
                   signal_name(stop), static_cast<long long>(trainer.steps()), c.train.total_steps, checkpoint.c_str(),
                   sac_examples::shell_word((out / "options.ini").string()).c_str(), sac_examples::shell_word(checkpoint.string()).c_str(),
                   sac_examples::shell_word(out.string()).c_str());
      return exit_code_for(stop);
    }
  }
  if (!final_eval_saved && !evaluate_final()) return 1;
  if (!logs_written()) return 1;
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!c.quiet) {
    std::printf("%s: %lld steps, %lld updates in %.1f s; final deterministic return %.1f +- %.1f over %d episodes",
                c.env.c_str(), trainer.steps(), trainer.updates(), secs, final_eval->mean_return, final_eval->std_return,
                c.train.eval_episodes);
    if (c.env == "point-reach") std::printf(", %.0f%% reached the target", 100 * final_eval->success_rate);
    std::printf("\nwrote %s/{metrics.csv,eval.csv,options.ini,checkpoint.safetensors}\n", out.c_str());
  }
  // A run too short to end an episode has no curve to draw (sac plot said so, as if it had failed).
  if (c.plot && trainer.loop_state().episodes > 0) (void)run_plot({c.out}, (out / "learning_curve").string(), 10, c.env);
  return 0;
}

// run(std::type_identity<Env>{}) for the task type that `name` (a name of tasks()) stands for;
// nothing for another name. `sac train` and `sac eval` dispatch through it.
template <class Run>
std::optional<int> on_task(const std::string& name, Run&& run) {
  if (name == "pendulum") return run(std::type_identity<sac::envs::Pendulum>{});
  if (name == "point-reach") return run(std::type_identity<sac::envs::PointReach>{});
  if (name == "box2d-pendulum") return run(std::type_identity<sac::envs::Box2dPendulum>{});
  if (name == "box2d-reacher") return run(std::type_identity<sac::envs::Box2dReacher>{});
  return std::nullopt;
}

/// The observation and action sizes of task `name` (a name of tasks()); nothing for another name.
inline std::optional<std::pair<int, int>> task_sizes(const std::string& name) {
  std::optional<std::pair<int, int>> sizes;
  (void)on_task(name, [&]<class Env>(std::type_identity<Env>) {
    sizes = std::pair<int, int>(Env::observation_size, Env::action_size);
    return 0;
  });
  return sizes;
}

template <class H>
int train_hidden(const RunConfig& c) {
  if (std::optional<int> rc = on_task(c.env, [&]<class Env>(std::type_identity<Env>) { return train_on<Env, H>(c); })) return *rc;
  std::fprintf(stderr, "sac: unknown environment '%s' (sac list-envs shows the names)\n", sac::printable(c.env).c_str());
  return 2;
}

template <class Env, class H>
int eval_on(const EvalConfig& c, const sac::TensorFile& checkpoint) {
  constexpr int S = Env::observation_size, A = Env::action_size;
  auto agent = sac::rl::Agent<S, A, H>::create(c.options, 0);  // the checkpoint's options; --products applied
  if (!agent) {
    std::fprintf(stderr, "sac eval: %s (--products float32 evaluates the policy with float32 products)\n",
                 agent.error().message().c_str());
    return 1;
  }
  if (auto r = sac::rl::load_agent(checkpoint, *agent); !r) {
    std::fprintf(stderr, "sac eval: cannot evaluate on %s: %s\n", c.env.c_str(), r.error().message().c_str());
    return 1;
  }
  Env env;
  sac::Rng seeds(c.seed, 3);
  auto e = sac::rl::evaluate(*agent, env, c.episodes, seeds);
  if (!e) {
    std::fprintf(stderr, "sac eval: %s\n", e.error().message().c_str());
    return 1;
  }
  if (!c.quiet) {
    std::printf("%s: mean return %.2f +- %.2f over %d episodes (success rate %.2f; %s products)\n", c.env.c_str(), e->mean_return,
                e->std_return, c.episodes, e->success_rate, std::string(sac::nn::products_name(c.options.products)).c_str());
  }
  return 0;
}

template <class H>
int eval_hidden(const EvalConfig& c, const sac::TensorFile& checkpoint) {
  if (std::optional<int> rc = on_task(c.env, [&]<class Env>(std::type_identity<Env>) { return eval_on<Env, H>(c, checkpoint); })) {
    return *rc;
  }
  std::fprintf(stderr, "sac eval: the checkpoint names an unknown environment '%s'\n", sac::printable(c.env).c_str());
  return 1;
}
}  // namespace runs
}  // namespace sac_cli
