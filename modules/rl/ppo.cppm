// PPO (Schulman et al. 2017), the on-policy column of the tutorial's comparison table (section 5)
// and the other half of its exercise 2 (SAC against PPO in sample efficiency and in wall time per
// step). CleanRL's ppo_continuous_action.py, in its order, with each equation beside its code:
//   rollout: rollout_steps steps of a ~ N(mu(s), sigma^2), sigma = exp(log_std) (a state-free
//     parameter), storing s, a, log pi_old(a|s), V_old(s) and the scaled reward; the task gets
//     clip(a, -1, 1) rescaled to its bounds
//   advantages: delta_t = r_t + gamma (1 - end_t) V(s_t+1) - V(s_t),
//     A_t = delta_t + gamma lambda (1 - end_t) A_t+1 (GAE), R_t = A_t + V(s_t)
//   then `epochs` passes over shuffled minibatches, each one Adam step on
//     r = exp(log pi(a|s) - log pi_old(a|s)), A normalised over the minibatch,
//     L_clip = mean(max(-A r, -A clip(r, 1 - eps, 1 + eps))),
//     L_V = 0.5 mean(max((V - R)^2, (V_old + clip(V - V_old, -eps, eps) - R)^2)),
//     L = L_clip - ent_coef H + vf_coef L_V, gradients scaled to a global norm of at most max_grad_norm,
//   and a learning rate annealed linearly to 0 over the run.
// Observations are normalised by their running mean and variance and clipped to +-10, and rewards are
// divided by the running standard deviation of the discounted return and clipped to +-10
// (Gymnasium's NormalizeObservation and NormalizeReward, as CleanRL wraps its task). One difference
// from CleanRL: a time-limit truncation bootstraps, r_t += gamma V(s_final) (as SB3 does), where
// CleanRL cuts the return as at a real end.
module;
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <numbers>
#include <optional>
#include <span>
#include <stop_token>
#include <string>
#include <utility>
#include <vector>

export module sac.rl:ppo;

import sac.core;
import sac.nn;
import :environment;
import :wrappers;
import :agent;
import :options;
import :normalizer;
import :train;

export namespace sac::rl {

/// Everything a PpoAgent needs to know; defaults are CleanRL's ppo_continuous_action.
struct PpoOptions {
  double lr = 3e-4;                  ///< Adam learning rate at the start (CleanRL)
  bool anneal_lr = true;             ///< lr falls linearly to 0 over the run (train_ppo applies it)
  double gamma = 0.99;               ///< discount
  double gae_lambda = 0.95;          ///< GAE's lambda
  int rollout_steps = 2048;          ///< environment steps per rollout (CleanRL's num_steps, one task)
  int minibatch_size = 64;           ///< samples per gradient step (2048 / 32 minibatches); divides rollout_steps
  int epochs = 10;                   ///< passes over each rollout (CleanRL's update_epochs)
  double clip_coef = 0.2;            ///< the ratio's clip range [1 - eps, 1 + eps] (and V's, when clipped)
  bool clip_value_loss = true;       ///< L_V with the clipped V term (CleanRL's clip_vloss)
  double ent_coef = 0.0;             ///< weight of the entropy bonus
  double vf_coef = 0.5;              ///< weight of L_V
  double max_grad_norm = 0.5;        ///< the global gradient norm is scaled down to this
  double target_kl = 0.0;            ///< stop the epochs when the last minibatch's KL estimate exceeds it (0: never)
  bool normalize_advantages = true;  ///< A normalised to mean 0, std 1 over each minibatch
  double initial_log_std = 0.0;      ///< log sigma at the start (CleanRL: zeros)
  bool normalize_observations = true;  ///< running mean and variance of the observations (NormalizeObservation)
  bool normalize_rewards = true;       ///< rewards over the running std of the discounted return (NormalizeReward)
  double observation_clip = 10.0;      ///< normalised observations are clipped to [-c, c]
  double reward_clip = 10.0;           ///< scaled rewards are clipped to [-c, c]
  double adam_beta1 = 0.9;           ///< Adam's beta1 (PyTorch default)
  double adam_beta2 = 0.999;         ///< Adam's beta2 (PyTorch default)
  double adam_eps = 1e-5;            ///< Adam's eps (CleanRL's PPO: 1e-5)

  /// The first invalid field, as an Error whose detail names the field and the constraint.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, what); };
    if (Expected<void> a = validate_adam({{"lr", lr}}, adam_beta1, adam_beta2, adam_eps); !a) return a;
    if (!(gamma >= 0.0 && gamma <= 1.0)) return bad("gamma must be in [0, 1]");
    if (!(gae_lambda >= 0.0 && gae_lambda <= 1.0)) return bad("gae_lambda must be in [0, 1]");
    if (rollout_steps < 1) return bad("rollout_steps must be >= 1");
    if (minibatch_size < 2 || minibatch_size > rollout_steps || rollout_steps % minibatch_size != 0) {
      return bad("minibatch_size must be >= 2 and divide rollout_steps");
    }
    if (epochs < 1) return bad("epochs must be >= 1");
    for (Expected<void> v : {positive_option("clip_coef", clip_coef), non_negative_option("ent_coef", ent_coef),
                             non_negative_option("vf_coef", vf_coef), positive_option("max_grad_norm", max_grad_norm),
                             non_negative_option("target_kl", target_kl)}) {
      if (!v) return v;
    }
    if (!nn::exp_in_float32(initial_log_std)) {
      return bad("initial_log_std must be in [-88.7, 88.7] (sigma = exp(initial_log_std) finite and above 0 in float32)");
    }
    for (Expected<void> v : {positive_option("observation_clip", observation_clip), positive_option("reward_clip", reward_clip)}) {
      if (!v) return v;
    }
    return ok();
  }
};

