// The SAC agent: one file, the update in the tutorial's order with each equation beside its code.
//   1. y = r + gamma (1 - d) (min_i Q'_i(s', a') - alpha log pi(a'|s')),  a' ~ pi(.|s')
//   2. L_Q = mean((Q1(s, a) - y)^2) + mean((Q2(s, a) - y)^2);  Adam step on both critics
//   3. L_pi = mean(alpha log pi(a~|s) - min_i Q_i(s, a~)),  a~ ~ pi(.|s) (reparameterised);
//      the gradient flows through the (just updated) critics without computing their weight gradients
//   4. L_alpha = -mean(log_alpha (log pi(a~|s) + H_target));  Adam step on log_alpha
//   5. theta'_i <- tau theta_i + (1 - tau) theta'_i
// update() runs step 5 for each critic right after its Adam step in step 2 (critic_update()): the
// targets are read only in step 1, so the bits are those of the order above (a test checks
// update() against the steps called one by one). That lets Q1's and Q2's whole step 2 and 5 run
// on two cores at once with threads = 2.
// Where the well-known implementations differ, we follow the tutorial:
// - the alpha loss multiplies log_alpha (tutorial, SB3); the SAC paper and CleanRL write it with
//   alpha (CleanRL: -(log_alpha.exp() * (log_pi + H)).mean()), which rescales its gradient by alpha.
// - log_std is clamped to [-20, 2] (tutorial, SB3's LOG_STD_MIN/MAX); CleanRL squashes it with tanh
//   into [-5, 2]. Both bounds are options (SacOptions::policy).
// - alpha in steps 1 and 3 is the value before this update's step 4 (tutorial, CleanRL, SB3).
module;
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <utility>

export module sac.rl:agent;

import sac.core;
import sac.nn;
import :environment;
import :policy;
import :critic;
import :options;
import :replay_buffer;

export namespace sac::rl {

/// Whether act() samples from pi or returns its mean action.
enum class ActMode : std::uint8_t {
  stochastic,     ///< a ~ pi(.|s): exploration during training
  deterministic,  ///< a = tanh(mu(s)): evaluation
};

/// What one update measured (the tutorial's metrics and a few more).
struct UpdateStats {
  double critic_loss = 0;  ///< L_Q = mean((Q1 - y)^2) + mean((Q2 - y)^2)
  double actor_loss = 0;   ///< L_pi = mean(alpha log pi - min Q) (Td3Agent: the last L_mu = -mean Q1(s, mu(s)))
  double alpha_loss = 0;   ///< L_alpha (0 when alpha is fixed, and for Td3Agent)
  double alpha = 0;        ///< alpha after the update (0 for Td3Agent)
  double entropy = 0;      ///< -mean(log pi(a~|s)), an estimate of the policy's entropy (0 for Td3Agent)
  double mean_q = 0;       ///< mean of Q1(s, a) over the batch
};

/// Soft Actor-Critic for S-dimensional states and A-dimensional actions in [-1, 1]^A.
template <int S, int A, class H = nn::Hidden<256, 256>, class Scalar = float>
class Agent {
 public:
  using Policy = SquashedGaussianPolicy<S, A, H, Scalar>;  ///< pi
  using Critic = TwinCritic<S, A, H, Scalar>;              ///< Q1, Q2
  using Batch = TransitionBatch<S, A, Scalar>;             ///< what update() reads
  using HiddenLayers = H;                                  ///< the hidden layer sizes of every network
  static constexpr int state_size = S;                     ///< dim(S)
  static constexpr int action_size = A;                    ///< dim(A)

  /// An agent for `options` (validated first: an invalid field is an Error) seeded with `seed`;
  /// an out_of_memory Error when its networks and batch workspaces cannot be allocated.
  static Expected<Agent> create(const SacOptions& options, std::uint64_t seed) {
    if (Expected<void> valid = options.validate(); !valid) return Unexpected<Error>(valid.error());
    return catching_bad_alloc("the agent's networks and workspaces for batch_size " + std::to_string(options.batch_size),
                              [&] { return Agent(options, seed); });
  }

