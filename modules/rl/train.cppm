// The training loop of the tutorial's train_sac, generic over any Environment: start_steps
// uniform random actions, then the policy's; actions rescaled to the task's bounds and stored in
// the policy's [-1, 1] space; `terminated` (never `truncated`) stored as done, so the target
// bootstraps through time limits; updates_per_step gradient steps per environment step once the
// buffer holds a batch; periodic evaluation of the deterministic policy on a separate task
// instance with its own seed stream. The library prints nothing: callbacks receive the records.
module;
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>

export module sac.rl:train;

import sac.core;
import sac.nn;
import :environment;
import :wrappers;
import :replay_buffer;
import :agent;

export namespace sac::rl {

/// The loop's settings; defaults are the tutorial's train_sac.
struct TrainOptions {
  long long total_steps = 20000;        ///< environment steps (the tutorial's exercise 1: 20k on Pendulum)
  long long start_steps = 5000;         ///< uniform random actions first (tutorial)
  int updates_per_step = 1;             ///< gradient steps per environment step (update-to-data ratio)
  std::size_t buffer_capacity = 1'000'000;  ///< replay capacity (tutorial)
  long long eval_interval = 0;          ///< evaluate every this many steps (0: only at the end)
  int eval_episodes = 10;               ///< episodes per evaluation
  long long log_interval = 1000;        ///< on_update is called every this many updates
  std::uint64_t seed = 0;               ///< seeds the task resets, random actions and sampling

  /// The first invalid field, as an Error naming it.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, what); };
    if (total_steps < 1) return bad("total_steps must be >= 1");
    if (start_steps < 0) return bad("start_steps must be >= 0");
    if (updates_per_step < 1) return bad("updates_per_step must be >= 1");
    if (buffer_capacity < 1) return bad("buffer_capacity must be >= 1");
    if (eval_interval < 0) return bad("eval_interval must be >= 0");
    if (eval_episodes < 1) return bad("eval_episodes must be >= 1");
    if (log_interval < 1) return bad("log_interval must be >= 1");
    return ok();
  }
};

/// One finished training episode.
struct EpisodeRecord {
  long long step = 0;          ///< environment steps done when it ended
  double episode_return = 0;   ///< sum of rewards
  int length = 0;              ///< steps in the episode
};
/// One evaluation of the deterministic policy.
struct EvalRecord {
  long long step = 0;     ///< environment steps done
  double mean_return = 0; ///< mean over the episodes
  double std_return = 0;  ///< population standard deviation over the episodes
  double success_rate = 0;  ///< fraction of episodes that ended with terminated = true
};
/// Called as training goes; any may be empty.
struct TrainCallbacks {
  std::function<void(const EpisodeRecord&)> on_episode;                 ///< after each episode
  std::function<void(long long step, const UpdateStats&)> on_update;    ///< every log_interval updates
  std::function<void(const EvalRecord&)> on_eval;                       ///< after each evaluation
};
/// What train() returns.
struct TrainSummary {
  long long steps = 0;       ///< environment steps done
  long long updates = 0;     ///< gradient steps done
  long long episodes = 0;    ///< training episodes finished
  EvalRecord final_eval;     ///< the evaluation after the last step
};

/// Runs `episodes` episodes of the deterministic policy on `env` (resets seeded from `seeds`).
template <Environment E, int S, int A, class H>
Expected<EvalRecord> evaluate(Agent<S, A, H>& agent, E& env, int episodes, Rng& seeds) {
  require_environment_fits<E, S, A>();
  const Action<A> low = env.action_low(), high = env.action_high();
  double sum = 0, sum_sq = 0;
  int successes = 0;
  for (int k = 0; k < episodes; ++k) {
    Observation<S> obs = env.reset(seeds.next_u64());
    double ret = 0;
    for (;;) {
      const Action<A> a = agent.act(obs, ActMode::deterministic);
      Expected<Step<S>> s = env.step(rescale_action<A>(a, low, high));
      if (!s) return Unexpected<Error>(s.error());
      ret += s->reward;
      obs = s->observation;
      if (s->terminated) ++successes;
      if (s->terminated || s->truncated) break;
    }
    sum += ret;
    sum_sq += ret * ret;
  }
  EvalRecord r;
  r.mean_return = sum / episodes;
  r.std_return = std::sqrt(std::max(0.0, sum_sq / episodes - r.mean_return * r.mean_return));
  r.success_rate = double(successes) / episodes;
  return r;
}

