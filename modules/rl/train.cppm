// The training loop of the tutorial's train_sac, generic over any Environment: start_steps
// uniform random actions, then the policy's; actions rescaled to the task's bounds and stored in
// the policy's [-1, 1] space; `terminated` (never `truncated`) stored as done, so the target
// bootstraps through time limits; updates_per_step gradient steps per environment step once the
// buffer holds a batch; periodic evaluation of the deterministic policy on a separate task
// instance with its own seed stream. The library prints nothing: callbacks receive the records.
// The agent is SAC's Agent or any other TrainableAgent (Td3Agent: TD3 and DDPG); PPO's on-policy
// loop is train_ppo (ppo.cppm), which shares evaluate().
module;
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <concepts>
#include <exception>
#include <functional>
#include <optional>
#include <span>
#include <stop_token>
#include <string>
#include <type_traits>
#include <vector>

export module sac.rl:train;

import sac.core;
import sac.nn;
import :environment;
import :wrappers;
import :replay_buffer;
import :agent;

export namespace sac::rl {

/// What evaluate() needs of an agent: its sizes and act() (every agent here: SAC's Agent, Td3Agent, PpoAgent).
template <class T>
concept ActingAgent = requires(T agent, const Observation<T::state_size>& obs) {
  requires std::same_as<std::remove_cv_t<decltype(T::state_size)>, int>;
  requires std::same_as<std::remove_cv_t<decltype(T::action_size)>, int>;
  { agent.act(obs, ActMode::deterministic) } -> std::same_as<Action<T::action_size>>;
};

/// What the off-policy loop needs of an agent: an ActingAgent with update() from a replay batch and
/// options().batch_size (SAC's Agent and Td3Agent are two).
template <class T>
concept TrainableAgent = ActingAgent<T> && requires(T agent, const typename T::Batch& batch) {
  typename T::HiddenLayers;
  { agent.update(batch) } -> std::same_as<UpdateStats>;
  { agent.options().batch_size } -> std::convertible_to<int>;
};

/// The longest evaluation episode evaluate() runs by default: a task that never ends an episode
/// (no TimeLimit) is an Error after this many steps instead of a loop without end.
inline constexpr long long default_max_eval_episode_steps = 1'000'000;

/// The loop's settings; defaults are the tutorial's train_sac.
struct TrainOptions {
  long long total_steps = 20000;        ///< environment steps (the tutorial's exercise 1: 20k on Pendulum)
  long long start_steps = 5000;         ///< uniform random actions first (tutorial)
  int updates_per_step = 1;             ///< gradient steps per environment step (update-to-data ratio)
  std::size_t buffer_capacity = 1'000'000;  ///< replay capacity (tutorial)
  long long eval_interval = 0;          ///< evaluate every this many steps (0: only at the end)
  int eval_episodes = 10;               ///< episodes per evaluation
  long long eval_max_episode_steps = default_max_eval_episode_steps;  ///< an evaluation episode longer than this is an Error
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
    if (eval_max_episode_steps < 1) return bad("eval_max_episode_steps must be >= 1");
    if (log_interval < 1) return bad("log_interval must be >= 1");
    return ok();
  }
  /// validate(), then that the replay buffer holds one batch of `batch_size` (the agent's): the
  /// loop updates once the buffer has a batch, so a smaller buffer would never train.
  [[nodiscard]] Expected<void> validate_with(int batch_size) const {
    if (Expected<void> valid = validate(); !valid) return valid;
    if (batch_size >= 1 && buffer_capacity < std::size_t(batch_size)) {
      return fail(ErrorCode::invalid_options, "buffer_capacity (" + std::to_string(buffer_capacity) + ") must hold one batch (batch_size " +
                                                  std::to_string(batch_size) + "): no update would ever run");
    }
    return ok();
  }
};