/// What one PPO update reports (CleanRL's logged values).
struct PpoStats {
  double policy_loss = 0;        ///< L_clip, mean over the minibatches
  double value_loss = 0;         ///< L_V, mean over the minibatches
  double entropy = 0;            ///< H of the Gaussian, sum over action dimensions (before the update's last step)
  double approx_kl = 0;          ///< mean((r - 1) - log r) of the last minibatch (Schulman's k3 estimator)
  double clip_fraction = 0;      ///< fraction of samples with |r - 1| > clip_coef, over all minibatches
  double explained_variance = 0; ///< 1 - var(R - V_old) / var(R) of the rollout
  double learning_rate = 0;      ///< the rate the update used
  int minibatches = 0;           ///< gradient steps taken (fewer than epochs x minibatches if target_kl stopped them)
};

/// One rollout of T steps: what the policy saw and did, and the advantages computed from it.
template <int S, int A, class Scalar = float>
class PpoRollout {
 public:
  /// Storage for `capacity` steps; precondition capacity >= 1.
  explicit PpoRollout(nn::Index capacity)
      : states_(std::size_t(S) * std::size_t(capacity)),
        actions_(std::size_t(A) * std::size_t(capacity)),
        log_probs_(std::size_t(capacity)),
        values_(std::size_t(capacity)),
        rewards_(std::size_t(capacity)),
        ends_(std::size_t(capacity)),
        advantages_(std::size_t(capacity)),
        returns_(std::size_t(capacity)),
        capacity_(capacity) {
    expects(capacity >= 1, "PpoRollout: capacity must be at least 1");
  }
  /// Appends a step: the (normalised) state, the unclipped action, log pi_old(a|s), V_old(s), the
  /// (scaled, bootstrapped) reward, and whether the episode ended after it; precondition: not full.
  void add(const nn::Vector<S, Scalar>& state, const nn::Vector<A, Scalar>& action, Scalar log_prob, Scalar value, Scalar reward,
           bool ended) {
    expects(size_ < capacity_, "PpoRollout::add: the rollout is full");
    nn::batch_map<S>(states_.data(), capacity_).col(size_) = state;
    nn::batch_map<A>(actions_.data(), capacity_).col(size_) = action;
    log_probs_.data()[size_] = log_prob;
    values_.data()[size_] = value;
    rewards_.data()[size_] = reward;
    ends_.data()[size_] = ended ? Scalar(1) : Scalar(0);
    ++size_;
    advantages_ready_ = false;
  }
  /// GAE(lambda) and the returns, given V of the state after the last step; precondition: full.
  ///   delta_t = r_t + gamma (1 - end_t) V_t+1 - V_t,  A_t = delta_t + gamma lambda (1 - end_t) A_t+1,  R_t = A_t + V_t
  void compute_advantages(Scalar last_value, double gamma, double lambda) {
    expects(size_ == capacity_, "PpoRollout::compute_advantages: the rollout must be full");
    const Scalar g = Scalar(gamma), gl = Scalar(gamma * lambda);
    Scalar next_advantage = 0, next_value = last_value;
    for (nn::Index t = size_ - 1; t >= 0; --t) {
      const Scalar live = Scalar(1) - ends_.data()[t];  // 0 after the episode's last step
      const Scalar delta = rewards_.data()[t] + g * live * next_value - values_.data()[t];
      next_advantage = delta + gl * live * next_advantage;
      advantages_.data()[t] = next_advantage;
      returns_.data()[t] = next_advantage + values_.data()[t];
      next_value = values_.data()[t];
    }
    advantages_ready_ = true;
  }
  /// Empties the rollout (the storage stays).
  void clear() noexcept {
    size_ = 0;
    advantages_ready_ = false;
  }
  /// Whether compute_advantages() ran after the last add().
  [[nodiscard]] bool advantages_ready() const noexcept { return advantages_ready_; }

  /// Steps stored.
  [[nodiscard]] nn::Index size() const noexcept { return size_; }
  /// Steps it holds when full.
  [[nodiscard]] nn::Index capacity() const noexcept { return capacity_; }
  /// s, S x T.
  [[nodiscard]] nn::ConstBatchMap<S, Scalar> states() const { return nn::batch_map<S>(states_.data(), size_); }
  /// a, A x T.
  [[nodiscard]] nn::ConstBatchMap<A, Scalar> actions() const { return nn::batch_map<A>(actions_.data(), size_); }
  /// log pi_old(a|s), 1 x T.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> log_probs() const { return nn::batch_map<1>(log_probs_.data(), size_); }
  /// V_old(s), 1 x T.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> values() const { return nn::batch_map<1>(values_.data(), size_); }
  /// r, 1 x T.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> rewards() const { return nn::batch_map<1>(rewards_.data(), size_); }
  /// 1 where the episode ended after the step (terminated or truncated), else 0; 1 x T.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> ends() const { return nn::batch_map<1>(ends_.data(), size_); }
  /// A from compute_advantages(), 1 x T.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> advantages() const { return nn::batch_map<1>(advantages_.data(), size_); }
  /// R = A + V_old from compute_advantages(), 1 x T.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> returns() const { return nn::batch_map<1>(returns_.data(), size_); }

 private:
  AlignedBuffer<Scalar> states_, actions_, log_probs_, values_, rewards_, ends_, advantages_, returns_;
  nn::Index capacity_;
  nn::Index size_ = 0;
  bool advantages_ready_ = false;
};

