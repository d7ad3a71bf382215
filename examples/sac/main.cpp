// The `sac` command line: train, eval, plot, ablate, list-envs. Every option of the tutorial's
// hyperparameter table is a flag and can come from a config file (--config, INI/TOML key = value).
// Unknown flags and bad values are usage errors with exit code 2.
#include <CLI/CLI.hpp>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "../whole_number.hpp"
#include "config.hpp"
#include "interrupt.hpp"

import sac;

namespace {

// A whole decimal number that fits the option's type T and is at least `min`, as a CLI11
// validator. CLI11's own PositiveNumber says "Value 0 not in range 0.000000 to 1797693..." (for
// "abc" too), and its conversion saturates: --steps 99999999999999999999 read as 2^63 - 1.
template <class T>
CLI::Validator whole(const T& /*the option's variable, for its type*/, T min) {
  const std::string range = "from " + std::to_string(min) + " to " + std::to_string(std::numeric_limits<T>::max());
  return CLI::Validator(
      [range, min](std::string& text) -> std::string {
        T v{};
        if (!sac_examples::parse_whole(text, v) || v < min) return text + " is not a whole number " + range;
        return {};
      },
      min == 0 ? "NONNEGATIVE" : min == 1 ? "POSITIVE" : "AT LEAST " + std::to_string(min));
}

void add_run_options(CLI::App& cmd, sac_cli::RunConfig& c, std::string& alpha_mode, std::string& log_prob, bool& single_q,
                     double& target_entropy, const char* threads_help) {
  auto& s = c.sac;
  auto& t = c.train;
  cmd.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);  // a flag after --config wins
  std::vector<std::string> names;
  for (const auto& task : sac_cli::tasks()) names.push_back(task.name);
  cmd.add_option("--env", c.env, "task (sac list-envs)")->check(CLI::IsMember(names))->capture_default_str();
  cmd.add_option("--hidden", c.hidden, "hidden width of both layers: 256 (tutorial) or 64")->check(CLI::IsMember({64, 256}))->capture_default_str();
  cmd.add_option("--steps", t.total_steps, "environment steps")->check(whole(t.total_steps, 1LL))->capture_default_str();
  cmd.add_option("--seed", t.seed, "seed of everything random")->check(whole(t.seed, std::uint64_t{0}))->capture_default_str();
  cmd.add_option("--out", c.out, "run folder")->capture_default_str();
  cmd.add_option("--start-steps", t.start_steps, "uniform random actions first")->check(whole(t.start_steps, 0LL))->capture_default_str();
  cmd.add_option("--updates-per-step", t.updates_per_step, "gradient steps per environment step")->check(whole(t.updates_per_step, 1))->capture_default_str();
  cmd.add_option("--buffer-size", t.buffer_capacity, "replay capacity")->check(whole(t.buffer_capacity, std::size_t{1}))->capture_default_str();
  cmd.add_option("--eval-every", t.eval_interval, "evaluate every N steps (0: at the end only)")->check(whole(t.eval_interval, 0LL))->capture_default_str();
  cmd.add_option("--eval-episodes", t.eval_episodes, "episodes per evaluation")->check(whole(t.eval_episodes, 1))->capture_default_str();
  cmd.add_option("--log-every", t.log_interval, "log losses every N updates")->check(whole(t.log_interval, 1LL))->capture_default_str();
  cmd.add_option("--batch-size", s.batch_size, "transitions per update (at most 65536)")->check(whole(s.batch_size, 1))->capture_default_str();
  cmd.add_option("--threads", s.threads, threads_help)->check(CLI::IsMember({1, 2}))->capture_default_str();
  cmd.add_option("--products", c.products, "hidden-by-hidden layers' products: float32, or bfloat16 (faster, other bits; AVX512-BF16 builds)")
      ->check(CLI::IsMember({"float32", "bfloat16"}))
      ->capture_default_str();
  cmd.add_option("--actor-lr", s.actor_lr, "policy learning rate")->capture_default_str();
  cmd.add_option("--critic-lr", s.critic_lr, "critic learning rate")->capture_default_str();
  cmd.add_option("--alpha-lr", s.alpha_lr, "temperature learning rate")->capture_default_str();
  cmd.add_option("--gamma", s.gamma, "discount")->capture_default_str();
  cmd.add_option("--tau", s.tau, "Polyak coefficient of the target critics")->capture_default_str();
  cmd.add_option("--alpha-mode", alpha_mode, "auto (tuned) or fixed")->check(CLI::IsMember({"auto", "fixed"}))->capture_default_str();
  cmd.add_option("--alpha", s.alpha, "alpha when fixed")->capture_default_str();
  cmd.add_option("--initial-log-alpha", s.initial_log_alpha, "log alpha at the start when tuned")->capture_default_str();
  cmd.add_option("--target-entropy", target_entropy, "H_target (default -dim(A))");
  cmd.add_flag("--single-q", single_q, "one critic instead of two (ablation)");
  cmd.add_option("--twin-critics", s.twin_critics, "two critics (true) or one (false)")->capture_default_str();
  cmd.add_option("--log-std-min", s.policy.log_std_min, "lower clamp of log sigma")->capture_default_str();
  cmd.add_option("--log-std-max", s.policy.log_std_max, "upper clamp of log sigma")->capture_default_str();
  cmd.add_option("--log-prob", log_prob, "tanh correction: tutorial or exact")->check(CLI::IsMember({"tutorial", "exact"}))->capture_default_str();
  cmd.add_flag("--quiet,-q", c.quiet, "print nothing but errors");
  cmd.add_flag("--overwrite", c.overwrite, "start a new run in an --out folder that holds one (its files are replaced)");
  cmd.add_flag("!--no-plot", c.plot, "do not render the learning curve");
  cmd.add_option("--config", c.config_file, "read options from this file (key = value lines, as the options.ini a run writes); several apply in order, flags over them");
}