/// One finished training episode.
struct EpisodeRecord {
  long long step = 0;          ///< environment steps done when it ended
  double episode_return = 0;   ///< sum of rewards
  long long length = 0;        ///< steps in the episode (an episode without end may pass int's range)
};
/// One evaluation of the deterministic policy.
struct EvalRecord {
  long long step = 0;     ///< environment steps done
  double mean_return = 0; ///< mean over the episodes
  double std_return = 0;  ///< population standard deviation over the episodes
  double success_rate = 0;  ///< fraction of episodes that ended with terminated = true
};
/// Called as training goes; any may be empty. One that throws ends Trainer::run with its step
/// half done: the Trainer then refuses to run or be saved until a checkpoint is loaded into it.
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
  bool stopped = false;      ///< a stop request ended the steps before total_steps
};

/// Runs `episodes` episodes of the deterministic policy on `env` (resets seeded from `seeds`);
/// fewer than one is an invalid_argument Error (the mean of none is not a number), and so are
/// action bounds that actions cannot be rescaled to (unusable_action_bounds). A task error,
/// and a NaN or Inf observation, reward or action (non_finite), is an Error naming the episode
/// and step (a finite reward beyond float's range is summed: evaluation stores nothing). An
/// episode that has not ended after `max_episode_steps` steps is an invalid_argument Error: the
/// task has no time limit.
template <Environment E, ActingAgent Ag>
Expected<EvalRecord> evaluate(Ag& agent, E& env, int episodes, Rng& seeds, long long max_episode_steps = default_max_eval_episode_steps) {
  constexpr int S = Ag::state_size, A = Ag::action_size;
  if constexpr (!require_environment_fits<E, S, A>()) {
    return fail(ErrorCode::mismatch, "evaluate: the task's sizes are not the agent's");  // (the build stops above)
  } else {
    if (episodes < 1) return fail(ErrorCode::invalid_argument, "evaluate: episodes must be >= 1, not " + std::to_string(episodes));
    if (max_episode_steps < 1) {
      return fail(ErrorCode::invalid_argument, "evaluate: max_episode_steps must be >= 1, not " + std::to_string(max_episode_steps));
    }
    const Action<A> low = env.action_low(), high = env.action_high();
    if (std::optional<std::string> bad = unusable_action_bounds<A>(low, high)) {
      return fail(ErrorCode::invalid_argument, "evaluate: the task's " + *bad);
    }
    double sum = 0, sum_sq = 0;
    int successes = 0;
    for (int k = 0; k < episodes; ++k) {
      Observation<S> obs = env.reset(seeds.next_u64());
      double ret = 0;
      const auto refuse = [&](ErrorCode code, long long t, const std::string& what) {
        return fail(code, "evaluation episode " + std::to_string(k) + ", step " + std::to_string(t) + ": " + what);
      };
      if (std::optional<std::string> bad = non_finite_entry<S>(obs, "observation")) {
        return refuse(ErrorCode::non_finite, 0, "the task's reset " + *bad);
      }
      for (long long t = 0;; ++t) {
        if (t == max_episode_steps) {
          return fail(ErrorCode::invalid_argument, "evaluation episode " + std::to_string(k) + " did not end within " + std::to_string(t) +
                                                       " steps: the task has no time limit (wrap it in TimeLimit), or raise the limit");
        }
        const Action<A> a = agent.act(obs, ActMode::deterministic);
        if (std::optional<std::string> bad = non_finite_entry<A>(a, "action")) {
          return refuse(ErrorCode::non_finite, t, "the policy's " + *bad + " (the agent's parameters are not finite, or overflow)");
        }
        Expected<Step<S>> s = env.step(rescale_action<A>(a, low, high));
        if (!s) return refuse(s.error().code, t, s.error().detail);
        std::optional<std::string> bad = non_finite_entry<S>(s->observation, "observation");
        if (!bad) bad = non_finite_value({{"reward", s->reward}});
        if (bad) return refuse(ErrorCode::non_finite, t, "the task's " + *bad);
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
}

/// A task whose mid-episode state can be saved and restored exactly (for exact resume).
template <class E>
concept StatefulEnvironment = Environment<E> && requires(E env, const E& cenv, std::span<const double> state) {
  { cenv.save_state() } -> std::same_as<std::vector<double>>;
  { env.load_state(state) } -> std::same_as<Expected<void>>;
};

/// The training loop as an object: every piece of its state (replay buffer, the four seed
/// streams, counters, the episode in progress) lives here, so it can be checkpointed and resumed
/// exactly. `train()` below is the one-call form. AgentT is SAC's Agent<S, A, H> unless given
/// (Td3Agent<S, A, H>: TD3 and DDPG); save_checkpoint and load_checkpoint take either.
template <Environment E, int S, int A, class H, class AgentT = Agent<S, A, H>>
class Trainer {
 public:
  using AgentType = AgentT;  ///< the agent it trains
  static_assert(TrainableAgent<AgentT>, "SAC_TRAINER_NEEDS_A_TRAINABLE_AGENT: AgentT must have act(), update() and options()");
  static_assert(AgentT::state_size == S && AgentT::action_size == A,
                "SAC_TRAINER_AGENT_SIZE_MISMATCH: the agent's state and action sizes must be the Trainer's S and A");

  /// A trainer for `agent` on `env`, evaluating on `eval_env` (all three must outlive it);
  /// precondition: options.validate_with(agent's batch_size) succeeds (make_trainer returns an
  /// Expected instead, and an allocation failure of the replay buffer as an Error).
  Trainer(AgentType& agent, E& env, E& eval_env, const TrainOptions& options)
      : agent_(&agent),
        env_(&env),
        eval_env_(&eval_env),
        options_(options),
        // Independent streams of one seed: 0 resets, 1 random actions, 2 replay sampling, 3 evaluation.
        reset_seeds_(options.seed, 0),
        random_actions_(options.seed, 1),
        sampling_(options.seed, 2),
        eval_seeds_(options.seed, 3),
        buffer_(options.buffer_capacity),
        batch_(agent.options().batch_size) {
    (void)require_environment_fits<E, S, A>();  // a Trainer made directly: a mismatch named first
    expects(options.validate_with(agent.options().batch_size).has_value(), "Trainer: invalid TrainOptions (validate_with them first)");
  }
  /// Not copyable: a copy would drive the same agent and tasks as the original (it holds them by
  /// reference) from a second loop state, and copy the whole replay buffer. Movable (make_trainer
  /// returns it), after which only the new one runs.
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;
  Trainer(Trainer&&) noexcept = default;              ///< takes over the loop; the moved-from one must not run
  Trainer& operator=(Trainer&&) noexcept = default;   ///< takes over the loop; the moved-from one must not run

  /// Runs environment steps until `until` steps are done in total (capped at total_steps).
  /// An environment error stops the run and is returned with the step where it happened. So is,
  /// as a non_finite Error, what cannot be learnt from: a task's observation or reward that is
  /// NaN or Inf (or a reward beyond float's range), never stored in the buffer; and a training
  /// that diverged, a policy action or an update's measure (UpdateStats) that is NaN or Inf. The
  /// agent is then no longer finite: go back to the last checkpoint. Action bounds that actions
  /// cannot be rescaled to (unusable_action_bounds) are an invalid_argument Error before a step.
  /// A run may go in pieces (run(k), then run(n)): the same bits as run(n). A stop requested on
  /// `stop` (from a callback, another thread or a signal's watcher) ends the run before its next
  /// step, with no Error: steps() says where, and a later run() goes on in the same bits.
  /// An exception from a callback or the task leaves run() with its step half done (stored, say,
  /// but not counted): from then on run() is an invalid_state Error, and so is save_checkpoint,
  /// until load_checkpoint (set_loop_state) puts a whole state back.
  /// Precondition: not moved from.
  Expected<void> run(long long until, const TrainCallbacks& callbacks = {}, std::stop_token stop = {}) {
    expects(buffer_.capacity() > 0, "Trainer::run: the Trainer was moved from (its replay buffer went with it)");
    if (Expected<void> whole = not_torn("run"); !whole) return whole;
    const TornIfThrown guard{*this};
    const Action<A> low = env_->action_low(), high = env_->action_high();
    if (std::optional<std::string> bad = unusable_action_bounds<A>(low, high)) {
      return fail(ErrorCode::invalid_argument, "training: the task's " + *bad);
    }
    if (stop.stop_requested()) return ok();
    if (!started_) {
      if (Expected<void> r = reset_task(step_); !r) return r;
      started_ = true;
    }
    until = until < options_.total_steps ? until : options_.total_steps;
    for (; step_ < until && !stop.stop_requested(); ++step_) {
      Action<A> a;  // policy space [-1, 1]
      if (step_ < options_.start_steps) {
        for (int j = 0; j < A; ++j) a[j] = random_actions_.uniform(-1.0f, 1.0f);
      } else {
        a = agent_->act(obs_, ActMode::stochastic);
        if (std::optional<std::string> bad = non_finite_entry<A>(a, "action")) {
          return fail(ErrorCode::non_finite, "training step " + std::to_string(step_) + ": the policy's " + *bad +
                                                 ": training diverged (the agent's parameters are no longer finite)");
        }
      }
      Expected<Step<S>> s = env_->step(rescale_action<A>(a, low, high));
      if (!s) return fail(s.error().code, "training step " + std::to_string(step_) + ": " + s.error().detail);
      if (std::optional<std::string> bad = unlearnable_step<S>(*s)) {
        return fail(ErrorCode::non_finite, "training step " + std::to_string(step_) + ": " + *bad + " (not stored)");
      }
      buffer_.add(obs_, a, static_cast<float>(s->reward), s->observation, s->terminated);  // done = terminated
      obs_ = s->observation;
      episode_.episode_return += s->reward;
      ++episode_.length;
      if (s->terminated || s->truncated) {
        episode_.step = step_ + 1;
        ++episodes_;
        if (callbacks.on_episode) callbacks.on_episode(episode_);
        episode_ = {};
        if (Expected<void> r = reset_task(step_ + 1); !r) {
          ++step_;          // this step is done and stored; its updates are not
          started_ = false;  // the next run() resets the task again
          return r;
        }
      }
      if (step_ >= options_.start_steps && buffer_.size() >= std::size_t(agent_->options().batch_size)) {
        for (int u = 0; u < options_.updates_per_step; ++u) {
          buffer_.sample(sampling_, batch_);
          const UpdateStats stats = agent_->update(batch_);
          ++updates_;
          if (std::optional<std::string> bad = non_finite_value({{"critic_loss", stats.critic_loss}, {"actor_loss", stats.actor_loss},
                                                                 {"alpha_loss", stats.alpha_loss}, {"alpha", stats.alpha},
                                                                 {"entropy", stats.entropy}, {"mean_q", stats.mean_q}})) {
            const long long step = step_++;  // this step is done and stored, as steps() then says
            return fail(ErrorCode::non_finite, "training step " + std::to_string(step) + ", update " + std::to_string(updates_) +
                                                   ": " + *bad + ": training diverged (lower the learning rates, or scale the rewards)");
          }
          if (callbacks.on_update && updates_ % options_.log_interval == 0) callbacks.on_update(step_ + 1, stats);
        }
      }
      if (options_.eval_interval > 0 && (step_ + 1) % options_.eval_interval == 0 && step_ + 1 < options_.total_steps) {
        Expected<EvalRecord> e = evaluate(*agent_, *eval_env_, options_.eval_episodes, eval_seeds_, options_.eval_max_episode_steps);
        if (!e) return Unexpected<Error>(e.error());
        e->step = step_ + 1;
        if (callbacks.on_eval) callbacks.on_eval(*e);
      }
    }
    return ok();
  }
  /// Evaluates the deterministic policy now (options().eval_episodes episodes). An exception from
  /// the task leaves the evaluation seeds half drawn, as run() leaves a step (torn_step()).
  Expected<EvalRecord> evaluate_now() {
    const TornIfThrown guard{*this};
    Expected<EvalRecord> e = evaluate(*agent_, *eval_env_, options_.eval_episodes, eval_seeds_, options_.eval_max_episode_steps);
    if (e) e->step = step_;
    return e;
  }

  /// The options.
  [[nodiscard]] const TrainOptions& options() const noexcept { return options_; }
  /// Environment steps done.
  [[nodiscard]] long long steps() const noexcept { return step_; }
  /// Gradient steps done.
  [[nodiscard]] long long updates() const noexcept { return updates_; }
  /// Training episodes finished.
  [[nodiscard]] long long episodes() const noexcept { return episodes_; }
  /// The agent.
  [[nodiscard]] AgentType& agent() noexcept { return *agent_; }
  /// The training task.
  [[nodiscard]] E& env() noexcept { return *env_; }
  /// The replay buffer.
  [[nodiscard]] ReplayBuffer<S, A>& buffer() noexcept { return buffer_; }
  /// The replay buffer.
  [[nodiscard]] const ReplayBuffer<S, A>& buffer() const noexcept { return buffer_; }

  /// Everything besides the agent, the buffer and the task that a resume needs.
  struct LoopState {
    long long step = 0, updates = 0, episodes = 0;  ///< counters
    RngState reset_seeds{}, random_actions{}, sampling{}, eval_seeds{};  ///< the four streams
    Observation<S> observation = Observation<S>::Zero();  ///< the current observation
    double episode_return = 0;  ///< return of the episode in progress
    long long episode_length = 0;  ///< length of the episode in progress
    bool started = false;       ///< whether the first reset happened
  };
  /// The step that an exception left half done (run() and save_checkpoint refuse until a
  /// set_loop_state), or nothing.
  [[nodiscard]] std::optional<long long> torn_step() const noexcept {
    return torn_step_ < 0 ? std::nullopt : std::optional<long long>(torn_step_);
  }
  /// An invalid_state Error naming `what` if an exception left a step half done (torn_step()).
  [[nodiscard]] Expected<void> not_torn(const std::string& what) const {
    if (torn_step_ < 0) return ok();
    return fail(ErrorCode::invalid_state, what + ": training step " + std::to_string(torn_step_) +
                                              " was left half done by an exception (from a callback or the task): load a checkpoint into "
                                              "this Trainer, or make a new one");
  }
  /// The loop's state, for checkpoints.
  [[nodiscard]] LoopState loop_state() const {
    return {step_, updates_, episodes_, reset_seeds_.state(), random_actions_.state(), sampling_.state(),
            eval_seeds_.state(), obs_, episode_.episode_return, episode_.length, started_};
  }
  /// Restores a state taken with loop_state() (the buffer and the task are restored separately).
  void set_loop_state(const LoopState& s) {
    step_ = s.step;
    updates_ = s.updates;
    episodes_ = s.episodes;
    reset_seeds_.set_state(s.reset_seeds);
    random_actions_.set_state(s.random_actions);
    sampling_.set_state(s.sampling);
    eval_seeds_.set_state(s.eval_seeds);
    obs_ = s.observation;
    episode_.episode_return = s.episode_return;
    episode_.length = s.episode_length;
    started_ = s.started;
    torn_step_ = -1;  // a whole state again
  }

 private:
  // Marks the step in progress torn when an exception (a callback's, the task's) unwinds through
  // run() or evaluate_now(): what the step had done (a stored transition, a counted episode, an
  // update, drawn seeds) is not undone, so going on would not be the run it was.
  struct TornIfThrown {
    Trainer& trainer;
    int exceptions = std::uncaught_exceptions();
    explicit TornIfThrown(Trainer& t) : trainer(t) {}
    TornIfThrown(const TornIfThrown&) = delete;
    TornIfThrown& operator=(const TornIfThrown&) = delete;
    ~TornIfThrown() {
      if (std::uncaught_exceptions() > exceptions) trainer.torn_step_ = trainer.step_;
    }
  };

  // Resets the training task from the next seed for training step `step`; a first observation that
  // is NaN or Inf is refused (and obs_ keeps the last one).
  Expected<void> reset_task(long long step) {
    const Observation<S> first = env_->reset(reset_seeds_.next_u64());
    if (std::optional<std::string> bad = non_finite_entry<S>(first, "observation")) {
      return fail(ErrorCode::non_finite, "training step " + std::to_string(step) + ": the task's reset " + *bad);
    }
    obs_ = first;
    return ok();
  }

  AgentType* agent_;  // non-owning: the caller owns agent and tasks
  E* env_;
  E* eval_env_;
  TrainOptions options_;
  Rng reset_seeds_, random_actions_, sampling_, eval_seeds_;
  ReplayBuffer<S, A> buffer_;
  typename AgentType::Batch batch_;
  Observation<S> obs_ = Observation<S>::Zero();
  EpisodeRecord episode_;
  long long torn_step_ = -1;  // the step an exception left half done, or -1
  long long step_ = 0, updates_ = 0, episodes_ = 0;
  bool started_ = false;
};

/// The Trainer that trains `agent` on `env`.
template <Environment E, TrainableAgent Ag>
using TrainerFor = Trainer<E, Ag::state_size, Ag::action_size, typename Ag::HiddenLayers, Ag>;

/// A Trainer for `agent` on `env`, evaluating on `eval_env` (all three must outlive it), or the
/// Error that stops it: invalid options, a replay buffer smaller than one batch
/// (TrainOptions::validate_with), or one that cannot be allocated (out_of_memory).
template <Environment E, TrainableAgent Ag>
Expected<TrainerFor<E, Ag>> make_trainer(Ag& agent, E& env, E& eval_env, const TrainOptions& options) {
  if constexpr (!require_environment_fits<E, Ag::state_size, Ag::action_size>()) {
    return fail(ErrorCode::mismatch, "make_trainer: the task's sizes are not the agent's");  // (the build stops above)
  } else {
    if (Expected<void> valid = options.validate_with(agent.options().batch_size); !valid) return Unexpected<Error>(valid.error());
    return catching_bad_alloc("a replay buffer of " + std::to_string(options.buffer_capacity) + " transitions",
                              [&] { return TrainerFor<E, Ag>(agent, env, eval_env, options); });
  }
}

/// Trains `agent` on `env` for options.total_steps steps, evaluating on `eval_env` every
/// eval_interval steps and at the end. make_trainer's errors and environment errors are Errors.
/// A stop requested on `stop` ends the steps early (TrainSummary::stopped); the final evaluation
/// still runs, at the step reached. (A run to be resumed later is a Trainer's, run in pieces.)
template <Environment E, TrainableAgent Ag>
Expected<TrainSummary> train(Ag& agent, E& env, E& eval_env, const TrainOptions& options,
                             const TrainCallbacks& callbacks = {}, std::stop_token stop = {}) {
  if constexpr (!require_environment_fits<E, Ag::state_size, Ag::action_size>()) {
    return fail(ErrorCode::mismatch, "train: the task's sizes are not the agent's");  // (the build stops above)
  } else {
    Expected<TrainerFor<E, Ag>> made = make_trainer(agent, env, eval_env, options);
    if (!made) return Unexpected<Error>(made.error());
    TrainerFor<E, Ag>& trainer = *made;
    if (Expected<void> r = trainer.run(options.total_steps, callbacks, stop); !r) return Unexpected<Error>(r.error());
    Expected<EvalRecord> e = trainer.evaluate_now();
    if (!e) return Unexpected<Error>(e.error());
    if (callbacks.on_eval) callbacks.on_eval(*e);
    TrainSummary summary;
    summary.steps = trainer.steps();
    summary.updates = trainer.updates();
    summary.episodes = trainer.episodes();
    summary.final_eval = *e;
    summary.stopped = trainer.steps() < options.total_steps;
    return summary;
  }
}

}  // namespace sac::rl