/// The samples of one gradient step, gathered from a rollout.
template <int S, int A, class Scalar = float>
class PpoMinibatch {
 public:
  /// Storage for `size` samples; precondition size >= 2.
  explicit PpoMinibatch(nn::Index size)
      : states_(std::size_t(S) * std::size_t(size)),
        actions_(std::size_t(A) * std::size_t(size)),
        log_probs_(std::size_t(size)),
        advantages_(std::size_t(size)),
        returns_(std::size_t(size)),
        values_(std::size_t(size)),
        size_(size) {
    expects(size >= 2, "PpoMinibatch: size must be at least 2 (the advantages' std)");
  }
  /// Samples.
  [[nodiscard]] nn::Index size() const noexcept { return size_; }
  /// s, S x m.
  [[nodiscard]] nn::BatchMap<S, Scalar> states() { return nn::batch_map<S>(states_.data(), size_); }
  /// a, A x m.
  [[nodiscard]] nn::BatchMap<A, Scalar> actions() { return nn::batch_map<A>(actions_.data(), size_); }
  /// log pi_old(a|s), 1 x m.
  [[nodiscard]] nn::BatchMap<1, Scalar> log_probs() { return nn::batch_map<1>(log_probs_.data(), size_); }
  /// A (before the minibatch normalisation), 1 x m.
  [[nodiscard]] nn::BatchMap<1, Scalar> advantages() { return nn::batch_map<1>(advantages_.data(), size_); }
  /// R, 1 x m.
  [[nodiscard]] nn::BatchMap<1, Scalar> returns() { return nn::batch_map<1>(returns_.data(), size_); }
  /// V_old(s), 1 x m.
  [[nodiscard]] nn::BatchMap<1, Scalar> values() { return nn::batch_map<1>(values_.data(), size_); }
  /// s, read-only.
  [[nodiscard]] nn::ConstBatchMap<S, Scalar> states() const { return nn::batch_map<S>(states_.data(), size_); }
  /// a, read-only.
  [[nodiscard]] nn::ConstBatchMap<A, Scalar> actions() const { return nn::batch_map<A>(actions_.data(), size_); }
  /// log pi_old, read-only.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> log_probs() const { return nn::batch_map<1>(log_probs_.data(), size_); }
  /// A, read-only.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> advantages() const { return nn::batch_map<1>(advantages_.data(), size_); }
  /// R, read-only.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> returns() const { return nn::batch_map<1>(returns_.data(), size_); }
  /// V_old, read-only.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> values() const { return nn::batch_map<1>(values_.data(), size_); }

 private:
  AlignedBuffer<Scalar> states_, actions_, log_probs_, advantages_, returns_, values_;
  nn::Index size_;
};

/// The terms of one minibatch's loss (loss_backward()).
struct PpoLoss {
  double total = 0;        ///< L = L_clip - ent_coef H + vf_coef L_V
  double policy = 0;       ///< L_clip
  double value = 0;        ///< L_V
  double entropy = 0;      ///< H
  double approx_kl = 0;    ///< mean((r - 1) - log r)
  double clip_fraction = 0;  ///< fraction with |r - 1| > clip_coef
};

/// A policy sample for the rollout: a ~ N(mu(s), sigma^2) (unclipped), log pi(a|s) and V(s).
template <int A, class Scalar>
struct PpoSample {
  nn::Vector<A, Scalar> action;  ///< a, unclipped
  Scalar log_prob;               ///< log pi(a|s)
  Scalar value;                  ///< V(s)
};

/// PPO for S-dimensional states and A-dimensional actions in [-1, 1]^A: a Gaussian policy with
/// mean mu(s) (an MLP with tanh hidden layers) and a state-free log sigma, and a value network V(s).
template <int S, int A, class H = nn::Hidden<64, 64>, class Scalar = float>
class PpoAgent {
 public:
  using Actor = nn::Mlp<S, A, H, Scalar, nn::Tanh>;   ///< mu(s)
  using Critic = nn::Mlp<S, 1, H, Scalar, nn::Tanh>;  ///< V(s)
  using Rollout = PpoRollout<S, A, Scalar>;           ///< what update() reads
  using Minibatch = PpoMinibatch<S, A, Scalar>;       ///< what loss_backward() reads
  using HiddenLayers = H;                             ///< the hidden layer sizes of both networks
  static constexpr int state_size = S;                ///< dim(S)
  static constexpr int action_size = A;               ///< dim(A)
  /// Parameters under the one optimiser: mu's, then log sigma's A, then V's (gradients() has this layout).
  static constexpr std::size_t parameter_count = Actor::parameter_count + std::size_t(A) + Critic::parameter_count;

  /// An agent for `options` (validated first: an invalid field is an Error) seeded with `seed`;
  /// an out_of_memory Error when its networks and workspaces cannot be allocated.
  static Expected<PpoAgent> create(const PpoOptions& options, std::uint64_t seed) {
    if (Expected<void> valid = options.validate(); !valid) return Unexpected<Error>(valid.error());
    return catching_bad_alloc("the agent's networks and workspaces for rollout_steps " + std::to_string(options.rollout_steps),
                              [&] { return PpoAgent(options, seed); });
  }

  // --- Observations. ------------------------------------------------------------------------

  /// Adds a raw observation to the running statistics (when options().normalize_observations).
  void observe(const Observation<S>& raw) {
    if (options_.normalize_observations) observations_.update(raw);
  }
  /// The policy's input for a raw observation: normalised and clipped with the statistics so far
  /// (not updating them), or the observation as it is.
  [[nodiscard]] nn::Vector<S, Scalar> normalize(const Observation<S>& raw) const {
    if (!options_.normalize_observations) return raw.template cast<Scalar>();
    return normalize_observation<Scalar>(observations_, raw, options_.observation_clip);
  }
  /// The running statistics of the observations.
  [[nodiscard]] const RunningMeanStd<S>& observation_statistics() const noexcept { return observations_; }
  /// The running statistics of the observations (restoring a checkpoint).
  [[nodiscard]] RunningMeanStd<S>& observation_statistics() noexcept { return observations_; }