  /// An observation of another size than S: refused at compile time, naming the mismatch
  /// (without this overload, its conversion to Observation<S> fails with Eigen's message).
  template <int N>
    requires(N != S)
  Action<A> act(const Observation<N>&, ActMode) {
    static_assert(N == S, "SAC_ACT_OBSERVATION_SIZE_MISMATCH: Agent::act takes observations of the agent's state size S");
    return {};
  }
  /// One action for one observation; allocation-free. An observation with NaN or Inf gives NaN
  /// and changes nothing (the training loop and evaluate() refuse one before it reaches act).
  Action<A> act(const Observation<S>& observation, ActMode mode) {
    expects(!policy_.network().moved_from(), "Agent::act: the agent was moved from (its networks went with it)");
    nn::Vector<S, Scalar> s = observation.template cast<Scalar>();
    if (mode == ActMode::deterministic) {
      return policy_.deterministic(s).col(0).template cast<float>();
    }
    policy_.sample(s, rng_);
    return policy_.actions().col(0).template cast<float>();
  }

  /// One gradient step on every network from `batch` (size options().batch_size); allocation-free.
  UpdateStats update(const Batch& batch) {
    expects(!policy_.network().moved_from(), "Agent::update: the agent was moved from (its networks went with it)");
    expects(batch.size() == options_.batch_size, "Agent::update: the batch size differs from options.batch_size");
    UpdateStats stats;
    // With a wide policy on two cores, a' ~ pi(.|s') for step 1 and a~ ~ pi(.|s) for step 3 are
    // drawn at once, one per core: pi changes only at step 3's Adam step, so these are the
    // tutorial's two samples (the same draws and bits).
    const bool pair = policy_runner() != nullptr;
    if (pair) {
      policy_.sample_pair(batch.states(), batch.next_states(), rng_, &runner_);
      target_from(batch, policy_.next_actions(), policy_.next_log_probs());    // step 1
    } else {
      compute_target(batch);                                                   // step 1
    }
    stats.critic_loss = critic_update(batch, &stats.mean_q);                   // steps 2 and 5
    stats.actor_loss = pair ? actor_loss_from_sample(batch) : actor_loss_backward(batch);  // step 3
    actor_step();
    stats.entropy = -double(policy_.log_probs().mean());
    stats.alpha_loss = temperature_step();                              // step 4
    stats.alpha = double(alpha_);
    return stats;
  }

  /// Steps 2 and 5 for each critic in turn (at once with two threads): Q_i(s, a), L_i =
  /// mean((Q_i - y)^2), dL_i/dQ_i = 2 (Q_i - y) / B, backward, Adam step, then
  /// theta'_i <- tau theta_i + (1 - tau) theta'_i. The same bits as critic_loss_backward(),
  /// critic_step() and polyak_update(). Returns L_Q = L_1 + L_2; writes mean(Q1) to `mean_q` if given.
  Scalar critic_update(const Batch& batch, double* mean_q = nullptr) {
    const nn::Index b = batch.size();
    const typename nn::Adam<Scalar>::StepCoefficients c = critic_adam_.begin_step();
    const Scalar tau = Scalar(options_.tau);
    if (critic_.splits_single(&runner_)) {  // one wide critic on two threads: its own work split
      const Scalar loss = critic_.single_update(batch.states(), batch.actions(), target_values(), work1(b), critic_adam_, c,
                                                &target_, tau, &runner_);  // step 2, then step 5
      if (mean_q != nullptr) *mean_q = double(critic_.q1().mean());
      return loss;
    }
    const nn::ConstBatchMap<S + A, Scalar> x = critic_.load_input(batch.states(), batch.actions());
    Scalar loss[2] = {0, 0};
    critic_.each([&](typename Critic::Network& q, int i) {
      nn::BatchMap<1, Scalar> g = i == 0 ? work1(b) : work2(b);
      loss[i] = mse_gradient(q.forward(x), target_values(), g);
      q.backward(g);
      critic_adam_.apply(c, std::size_t(i) * Critic::Network::parameter_count, q.parameters(), q.gradients());
      nn::polyak_update(target_.network(i).parameters(), std::as_const(q).parameters(), tau);  // step 5
    }, &runner_);
    if (mean_q != nullptr) *mean_q = double(critic_.q1().mean());
    return loss[0] + loss[1];
  }