// Appends the `--key=value` arguments of config file `path` (key = value lines; #, ; and [section]
// lines skipped) to `out`, and where each came from ("path:line") to `origins`. Returns false with
// a message on a file that cannot be read, a line without '=', a key that is not one of
// `command`'s flags, a key without a value, a key given twice and a key naming another config file.
bool read_config(const std::string& path, const CLI::App* command, std::vector<std::string>& out, std::vector<std::string>& origins) {
  std::ifstream in(path);
  if (!in) {
    std::fprintf(stderr, "sac: cannot read config file %s\n", path.c_str());
    return false;
  }
  std::map<std::string, int> first_line;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const auto first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#' || line[first] == ';' || line[first] == '[') continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos) {
      std::fprintf(stderr, "sac: %s:%d: expected key = value\n", path.c_str(), number);
      return false;
    }
    auto trim = [](std::string t) {
      const auto b = t.find_first_not_of(" \t\r"), e = t.find_last_not_of(" \t\r");
      return b == std::string::npos ? std::string() : t.substr(b, e - b + 1);
    };
    const std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    if (command != nullptr && command->get_option_no_throw("--" + key) == nullptr) {
      std::fprintf(stderr, "sac: %s:%d: unknown key '%s' (the keys are sac %s's flags without the dashes)\n", path.c_str(), number,
                   sac::printable(key).c_str(), command->get_name().c_str());
      return false;
    }
    if (key == "config") {  // its file was never read before: give both files with --config
      std::fprintf(stderr, "sac: %s:%d: a config file cannot name another; give each with --config\n", path.c_str(), number);
      return false;
    }
    if (value.empty()) {  // "--steps=" took the next argument as its value before
      std::fprintf(stderr, "sac: %s:%d: '%s' has no value\n", path.c_str(), number, sac::printable(key).c_str());
      return false;
    }
    if (const auto [it, fresh] = first_line.emplace(key, number); !fresh) {
      std::fprintf(stderr, "sac: %s:%d: '%s' given again (first on line %d)\n", path.c_str(), number, sac::printable(key).c_str(),
                   it->second);
      return false;
    }
    out.push_back("--" + key + "=" + value);  // one argument: flags take `quiet = true` too
    origins.push_back(path + ":" + std::to_string(number));
  }
  if (in.bad()) {  // a directory opens, then fails its first read: it read as an empty file before
    std::fprintf(stderr, "sac: cannot read config file %s%s\n", path.c_str(), std::filesystem::is_directory(path) ? ": a directory" : "");
    return false;
  }
  return true;
}