  // --- Acting. ------------------------------------------------------------------------------

  /// An observation of another size than S: refused at compile time, naming the mismatch
  /// (without this overload, its conversion to Observation<S> fails with Eigen's message).
  template <int N>
    requires(N != S)
  Action<A> act(const Observation<N>&, ActMode) {
    static_assert(N == S, "SAC_ACT_OBSERVATION_SIZE_MISMATCH: PpoAgent::act takes observations of the agent's state size S");
    return {};
  }
  /// clip(mu(s), -1, 1), or clip(a, -1, 1) with a ~ N(mu(s), sigma^2) when `mode` is stochastic,
  /// for a raw observation (normalised, the statistics unchanged); allocation-free. A NaN in it
  /// gives NaN and changes nothing; +-Inf acts as any huge value (clipped, or saturating tanh).
  Action<A> act(const Observation<S>& observation, ActMode mode) {
    expects(!actor_.moved_from(), "PpoAgent::act: the agent was moved from (its networks went with it)");
    const nn::Vector<S, Scalar> s = normalize(observation);
    const nn::ConstBatchMap<A, Scalar> mu = actor_.forward(s);
    Action<A> a;
    for (int j = 0; j < A; ++j) {
      Scalar v = mu(j, 0);
      if (mode == ActMode::stochastic) v += std::exp(log_std_.data()[j]) * rng_.normal<Scalar>();
      a[j] = float(clip(v, Scalar(1)));
    }
    return a;
  }
  /// For the rollout, at a normalised state s: a ~ N(mu(s), sigma^2) (unclipped), log pi(a|s), V(s).
  PpoSample<A, Scalar> sample(const nn::Vector<S, Scalar>& s) {
    expects(!actor_.moved_from(), "PpoAgent::sample: the agent was moved from (its networks went with it)");
    const nn::ConstBatchMap<A, Scalar> mu = actor_.forward(s);
    PpoSample<A, Scalar> out;
    for (int j = 0; j < A; ++j) out.action[j] = mu(j, 0) + std::exp(log_std_.data()[j]) * rng_.normal<Scalar>();
    out.log_prob = log_prob(out.action, mu.col(0));
    out.value = value(s);
    return out;
  }
  /// V(s) at a normalised state.
  Scalar value(const nn::Vector<S, Scalar>& s) {
    expects(!critic_.moved_from(), "PpoAgent::value: the agent was moved from (its networks went with it)");
    return critic_.forward(s)(0, 0);
  }
  /// log N(a; mu, sigma^2) summed over the action's dimensions:
  /// sum_j -(a_j - mu_j)^2 / (2 sigma_j^2) - log sigma_j - log sqrt(2 pi)  (torch's Normal.log_prob).
  template <class Mu>
  [[nodiscard]] Scalar log_prob(const nn::Vector<A, Scalar>& a, const nn::MatrixBase<Mu>& mu) const {
    Scalar lp = 0;
    for (int j = 0; j < A; ++j) {
      const Scalar d = a[j] - mu[j], log_sigma = log_std_.data()[j];
      lp += -(d * d) / (Scalar(2) * std::exp(Scalar(2) * log_sigma)) - log_sigma - log_sqrt_2pi;
    }
    return lp;
  }
  /// The Gaussian's entropy, sum_j (1/2 + log sqrt(2 pi) + log sigma_j).
  [[nodiscard]] Scalar entropy() const {
    Scalar h = 0;
    for (int j = 0; j < A; ++j) h += Scalar(0.5) + log_sqrt_2pi + log_std_.data()[j];
    return h;
  }

  // --- Learning. ----------------------------------------------------------------------------

  /// `epochs` passes over the full rollout (its advantages computed) in shuffled minibatches, one
  /// gradient step each; allocation-free.
  PpoStats update(const Rollout& rollout) {
    expects(!actor_.moved_from(), "PpoAgent::update: the agent was moved from (its networks went with it)");
    const nn::Index t = rollout.size(), m = options_.minibatch_size;
    expects(t == nn::Index(options_.rollout_steps), "PpoAgent::update: the rollout must hold options.rollout_steps steps");
    expects(rollout.advantages_ready(), "PpoAgent::update: compute the rollout's advantages first");
    PpoStats stats;
    stats.learning_rate = adam_.options().lr;
    stats.explained_variance = explained_variance(rollout);
    double clipped = 0;
    for (int epoch = 0; epoch < options_.epochs; ++epoch) {
      for (nn::Index i = t - 1; i > 0; --i) {  // Fisher-Yates
        std::swap(order_[std::size_t(i)], order_[shuffle_.below(std::uint64_t(i) + 1)]);
      }
      for (nn::Index start = 0; start < t; start += m) {
        gather(rollout, start);
        const PpoLoss loss = loss_backward(minibatch_);
        step();
        stats.policy_loss += loss.policy;
        stats.value_loss += loss.value;
        stats.entropy = loss.entropy;
        stats.approx_kl = loss.approx_kl;
        clipped += loss.clip_fraction;
        ++stats.minibatches;
      }
      if (options_.target_kl > 0.0 && stats.approx_kl > options_.target_kl) break;
    }
    stats.policy_loss /= stats.minibatches;
    stats.value_loss /= stats.minibatches;
    stats.clip_fraction = clipped / stats.minibatches;
    return stats;
  }