  // --- The update's pieces, public so that tests can check each gradient. -----------------

  /// Step 1: y = r + gamma (1 - d) (min(Q1'(s', a'), Q2'(s', a')) - alpha log pi(a'|s')), a' ~ pi(.|s').
  void compute_target(const Batch& batch) {
    policy_.sample(batch.next_states(), rng_, policy_runner());
    target_from(batch, policy_.actions(), policy_.log_probs());
  }
  /// Step 2 without the optimiser: returns L_Q = mean((Q1 - y)^2) + mean((Q2 - y)^2) and stores
  /// dL_Q/dtheta in the critics (dL/dQ_i = 2 (Q_i - y) / B). Writes mean(Q1) to `mean_q` if given.
  Scalar critic_loss_backward(const Batch& batch, double* mean_q = nullptr) {
    critic_.forward(batch.states(), batch.actions(), &runner_);
    const nn::Index b = batch.size();
    nn::BatchMap<1, Scalar> g1 = work1(b), g2 = work2(b);
    Scalar loss = mse_gradient(critic_.q1(), target_values(), g1);
    if (critic_.twin()) loss += mse_gradient(critic_.q2(), target_values(), g2);
    if (mean_q != nullptr) *mean_q = double(critic_.q1().mean());
    critic_.backward(g1, g2, &runner_);
    return loss;
  }
  /// Step 2's optimiser: one Adam step on the critics' parameters.
  void critic_step() { critic_.adam_step(critic_adam_); }
  /// Step 3 without the optimiser: samples a~ ~ pi(.|s), returns L_pi = mean(alpha log pi(a~|s) -
  /// min Q(s, a~)) and stores dL_pi/dphi in the policy. The critics' weight gradients are not touched.
  Scalar actor_loss_backward(const Batch& batch) {
    policy_.sample(batch.states(), rng_, policy_runner());
    return actor_loss_from_sample(batch);
  }
  /// Step 3's optimiser: one Adam step on the policy's parameters.
  void actor_step() {
    // Two halves of the parameters, at once with two threads (each element's step is its own).
    const typename nn::Adam<Scalar>::StepCoefficients c = actor_adam_.begin_step();
    const std::span<Scalar> p = policy_.network().parameters();
    const std::span<const Scalar> g = policy_.network().gradients();
    const std::size_t half = p.size() / 2;
    if (policy_runner() != nullptr) {
      runner_.run([&] { actor_adam_.apply(c, 0, p.first(half), g.first(half)); },
                  [&] { actor_adam_.apply(c, half, p.subspan(half), g.subspan(half)); });
    } else {
      actor_adam_.apply(c, 0, p.first(half), g.first(half));
      actor_adam_.apply(c, half, p.subspan(half), g.subspan(half));
    }
  }
  /// Step 4: with alpha tuned, L_alpha = -mean(log_alpha (log pi + H_target)), so
  /// dL/dlog_alpha = -mean(log pi + H_target); one Adam step, then alpha = exp(log_alpha). Returns L_alpha.
  Scalar temperature_step() {
    if (options_.alpha_mode == AlphaMode::fixed) return Scalar(0);
    const Scalar mean_log_prob_plus_h = policy_.log_probs().mean() + target_entropy_;
    const Scalar loss = -log_alpha_[0] * mean_log_prob_plus_h;
    const Scalar grad[1] = {-mean_log_prob_plus_h};
    alpha_adam_.step(std::span<Scalar>(log_alpha_, 1), std::span<const Scalar>(grad, 1));
    alpha_ = std::exp(log_alpha_[0]);
    return loss;
  }

  // --- State. -------------------------------------------------------------------------------