// Replaces each `--config FILE` (or `--config=FILE`) by its file's `--key=value` arguments, all
// placed before the rest of the command line, files in the order given: with the options' TakeLast
// policy a later file overrides an earlier one, and flags given explicitly override both (a second
// file was ignored before). Those arguments are also left in `from_files`, where each came from in
// `origins`. Returns false (with a message) on a bad file.
bool expand_config(std::vector<std::string>& args, const CLI::App* command, std::vector<std::string>& from_files,
                   std::vector<std::string>& origins) {
  for (std::size_t i = 2; i < args.size();) {
    std::string path;
    std::size_t consumed = 0;
    if (args[i] == "--config" && i + 1 < args.size()) {
      path = args[i + 1];
      consumed = 2;
    } else if (args[i].rfind("--config=", 0) == 0) {
      path = args[i].substr(9);
      consumed = 1;
    } else {
      ++i;
      continue;
    }
    if (!read_config(path, command, from_files, origins)) return false;
    args.erase(args.begin() + std::ptrdiff_t(i), args.begin() + std::ptrdiff_t(i + consumed));
  }
  args.insert(args.begin() + 2, from_files.begin(), from_files.end());
  return true;
}

// Finishes a run's options after parsing (the strings and flags that CLI11 holds apart) and checks
// them: the check's message, empty when the options are good.
std::string finish_run_options(sac_cli::RunConfig& c, const std::string& alpha_mode, const std::string& log_prob, bool single_q,
                               CLI::App& cmd, double target_entropy) {
  c.sac.alpha_mode = alpha_mode == "fixed" ? sac::rl::AlphaMode::fixed : sac::rl::AlphaMode::automatic;
  c.sac.policy.log_prob = log_prob == "exact" ? sac::rl::LogProbForm::exact : sac::rl::LogProbForm::tutorial;
  c.sac.products = sac::nn::parse_products(c.products).value_or(sac::nn::Products::float32);  // CLI11 let through only the two names
  if (single_q) c.sac.twin_critics = false;
  if (cmd.count("--target-entropy") > 0) c.sac.target_entropy = target_entropy;
  if (c.out.empty()) return "--out is empty (a run folder is needed)";  // "cannot create : Invalid argument" before
  for (auto valid : {c.sac.validate(), c.train.validate_with(c.sac.batch_size)}) {
    if (!valid) return valid.error().detail;
  }
  return {};
}

// Why a command line is refused: who says so ("sac", or "sac train" for a bad value) and what.
struct Refusal {
  std::string who, what;
  bool usage_hint = false;  // CLI11's errors end with "Run with --help for usage."
  bool operator==(const Refusal&) const = default;
};

// Every command and option of `sac`, and the variables they parse into. A Cli is parsed once:
// CLI11 leaves a variable that a second parse does not mention as the first parse set it.
struct Cli {
  CLI::App app{"sac: Soft Actor-Critic on continuous-control tasks (the tutorial's algorithm)"};

  sac_cli::RunConfig run;
  std::string alpha_mode = "auto", log_prob = "tutorial";
  bool single_q = false;
  double target_entropy = 0;
  CLI::App* train = nullptr;

  std::string checkpoint;
  int episodes = 10;
  std::uint64_t eval_seed = 0;
  bool eval_quiet = false;
  std::string eval_env, eval_products;
  CLI::App* eval = nullptr;

  std::vector<std::string> plot_runs;
  std::string plot_out = "learning_curve", plot_title = "SAC learning curve";
  int smooth = 10;
  CLI::App* plot = nullptr;