  // --- The update's pieces, public so that tests can check each one. -----------------------

  /// L for one minibatch, and dL/dtheta in gradients() (not yet clipped):
  ///   dL/dlog pi_i = (1/m) dmax/dr_i r_i,  dlog pi/dmu_j = (a_j - mu_j) / sigma_j^2,
  ///   dlog pi/dlog sigma_j = (a_j - mu_j)^2 / sigma_j^2 - 1,  dH/dlog sigma_j = 1,
  ///   dL_V/dV_i = (1/m) (V_i - R_i) (or the clipped term's, where it is the larger),
  /// with torch's subgradients at the kinks (max splits a tie in half; clip passes at its bounds).
  PpoLoss loss_backward(const Minibatch& mb) {
    const nn::Index m = mb.size();
    expects(m <= nn::Index(options_.minibatch_size), "PpoAgent::loss_backward: the minibatch is larger than options.minibatch_size");
    // A normalised over the minibatch with torch's unbiased std: (A - mean) / (std + 1e-8).
    Scalar adv_mean = 0, adv_scale = 1;
    if (options_.normalize_advantages) {
      adv_mean = mb.advantages().mean();
      const Scalar var = (mb.advantages().array() - adv_mean).square().sum() / Scalar(m - 1);
      adv_scale = Scalar(1) / (std::sqrt(var) + Scalar(1e-8));
    }
    const nn::ConstBatchMap<A, Scalar> mu = actor_.forward(mb.states());
    const nn::ConstBatchMap<1, Scalar> v = critic_.forward(mb.states());
    nn::BatchMap<A, Scalar> g_mu = nn::batch_map<A>(grad_mu_.data(), m);
    nn::BatchMap<1, Scalar> g_v = nn::batch_map<1>(grad_v_.data(), m);
    Scalar inv_var[A], d_log_std[A];
    for (int j = 0; j < A; ++j) {
      inv_var[j] = Scalar(1) / std::exp(Scalar(2) * log_std_.data()[j]);
      d_log_std[j] = 0;
    }
    const Scalar eps = Scalar(options_.clip_coef), inv_m = Scalar(1) / Scalar(m), half = Scalar(0.5);
    const Scalar vf = Scalar(options_.vf_coef);
    double pg_sum = 0, v_sum = 0, kl_sum = 0;
    int clipped = 0;
    for (nn::Index i = 0; i < m; ++i) {
      const Scalar adv = (mb.advantages()(0, i) - adv_mean) * adv_scale;
      const Scalar log_ratio = log_prob(mb.actions().col(i), mu.col(i)) - mb.log_probs()(0, i);
      const Scalar r = std::exp(log_ratio);                                // r = pi / pi_old
      const Scalar r_clipped = clip_to(r, Scalar(1) - eps, Scalar(1) + eps);
      const bool r_inside = r >= Scalar(1) - eps && r <= Scalar(1) + eps;
      const Scalar u = -adv * r, w = -adv * r_clipped;                     // L_clip_i = max(u, w)
      pg_sum += double(std::max(u, w));
      kl_sum += double((r - Scalar(1)) - log_ratio);
      if (std::abs(r - Scalar(1)) > eps) ++clipped;
      const Scalar dw = r_inside ? -adv : Scalar(0);                       // dw/dr
      const Scalar dr = u > w ? -adv : (w > u ? dw : half * (-adv) + half * dw);
      const Scalar d_log_prob = dr * r * inv_m;                            // dL_clip / dlog pi_i
      for (int j = 0; j < A; ++j) {
        const Scalar z = (mb.actions()(j, i) - mu(j, i)) * inv_var[j];     // (a - mu) / sigma^2
        g_mu(j, i) = d_log_prob * z;
        d_log_std[j] += d_log_prob * (z * (mb.actions()(j, i) - mu(j, i)) - Scalar(1));
      }
      // L_V_i = 0.5 max((V - R)^2, (V_old + clip(V - V_old, -eps, eps) - R)^2), or 0.5 (V - R)^2
      const Scalar ret = mb.returns()(0, i), v_old = mb.values()(0, i), diff = v(0, i) - ret;
      if (options_.clip_value_loss) {
        const Scalar v_clipped = v_old + clip_to(v(0, i) - v_old, -eps, eps);
        const bool v_inside = v(0, i) - v_old >= -eps && v(0, i) - v_old <= eps;
        const Scalar a2 = diff * diff, b2 = (v_clipped - ret) * (v_clipped - ret);
        v_sum += double(half * std::max(a2, b2));
        const Scalar db = v_inside ? v_clipped - ret : Scalar(0);          // 0.5 d(b2)/dV
        g_v(0, i) = vf * inv_m * (a2 > b2 ? diff : (b2 > a2 ? db : half * diff + half * db));
      } else {
        v_sum += double(half * diff * diff);
        g_v(0, i) = vf * inv_m * diff;
      }
    }
    actor_.backward(std::as_const(g_mu));
    critic_.backward(std::as_const(g_v));
    // gradients(): [dL/dmu's parameters | dL/dlog sigma | dL/dV's parameters]
    std::span<Scalar> g = grads_.span();
    std::ranges::copy(actor_.gradients(), g.begin());
    for (int j = 0; j < A; ++j) {
      g[Actor::parameter_count + std::size_t(j)] = d_log_std[j] - Scalar(options_.ent_coef);  // - ent_coef dH/dlog sigma
    }
    std::ranges::copy(critic_.gradients(), g.begin() + std::ptrdiff_t(Actor::parameter_count + A));
    PpoLoss loss;
    loss.policy = pg_sum / double(m);
    loss.value = v_sum / double(m);
    loss.entropy = double(entropy());
    loss.total = loss.policy - options_.ent_coef * loss.entropy + options_.vf_coef * loss.value;
    loss.approx_kl = kl_sum / double(m);
    loss.clip_fraction = double(clipped) / double(m);
    return loss;
  }
  /// Scales gradients() by min(1, max_grad_norm / (||g|| + 1e-6)) (torch's clip_grad_norm_) and
  /// returns ||g|| before the scaling.
  double clip_gradients() {
    std::span<Scalar> g = grads_.span();
    // sum of g^2 in double over 16 independent partial sums, which the compiler vectorises (one
    // serial chain of adds took a fifth of a CleanRL-sized update); a fixed order, so fixed bits
    constexpr std::size_t lanes = 16;
    double partial[lanes] = {};
    std::size_t i = 0;
    for (; i + lanes <= g.size(); i += lanes) {
      for (std::size_t k = 0; k < lanes; ++k) partial[k] += double(g[i + k]) * double(g[i + k]);
    }
    double sq = 0;
    for (; i < g.size(); ++i) sq += double(g[i]) * double(g[i]);
    for (const double p : partial) sq += p;
    const double norm = std::sqrt(sq);
    const double coef = options_.max_grad_norm / (norm + 1e-6);
    if (coef < 1.0) {
      for (Scalar& x : g) x *= Scalar(coef);
    }
    return norm;
  }
  /// clip_gradients(), then one Adam step on every parameter.
  void step() {
    clip_gradients();
    const std::span<const Scalar> g = std::as_const(grads_).span();
    adam_.step({nn::ParameterGroup<Scalar>{actor_.parameters(), g.first(Actor::parameter_count)},
                nn::ParameterGroup<Scalar>{log_std_.span(), g.subspan(Actor::parameter_count, A)},
                nn::ParameterGroup<Scalar>{critic_.parameters(), g.subspan(Actor::parameter_count + A)}});
  }
  /// Sets the learning rate of the next steps (train_ppo's annealing).
  void set_learning_rate(double lr) { adam_.set_learning_rate(lr); }