  /// The validated options.
  [[nodiscard]] const SacOptions& options() const noexcept { return options_; }
  /// The temperature alpha now.
  [[nodiscard]] Scalar alpha() const noexcept { return alpha_; }
  /// log alpha now (the tuned parameter).
  [[nodiscard]] Scalar log_alpha() const noexcept { return log_alpha_[0]; }
  /// H_target.
  [[nodiscard]] Scalar target_entropy() const noexcept { return target_entropy_; }
  /// pi.
  [[nodiscard]] Policy& policy() noexcept { return policy_; }
  /// pi.
  [[nodiscard]] const Policy& policy() const noexcept { return policy_; }
  /// Q1, Q2.
  [[nodiscard]] Critic& critic() noexcept { return critic_; }
  /// Q1, Q2.
  [[nodiscard]] const Critic& critic() const noexcept { return critic_; }
  /// Q1', Q2'.
  [[nodiscard]] Critic& target_critic() noexcept { return target_; }
  /// Q1', Q2'.
  [[nodiscard]] const Critic& target_critic() const noexcept { return target_; }
  /// The policy's optimiser.
  [[nodiscard]] nn::Adam<Scalar>& actor_optimizer() noexcept { return actor_adam_; }
  /// The critics' optimiser.
  [[nodiscard]] nn::Adam<Scalar>& critic_optimizer() noexcept { return critic_adam_; }
  /// log_alpha's optimiser.
  [[nodiscard]] nn::Adam<Scalar>& alpha_optimizer() noexcept { return alpha_adam_; }
  /// The policy's optimiser.
  [[nodiscard]] const nn::Adam<Scalar>& actor_optimizer() const noexcept { return actor_adam_; }
  /// The critics' optimiser.
  [[nodiscard]] const nn::Adam<Scalar>& critic_optimizer() const noexcept { return critic_adam_; }
  /// log_alpha's optimiser.
  [[nodiscard]] const nn::Adam<Scalar>& alpha_optimizer() const noexcept { return alpha_adam_; }
  /// The generator behind every sample the agent draws (act and update).
  [[nodiscard]] Rng& rng() noexcept { return rng_; }
  /// The generator behind every sample the agent draws.
  [[nodiscard]] const Rng& rng() const noexcept { return rng_; }
  /// Sets log_alpha (and alpha = exp(log_alpha)), e.g. when loading a checkpoint.
  void set_log_alpha(Scalar value) {
    log_alpha_[0] = value;
    if (options_.alpha_mode == AlphaMode::automatic) alpha_ = std::exp(value);
  }
  /// The target y of the last compute_target(), 1 x B.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> target_values() const {
    return nn::batch_map<1>(y_.data(), nn::Index(options_.batch_size));
  }

 private:
  // The runner for the policy's own work (the columns of its forwards, its backward's weight
  // gradients, its Adam step): both cores only for wide policies. A small one stays on this
  // thread, where its weights and activations live: at hidden 64 moving them between the cores
  // costs more than the halved arithmetic saves (docs/benchmarks.md). Same bits either way.
  PairRunner* policy_runner() noexcept { return spread_policy && runner_.threads() == 2 ? &runner_ : nullptr; }
  static constexpr bool spread_policy = Policy::Network::macs_per_sample >= 16384;

