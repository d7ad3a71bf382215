// The sac command line: what a run is configured with, and the tasks it knows.
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

import sac;

namespace sac_cli {

/// One `sac train` (or one run of `sac ablate`).
struct RunConfig {
  std::string env = "pendulum";       // a name from tasks()
  int hidden = 256;                   // 256 (tutorial) or 64
  sac::rl::SacOptions sac;            // the tutorial's table
  sac::rl::TrainOptions train;        // the tutorial's train_sac
  std::string out = "runs/pendulum-0";
  std::string resume;                 // checkpoint to continue from
  long long checkpoint_every = 0;     // also save every N steps (0: only at the end)
  bool save_buffer = true;            // put the replay buffer in the checkpoint (exact resume)
  bool overwrite = false;             // --overwrite: a new run may replace the run already in `out`
  bool quiet = false;
  bool plot = true;                   // render the learning curve at the end
  std::string config_file;            // --config (expanded into flags before parsing)
  std::string products = "float32";   // --products, into sac.products (float32 or bfloat16)
  bool keep_finished = false;         // a resume at --steps already keeps the run (sac ablate --resume), not refused
};

/// What `sac eval` evaluates, and how.
struct EvalConfig {
  std::string env;                    // the task the checkpoint names
  int episodes = 10;                  // --episodes
  std::uint64_t seed = 0;             // --seed of the episodes' starts
  bool quiet = false;                 // --quiet
  sac::rl::SacOptions options;        // the checkpoint's (twin_critics, products, ...), --products applied
};

/// A task the command line can train on.
struct TaskInfo {
  std::string name, observation, action, episode, what;
};
inline const std::vector<TaskInfo>& tasks() {
  static const std::vector<TaskInfo> list = {
      {"pendulum", "3: cos th, sin th, thdot", "1: torque in [-2, 2]", "200 steps (truncated)",
       "Gymnasium's Pendulum-v1, exactly"},
      {"point-reach", "4: x, y, target x, target y", "2: velocity in [-1, 1]^2, times 0.1",
       "ends within 0.05 of (0.5, 0.5), or 100 steps", "the tutorial's exercise 4"},
      {"box2d-pendulum", "3: cos th, sin th, thdot", "1: torque in [-2, 2]", "200 steps (truncated)",
       "Pendulum-v1's task simulated by Box2D 2.4"},
      {"box2d-reacher", "10: cos/sin q1 q2, target, q1dot q2dot, tip - target", "2: torques in [-1, 1]^2",
       "50 steps (truncated)", "two-link arm reaching a random target, Box2D 2.4"},
  };
  return list;
}

/// The options as a config file that --config reads back (INI: key = value).
std::string config_text(const RunConfig& c);

/// The CPUs this process may run on (as taskset or a cgroup leaves them), else the machine's count.
unsigned usable_cpus();
/// `sac train`'s default thread count: 2 when this process may use two CPUs or more, else 1.
/// (`sac ablate` runs side by side and defaults to 1 per run.)
inline int default_train_threads() { return usable_cpus() >= 2 ? 2 : 1; }

/// `sac train`: 0 on success, 1 on a runtime error (printed).
int run_train(const RunConfig& c);
/// `sac eval`: 0 on success. The agent is made with the options the checkpoint was saved with;
/// `products` is "float32" or "bfloat16" to act with other products, or empty; `env` is the task
/// to evaluate on, or empty for the one the checkpoint names (`sac train` records it).
int run_eval(const std::string& checkpoint, int episodes, std::uint64_t seed, bool quiet, const std::string& products,
             const std::string& env);
/// `sac plot`: renders the runs' learning curves to `out`.png and .svg; 0 on success.
int run_plot(const std::vector<std::string>& runs, const std::string& out, int smooth, const std::string& title);
/// `sac ablate`: the tutorial's exercise 3 over `seeds` seeds; table, CSV and figure in c.out.
/// With `resume`, each run whose folder holds a checkpoint goes on from it (a finished one is kept).
int run_ablate(const RunConfig& c, int seeds, int jobs, bool resume);

}  // namespace sac_cli