  // --- State. -------------------------------------------------------------------------------

  /// The validated options.
  [[nodiscard]] const PpoOptions& options() const noexcept { return options_; }
  /// mu.
  [[nodiscard]] Actor& actor() noexcept { return actor_; }
  /// mu.
  [[nodiscard]] const Actor& actor() const noexcept { return actor_; }
  /// V.
  [[nodiscard]] Critic& critic() noexcept { return critic_; }
  /// V.
  [[nodiscard]] const Critic& critic() const noexcept { return critic_; }
  /// log sigma, one per action dimension.
  [[nodiscard]] std::span<Scalar> log_std() noexcept { return log_std_.span(); }
  /// log sigma.
  [[nodiscard]] std::span<const Scalar> log_std() const noexcept { return log_std_.span(); }
  /// The last loss_backward()'s gradient (clipped once step() or clip_gradients() ran), in the
  /// layout of parameter_count: mu's parameters, log sigma, V's parameters.
  [[nodiscard]] std::span<const Scalar> gradients() const noexcept { return grads_.span(); }
  /// The optimiser.
  [[nodiscard]] const nn::Adam<Scalar>& optimizer() const noexcept { return adam_; }
  /// The optimiser.
  [[nodiscard]] nn::Adam<Scalar>& optimizer() noexcept { return adam_; }
  /// The generator behind the action noise.
  [[nodiscard]] Rng& rng() noexcept { return rng_; }
  /// The generator behind the action noise.
  [[nodiscard]] const Rng& rng() const noexcept { return rng_; }
  /// The generator behind each epoch's shuffle.
  [[nodiscard]] Rng& shuffle_rng() noexcept { return shuffle_; }
  /// The generator behind each epoch's shuffle.
  [[nodiscard]] const Rng& shuffle_rng() const noexcept { return shuffle_; }
  /// The last epoch's order of the rollout's steps: each epoch shuffles it in place, so the next
  /// epoch's order depends on it.
  [[nodiscard]] std::span<const std::uint32_t> epoch_order() const noexcept { return order_; }
  /// Sets the epoch order (restoring a checkpoint); precondition: a permutation of 0 ..
  /// rollout_steps - 1.
  void set_epoch_order(std::span<const std::uint32_t> order) {
    expects(is_permutation_of_steps(order), "PpoAgent::set_epoch_order: the order must be a permutation of 0 .. rollout_steps - 1");
    std::ranges::copy(order, order_.begin());
  }
  /// Whether `order` is a permutation of 0 .. rollout_steps - 1 (what set_epoch_order takes).
  [[nodiscard]] bool is_permutation_of_steps(std::span<const std::uint32_t> order) const {
    if (order.size() != order_.size()) return false;
    std::vector<bool> seen(order.size(), false);
    for (const std::uint32_t i : order) {
      if (i >= order.size() || seen[i]) return false;
      seen[i] = true;
    }
    return true;
  }

 private:
  static constexpr Scalar log_sqrt_2pi = Scalar(0.91893853320467274178);  // log sqrt(2 pi)