  sac_cli::RunConfig ablate_run;
  std::string ab_alpha_mode = "auto", ab_log_prob = "tutorial";
  bool ab_single_q = false;
  double ab_target_entropy = 0;
  int seeds = 3, jobs = 2;
  bool ab_resume = false;
  CLI::App* ablate = nullptr;

  CLI::App* list = nullptr;

  Cli() {
    app.require_subcommand(1);
    run.sac.threads = sac_cli::default_train_threads();  // both cores when there are two: the same bits as one
    train = app.add_subcommand(
        "train", "train a policy; writes metrics.csv, eval.csv, options.ini, a checkpoint and the plot (Ctrl-C saves the checkpoint and stops)");
    add_run_options(*train, run, alpha_mode, log_prob, single_q, target_entropy,
                    "1, or 2 to split each update over two cores (same results); default 2 when this process may use two CPUs, "
                    "1 for runs side by side");
    train->add_option("--resume", run.resume, "continue from this checkpoint (exact with its replay buffer)");
    train->add_option("--checkpoint-every", run.checkpoint_every, "also save every N steps")->check(whole(run.checkpoint_every, 0LL));
    train->add_flag("!--no-buffer", run.save_buffer, "leave the replay buffer out of the checkpoint (smaller; resume not exact)");

    eval = app.add_subcommand("eval", "evaluate a checkpoint's deterministic policy");
    eval->add_option("--checkpoint", checkpoint, "checkpoint written by sac train")->required();
    eval->add_option("--episodes", episodes, "episodes")->check(whole(episodes, 1))->capture_default_str();
    eval->add_option("--seed", eval_seed, "seed of the episodes' starts")->check(whole(eval_seed, std::uint64_t{0}))->capture_default_str();
    eval->add_flag("--quiet,-q", eval_quiet, "print nothing but errors");
    std::vector<std::string> task_names;
    for (const auto& task : sac_cli::tasks()) task_names.push_back(task.name);
    eval->add_option("--env", eval_env,
                     "task to evaluate on (default: the one the checkpoint was trained on; another of the same sizes tests transfer)")
        ->check(CLI::IsMember(task_names));
    eval->add_option("--products", eval_products, "act's products: float32 or bfloat16 (default: those the checkpoint was trained with)")
        ->check(CLI::IsMember({"float32", "bfloat16"}));

    plot = app.add_subcommand("plot", "plot learning curves of run folders (runs named x-seedK are averaged)");
    plot->add_option("runs", plot_runs, "run folders")->required()->check(CLI::ExistingDirectory);
    plot->add_option("--out", plot_out, "output path without extension (.png, .svg, .dat, .gp)")->capture_default_str();
    plot->add_option("--smooth", smooth, "episodes in the moving average")->check(whole(smooth, 1))->capture_default_str();
    plot->add_option("--title", plot_title, "figure title");

    ablate_run.out = "runs/ablation";
    ablate = app.add_subcommand("ablate", "the tutorial's exercise 3: auto alpha, fixed 0.2, alpha 0, single Q over seeds");
    add_run_options(*ablate, ablate_run, ab_alpha_mode, ab_log_prob, ab_single_q, ab_target_entropy,
                    "threads per run: 1 (its runs go side by side, --jobs of them), or 2 to split each update over two cores");
    ablate->add_option("--seeds", seeds, "seeds per mode")->check(whole(seeds, 1))->capture_default_str();
    ablate->add_option("--jobs", jobs, "runs in parallel")->check(whole(jobs, 1))->capture_default_str();
    ablate->add_flag("--resume", ab_resume,
                     "continue a stopped ablation: each run goes on from the checkpoint in its folder (a finished one is kept)");

    list = app.add_subcommand("list-envs", "list the tasks");
  }
  Cli(const Cli&) = delete;  // the options hold references to the fields
  Cli& operator=(const Cli&) = delete;