  // Step 1 from a' ~ pi(.|s') and log pi(a'|s'): y = r + gamma (1 - d) (min(Q1', Q2') - alpha log pi').
  template <class AP, class LP>
  void target_from(const Batch& batch, const AP& next_actions, const LP& next_log_probs) {
    target_.forward(batch.next_states(), next_actions, &runner_);
    nn::BatchMap<1, Scalar> y = target_y();
    const Scalar gamma = Scalar(options_.gamma);
    for (nn::Index i = 0; i < batch.size(); ++i) {
      const Scalar q_next = min_q(target_.q1()(0, i), target_.q2()(0, i));
      const Scalar soft_value = q_next - alpha_ * next_log_probs(0, i);
      y(0, i) = batch.rewards()(0, i) + gamma * (Scalar(1) - batch.dones()(0, i)) * soft_value;
    }
  }
  // Step 3 from the policy's last sample a~ ~ pi(.|s): L_pi and its gradient in the policy.
  Scalar actor_loss_from_sample(const Batch& batch) {
    critic_.forward(batch.states(), policy_.actions(), &runner_);
    const nn::Index b = batch.size();
    nn::BatchMap<1, Scalar> g_min = work1(b), g_log_prob = work3(b);
    const Scalar inv_b = Scalar(1) / Scalar(b);
    Scalar loss = 0;
    for (nn::Index i = 0; i < b; ++i) {
      const Scalar q1 = critic_.q1()(0, i), q2 = critic_.q2()(0, i);
      loss += alpha_ * policy_.log_probs()(0, i) - min_q(q1, q2);
      g_min(0, i) = -inv_b;                // dL/dmin(Q1, Q2)
      g_log_prob(0, i) = alpha_ * inv_b;   // dL/dlog pi
    }
    nn::BatchMap<A, Scalar> g_action = nn::batch_map<A>(grad_action_.data(), b);
    // dL/da~ = -d min Q/da~, through the smaller critic of each column (half through each on a tie)
    critic_.backward_min_actions(g_min, g_action, &runner_);
    policy_.backward(g_action, g_log_prob, policy_runner());
    return loss * inv_b;
  }

  // Streams of one seed: 0 initialises the networks, 1 draws every sample of act and update.
  Agent(const SacOptions& options, std::uint64_t seed)
      : options_(options),
        init_rng_(seed, 0),
        policy_(init_rng_, max_batch(options), options.policy),
        critic_(init_rng_, max_batch(options), options.twin_critics),
        target_(critic_),  // deep copy: the targets start equal to the critics
        actor_adam_(Policy::Network::parameter_count, adam(options, options.actor_lr)),
        critic_adam_(critic_.parameter_count(), adam(options, options.critic_lr)),
        alpha_adam_(1, adam(options, options.alpha_lr)),
        rng_(seed, 1),
        y_(std::size_t(options.batch_size)),
        work1_(std::size_t(options.batch_size)),
        work2_(std::size_t(options.batch_size)),
        work3_(std::size_t(options.batch_size)),
        grad_action_(std::size_t(A) * std::size_t(options.batch_size)),
        runner_(options.threads) {
    target_entropy_ = Scalar(options.target_entropy.value_or(-double(A)));  // H_target = -dim(A)
    log_alpha_[0] = Scalar(options.initial_log_alpha);
    alpha_ = options.alpha_mode == AlphaMode::automatic ? std::exp(log_alpha_[0]) : Scalar(options.alpha);
    policy_.network().set_products(options.products);
    critic_.set_products(options.products);
    target_.set_products(options.products);
  }
  static nn::Index max_batch(const SacOptions& o) { return nn::Index(o.batch_size); }
  static nn::AdamOptions adam(const SacOptions& o, double lr) {
    return {.lr = lr, .beta1 = o.adam_beta1, .beta2 = o.adam_beta2, .eps = o.adam_eps};
  }
  nn::BatchMap<1, Scalar> target_y() { return nn::batch_map<1>(y_.data(), nn::Index(options_.batch_size)); }
  nn::BatchMap<1, Scalar> work1(nn::Index b) { return nn::batch_map<1>(work1_.data(), b); }
  nn::BatchMap<1, Scalar> work2(nn::Index b) { return nn::batch_map<1>(work2_.data(), b); }
  nn::BatchMap<1, Scalar> work3(nn::Index b) { return nn::batch_map<1>(work3_.data(), b); }

  SacOptions options_;
  Rng init_rng_;
  Policy policy_;
  Critic critic_;
  Critic target_;
  nn::Adam<Scalar> actor_adam_;
  nn::Adam<Scalar> critic_adam_;
  nn::Adam<Scalar> alpha_adam_;
  Rng rng_;
  Scalar log_alpha_[1] = {0};
  Scalar alpha_ = 1;
  Scalar target_entropy_ = -Scalar(A);
  AlignedBuffer<Scalar> y_, work1_, work2_, work3_, grad_action_;
  PairRunner runner_;  // Q1 and Q2 at once when options.threads == 2
};

}  // namespace sac::rl