  // Streams of one seed: 0 initialises the networks (mu, then V), 1 draws the action noise, 2 shuffles.
  PpoAgent(const PpoOptions& options, std::uint64_t seed)
      : options_(options),
        init_rng_(seed, 0),
        actor_(init_rng_, nn::Index(options.minibatch_size)),
        critic_(init_rng_, nn::Index(options.minibatch_size)),
        log_std_(std::size_t(A)),
        grads_(parameter_count),
        adam_(parameter_count, {.lr = options.lr, .beta1 = options.adam_beta1, .beta2 = options.adam_beta2, .eps = options.adam_eps}),
        rng_(seed, 1),
        shuffle_(seed, 2),
        order_(std::size_t(options.rollout_steps)),
        minibatch_(nn::Index(options.minibatch_size)),
        grad_mu_(std::size_t(A) * std::size_t(options.minibatch_size)),
        grad_v_(std::size_t(options.minibatch_size)) {
    // CleanRL's layer_init: orthogonal W (gain sqrt 2; the heads 0.01 and 1), zero biases.
    nn::orthogonal_initialize(actor_, init_rng_, std::numbers::sqrt2, 0.01);
    nn::orthogonal_initialize(critic_, init_rng_, std::numbers::sqrt2, 1.0);
    for (int j = 0; j < A; ++j) log_std_.data()[j] = Scalar(options.initial_log_std);
    for (std::size_t i = 0; i < order_.size(); ++i) order_[i] = std::uint32_t(i);
  }

  // Minibatch `start / m` of this epoch's order into minibatch_.
  void gather(const Rollout& rollout, nn::Index start) {
    for (nn::Index k = 0; k < minibatch_.size(); ++k) {
      const nn::Index i = order_[std::size_t(start + k)];
      minibatch_.states().col(k) = rollout.states().col(i);
      minibatch_.actions().col(k) = rollout.actions().col(i);
      minibatch_.log_probs()(0, k) = rollout.log_probs()(0, i);
      minibatch_.advantages()(0, k) = rollout.advantages()(0, i);
      minibatch_.returns()(0, k) = rollout.returns()(0, i);
      minibatch_.values()(0, k) = rollout.values()(0, i);
    }
  }
  // 1 - var(R - V_old) / var(R) over the rollout (NaN-free: 0 when var(R) is 0).
  static double explained_variance(const Rollout& rollout) {
    const nn::Index t = rollout.size();
    double mr = 0, me = 0;
    for (nn::Index i = 0; i < t; ++i) {
      mr += double(rollout.returns()(0, i));
      me += double(rollout.returns()(0, i) - rollout.values()(0, i));
    }
    mr /= double(t);
    me /= double(t);
    double vr = 0, ve = 0;
    for (nn::Index i = 0; i < t; ++i) {
      const double r = double(rollout.returns()(0, i)), e = double(rollout.returns()(0, i) - rollout.values()(0, i));
      vr += (r - mr) * (r - mr);
      ve += (e - me) * (e - me);
    }
    return vr > 0.0 ? 1.0 - ve / vr : 0.0;
  }
  // clamp(x, -bound, bound) as torch.clamp: NaN stays NaN.
  static Scalar clip(Scalar x, Scalar bound) { return clip_to(x, -bound, bound); }
  static Scalar clip_to(Scalar x, Scalar low, Scalar high) { return x < low ? low : (x > high ? high : x); }

  PpoOptions options_;
  Rng init_rng_;
  Actor actor_;
  Critic critic_;
  AlignedBuffer<Scalar> log_std_;
  AlignedBuffer<Scalar> grads_;
  nn::Adam<Scalar> adam_;
  Rng rng_;
  Rng shuffle_;
  std::vector<std::uint32_t> order_;  // this epoch's permutation of the rollout's steps
  Minibatch minibatch_;
  AlignedBuffer<Scalar> grad_mu_, grad_v_;
  RunningMeanStd<S> observations_;
};

/// The on-policy loop's settings.
struct PpoTrainOptions {
  long long total_steps = 1'000'000;  ///< environment steps (CleanRL's total_timesteps)
  long long eval_interval = 0;        ///< evaluate every this many steps (0: only at the end)
  int eval_episodes = 10;             ///< episodes per evaluation
  long long eval_max_episode_steps = default_max_eval_episode_steps;  ///< an evaluation episode longer than this is an Error
  std::uint64_t seed = 0;             ///< seeds the task resets and the evaluations

  /// The first invalid field, as an Error naming it.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, what); };
    if (total_steps < 1) return bad("total_steps must be >= 1");
    if (eval_interval < 0) return bad("eval_interval must be >= 0");
    if (eval_episodes < 1) return bad("eval_episodes must be >= 1");
    if (eval_max_episode_steps < 1) return bad("eval_max_episode_steps must be >= 1");
    return ok();
  }
};

/// Called as PPO trains (for S-dimensional states, A-dimensional actions); any may be empty.
template <int S, int A, class Scalar = float>
struct PpoCallbacks {
  std::function<void(const EpisodeRecord&)> on_episode;             ///< after each episode
  std::function<void(const PpoRollout<S, A, Scalar>&)> on_rollout;  ///< each full rollout, its advantages computed, before the update
  std::function<void(long long step, const PpoStats&)> on_update;   ///< after each rollout's update
  std::function<void(const EvalRecord&)> on_eval;                   ///< after each evaluation
};