  // Parses `args` (program name first) and finishes train's or ablate's options: why they are
  // refused, or nothing. Throws CLI::Success (CLI::CallForHelp and its kin) for main to print.
  std::optional<Refusal> take(const std::vector<std::string>& args) {
    std::vector<const char*> argv;
    for (const std::string& a : args) argv.push_back(a.c_str());
    try {
      app.parse(int(argv.size()), argv.data());
    } catch (const CLI::Success&) {
      throw;
    } catch (const CLI::ParseError& e) {
      // Whole (no length limit), but quoted: the message repeats values, a config file's too.
      return Refusal{"sac", sac::printable(e.what(), std::string::npos), true};
    }
    std::string bad;
    if (train->parsed()) bad = finish_run_options(run, alpha_mode, log_prob, single_q, *train, target_entropy);
    if (ablate->parsed()) bad = finish_run_options(ablate_run, ab_alpha_mode, ab_log_prob, ab_single_q, *ablate, ab_target_entropy);
    if (bad.empty()) return std::nullopt;
    return Refusal{"sac " + std::string(train->parsed() ? "train" : "ablate"), "bad value: " + bad, false};
  }
};

// The "PATH:LINE: " of the config file line that `refused` comes from, empty when it is the command
// line's own. `args` holds the config files' arguments at 2, 3, ..., their origins in `origins`:
// the first of them without which the command line is refused otherwise, or not at all. So a
// value that CLI11 or the options' checks refuse is named even when a flag overrides it (CLI11
// checks every value given), and a check of two options (log_std_min < log_std_max) names a line
// of either when it comes from a file.
std::string config_origin(const std::vector<std::string>& args, const std::vector<std::string>& origins, const Refusal& refused) {
  for (std::size_t i = 0; i < origins.size(); ++i) {
    std::vector<std::string> without = args;
    without.erase(without.begin() + std::ptrdiff_t(2 + i));
    Cli trial;
    std::optional<Refusal> other;
    try {
      other = trial.take(without);
    } catch (const CLI::Success&) {  // a config's `help = true` is no refusal of its own
    }
    if (!other || *other != refused) return origins[i] + ": ";
  }
  return {};
}

}  // namespace

int main(int argc, char** argv) {
  Cli cli;
  std::vector<std::string> args(argv, argv + argc);
  const CLI::App* takes_config = args.size() > 1 && args[1] == "train"    ? cli.train
                                 : args.size() > 1 && args[1] == "ablate" ? cli.ablate
                                                                           : nullptr;
  std::vector<std::string> config_args, config_origins;
  if (!expand_config(args, takes_config, config_args, config_origins)) return 2;
  std::optional<Refusal> refused;
  try {
    refused = cli.take(args);
  } catch (const CLI::Success& e) {
    return cli.app.exit(e);
  }
  if (refused) {
    const std::string origin = config_origin(args, config_origins, *refused);
    std::fprintf(stderr, "%s: %s%s\n%s", refused->who.c_str(), origin.c_str(), refused->what.c_str(),
                 refused->usage_hint ? "Run with --help for usage.\n" : "");
    return 2;
  }

  if (cli.train->parsed()) {
    sac_cli::stop_runs_on_signals();
    return sac_cli::run_train(cli.run);
  }
  if (cli.eval->parsed()) return sac_cli::run_eval(cli.checkpoint, cli.episodes, cli.eval_seed, cli.eval_quiet, cli.eval_products, cli.eval_env);
  if (cli.plot->parsed()) return sac_cli::run_plot(cli.plot_runs, cli.plot_out, cli.smooth, cli.plot_title);
  if (cli.ablate->parsed()) {
    sac_cli::stop_runs_on_signals();
    return sac_cli::run_ablate(cli.ablate_run, cli.seeds, cli.jobs, cli.ab_resume);
  }
  if (cli.list->parsed()) {
    for (const auto& t : sac_cli::tasks()) {
      std::printf("%-15s %s\n  observation %s\n  action      %s\n  episode     %s\n", t.name.c_str(), t.what.c_str(), t.observation.c_str(),
                  t.action.c_str(), t.episode.c_str());
    }
    return 0;
  }
  return 2;
}