/// Trains `agent` on `env`, evaluating on `eval_env`. An environment error (NaN, bad action)
/// stops training and is returned with the step at which it happened; the agent keeps what it
/// learned up to there.
template <Environment E, int S, int A, class H>
Expected<TrainSummary> train(Agent<S, A, H>& agent, E& env, E& eval_env, const TrainOptions& options,
                             const TrainCallbacks& callbacks = {}) {
  require_environment_fits<E, S, A>();
  if (Expected<void> valid = options.validate(); !valid) return Unexpected<Error>(valid.error());
  // Independent streams of one seed: 0 task resets, 1 random actions, 2 replay sampling, 3 evaluation.
  Rng reset_seeds(options.seed, 0), random_actions(options.seed, 1), sampling(options.seed, 2), eval_seeds(options.seed, 3);
  ReplayBuffer<S, A> buffer(options.buffer_capacity);
  typename Agent<S, A, H>::Batch batch(agent.options().batch_size);
  const Action<A> low = env.action_low(), high = env.action_high();

  TrainSummary summary;
  Observation<S> obs = env.reset(reset_seeds.next_u64());
  EpisodeRecord episode;
  for (long long step = 0; step < options.total_steps; ++step) {
    Action<A> a;  // policy space [-1, 1]
    if (step < options.start_steps) {
      for (int j = 0; j < A; ++j) a[j] = random_actions.uniform(-1.0f, 1.0f);
    } else {
      a = agent.act(obs, ActMode::stochastic);
    }
    Expected<Step<S>> s = env.step(rescale_action<A>(a, low, high));
    if (!s) {
      return fail(s.error().code, "training step " + std::to_string(step) + ": " + s.error().detail);
    }
    buffer.add(obs, a, static_cast<float>(s->reward), s->observation, s->terminated);  // done = terminated
    obs = s->observation;
    episode.episode_return += s->reward;
    ++episode.length;
    if (s->terminated || s->truncated) {
      episode.step = step + 1;
      ++summary.episodes;
      if (callbacks.on_episode) callbacks.on_episode(episode);
      episode = {};
      obs = env.reset(reset_seeds.next_u64());
    }
    if (step >= options.start_steps && buffer.size() >= std::size_t(agent.options().batch_size)) {
      for (int u = 0; u < options.updates_per_step; ++u) {
        buffer.sample(sampling, batch);
        const UpdateStats stats = agent.update(batch);
        ++summary.updates;
        if (callbacks.on_update && summary.updates % options.log_interval == 0) callbacks.on_update(step + 1, stats);
      }
    }
    if (options.eval_interval > 0 && (step + 1) % options.eval_interval == 0 && step + 1 < options.total_steps) {
      Expected<EvalRecord> e = evaluate(agent, eval_env, options.eval_episodes, eval_seeds);
      if (!e) return Unexpected<Error>(e.error());
      e->step = step + 1;
      if (callbacks.on_eval) callbacks.on_eval(*e);
    }
  }
  summary.steps = options.total_steps;
  Expected<EvalRecord> e = evaluate(agent, eval_env, options.eval_episodes, eval_seeds);
  if (!e) return Unexpected<Error>(e.error());
  e->step = options.total_steps;
  summary.final_eval = *e;
  if (callbacks.on_eval) callbacks.on_eval(*e);
  return summary;
}

}  // namespace sac::rl