/// Trains `agent` on `env` for options.total_steps steps: a rollout of rollout_steps, its
/// advantages, an update, and again (steps after the last full rollout are taken but not learnt
/// from). Evaluates the deterministic policy on `eval_env` every eval_interval steps and at the
/// end; TrainSummary::updates counts rollouts learnt from. Invalid options, action bounds that
/// actions cannot be rescaled to (unusable_action_bounds) and environment errors are Errors. A
/// stop requested on `stop` ends the steps before the next one (TrainSummary::stopped; the
/// rollout in progress is not learnt from); the final evaluation still runs, at the step reached.
template <Environment E, int S, int A, class H, class Scalar>
Expected<TrainSummary> train_ppo(PpoAgent<S, A, H, Scalar>& agent, E& env, E& eval_env, const PpoTrainOptions& options,
                                 const PpoCallbacks<S, A, Scalar>& callbacks = {}, std::stop_token stop = {}) {
  if constexpr (!require_environment_fits<E, S, A>()) {
    return fail(ErrorCode::mismatch, "train_ppo: the task's sizes are not the agent's");  // (the build stops above)
  } else {
    if (Expected<void> valid = options.validate(); !valid) return Unexpected<Error>(valid.error());
    const Action<A> low = env.action_low(), high = env.action_high();
    if (std::optional<std::string> bad = unusable_action_bounds<A>(low, high)) {
      return fail(ErrorCode::invalid_argument, "train_ppo: the task's " + *bad);
    }
    const PpoOptions& o = agent.options();
    Rng reset_seeds(options.seed, 0), eval_seeds(options.seed, 3);  // the off-policy Trainer's stream numbers
    Expected<PpoRollout<S, A, Scalar>> made = catching_bad_alloc("a rollout of " + std::to_string(o.rollout_steps) + " steps",
                                                                 [&] { return PpoRollout<S, A, Scalar>(nn::Index(o.rollout_steps)); });
    if (!made) return Unexpected<Error>(made.error());
    PpoRollout<S, A, Scalar>& rollout = *made;
    RewardScaler rewards(o.gamma, o.reward_clip);
    const long long iterations = options.total_steps / o.rollout_steps;
    TrainSummary summary;
    EpisodeRecord episode;

    // What cannot be learnt from is refused (non_finite) before it reaches the normaliser or the rollout.
    const auto refuse = [](long long step, const std::string& what) {
      return fail(ErrorCode::non_finite, "training step " + std::to_string(step) + ": " + what);
    };
    Observation<S> raw = env.reset(reset_seeds.next_u64());
    if (std::optional<std::string> bad = non_finite_entry<S>(raw, "observation")) return refuse(0, "the task's reset " + *bad);
    agent.observe(raw);
    nn::Vector<S, Scalar> s = agent.normalize(raw);
    long long step = 0;
    for (; step < options.total_steps && !stop.stop_requested(); ++step) {
      if (rollout.size() == 0 && o.anneal_lr && summary.updates < iterations) {
        agent.set_learning_rate(o.lr * (1.0 - double(summary.updates) / double(iterations)));  // frac = 1 - (k - 1) / K
      }
      const PpoSample<A, Scalar> sample = agent.sample(s);
      if (std::optional<std::string> bad = non_finite_entry<A>(sample.action.template cast<float>(), "action")) {
        return refuse(step, "the policy's " + *bad + ": training diverged (the agent's parameters are no longer finite)");
      }
      Action<A> a;
      for (int j = 0; j < A; ++j) a[j] = float(std::clamp(sample.action[j], Scalar(-1), Scalar(1)));  // ClipAction
      Expected<Step<S>> st = env.step(rescale_action<A>(a, low, high));
      if (!st) return fail(st.error().code, "training step " + std::to_string(step) + ": " + st.error().detail);
      if (std::optional<std::string> bad = unlearnable_step<S>(*st)) return refuse(step, *bad + " (not stored)");
      const bool ended = st->terminated || st->truncated;
      double r = o.normalize_rewards ? rewards.scale(st->reward, st->terminated) : st->reward;
      if (st->truncated && !st->terminated) {  // a time limit: bootstrap, r += gamma V(s_final)
        r += o.gamma * double(agent.value(agent.normalize(st->observation)));
      }
      rollout.add(s, sample.action, sample.log_prob, sample.value, Scalar(r), ended);
      episode.episode_return += st->reward;
      ++episode.length;
      raw = st->observation;
      if (ended) {
        episode.step = step + 1;
        ++summary.episodes;
        if (callbacks.on_episode) callbacks.on_episode(episode);
        episode = {};
        raw = env.reset(reset_seeds.next_u64());
        if (std::optional<std::string> bad = non_finite_entry<S>(raw, "observation")) return refuse(step + 1, "the task's reset " + *bad);
      }
      agent.observe(raw);
      s = agent.normalize(raw);
      if (rollout.size() == rollout.capacity()) {
        rollout.compute_advantages(agent.value(s), o.gamma, o.gae_lambda);
        if (callbacks.on_rollout) callbacks.on_rollout(rollout);
        const PpoStats stats = agent.update(rollout);
        rollout.clear();
        ++summary.updates;
        if (std::optional<std::string> bad = non_finite_value({{"policy_loss", stats.policy_loss}, {"value_loss", stats.value_loss},
                                                               {"entropy", stats.entropy}, {"approx_kl", stats.approx_kl}})) {
          return refuse(step, "update " + std::to_string(summary.updates) + ": " + *bad + ": training diverged (lower the learning rate)");
        }
        if (callbacks.on_update) callbacks.on_update(step + 1, stats);
      }
      if (options.eval_interval > 0 && (step + 1) % options.eval_interval == 0 && step + 1 < options.total_steps) {
        Expected<EvalRecord> e = evaluate(agent, eval_env, options.eval_episodes, eval_seeds, options.eval_max_episode_steps);
        if (!e) return Unexpected<Error>(e.error());
        e->step = step + 1;
        if (callbacks.on_eval) callbacks.on_eval(*e);
      }
    }
    Expected<EvalRecord> e = evaluate(agent, eval_env, options.eval_episodes, eval_seeds, options.eval_max_episode_steps);
    if (!e) return Unexpected<Error>(e.error());
    e->step = step;
    if (callbacks.on_eval) callbacks.on_eval(*e);
    summary.steps = step;
    summary.final_eval = *e;
    summary.stopped = step < options.total_steps;
    return summary;
  }
}

}  // namespace sac::rl
