// TD3 (Fujimoto, van Hoof and Meger 2018) and DDPG (Lillicrap et al. 2016), the off-policy
// neighbours in the tutorial's comparison table (its section 5), so that table's "sample
// efficiency" and "stability" rows can be measured on the same tasks, loop and networks as SAC.
// One file, one update, in the paper's order (CleanRL's td3_continuous_action.py), with a
// deterministic actor mu(s) = tanh(f(s)) in [-1, 1]^A:
//   1. a' = clip(mu'(s') + clip(eps, -c, c), -1, 1),  eps ~ N(0, target_noise^2)  (target policy smoothing)
//   2. y = r + gamma (1 - d) min_i Q'_i(s', a')      (Q1' alone with one critic)
//   3. L_Q = sum_i mean((Q_i(s, a) - y)^2);  Adam step on the critics
//   and on every policy_delay-th update (counted from 1, as SB3 counts):
//   4. L_mu = -mean(Q1(s, mu(s)));  Adam step on the actor (the gradient flows through Q1 without
//      computing its weight gradients)
//   5. phi' <- tau phi + (1 - tau) phi',  theta'_i <- tau theta_i + (1 - tau) theta'_i
// Acting: mu(s); when exploring, clip(mu(s) + N(0, exploration_noise^2), -1, 1).
// DDPG is the same update with ddpg_options(): one critic, no smoothing noise, policy_delay 1
// (as SB3 builds its DDPG from its TD3).
module;
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <utility>

export module sac.rl:td3;

import sac.core;
import sac.nn;
import :environment;
import :critic;
import :replay_buffer;
import :agent;
import :options;

export namespace sac::rl {

/// Everything a Td3Agent's update needs to know; defaults are TD3's (CleanRL's td3_continuous_action).
struct Td3Options {
  double actor_lr = 3e-4;            ///< Adam learning rate of the actor (CleanRL; the paper: 1e-3)
  double critic_lr = 3e-4;           ///< Adam learning rate of the critics (CleanRL; the paper: 1e-3)
  double gamma = 0.99;               ///< discount
  double tau = 0.005;                ///< Polyak coefficient of every target network
  int batch_size = 256;              ///< transitions per update (CleanRL; the paper: 100), 1 to max_batch_size
  int policy_delay = 2;              ///< critic updates per actor and target update (the paper's d)
  double target_noise = 0.2;         ///< std of the smoothing noise on a', in policy units [-1, 1] (the paper's sigma~)
  double target_noise_clip = 0.5;    ///< the smoothing noise is clipped to [-c, c] (the paper's c)
  double exploration_noise = 0.1;    ///< std of the Gaussian noise added to mu(s) when exploring
  bool twin_critics = true;          ///< min of two critics (TD3); false keeps Q1 only (DDPG)
  double adam_beta1 = 0.9;           ///< Adam's beta1 (PyTorch default)
  double adam_beta2 = 0.999;         ///< Adam's beta2 (PyTorch default)
  double adam_eps = 1e-8;            ///< Adam's eps (PyTorch default)
  int threads = 1;                   ///< 1, or 2 to run Q1 and Q2 (and the actor's halves) at once (the same bits)
  /// The hidden-by-hidden layers' products in the update and in act, as SacOptions::products:
  /// float32 (the default), or bfloat16 operands with float sums (AVX512-BF16 builds only).
  nn::Products products = nn::Products::float32;

  /// The first invalid field, as an Error whose detail names the field and the constraint.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, what); };
    if (Expected<void> a = validate_adam({{"actor_lr", actor_lr}, {"critic_lr", critic_lr}}, adam_beta1, adam_beta2, adam_eps); !a) {
      return a;
    }
    if (!(gamma >= 0.0 && gamma <= 1.0)) return bad("gamma must be in [0, 1]");
    if (!(tau > 0.0 && tau <= 1.0)) return bad("tau must be in (0, 1]");
    if (Expected<void> b = validate_batch_size(batch_size); !b) return b;
    if (policy_delay < 1) return bad("policy_delay must be >= 1");
    for (Expected<void> v : {non_negative_option("target_noise", target_noise), non_negative_option("target_noise_clip", target_noise_clip),
                             non_negative_option("exploration_noise", exploration_noise)}) {
      if (!v) return v;
    }
    if (threads != 1 && threads != 2) return bad("threads must be 1 or 2");
    return validate_products(products);
  }
};

/// DDPG's settings as Td3Options: one critic, no target smoothing, the actor and targets every
/// update (the paper, SB3's DDPG); rates, tau, batch and exploration noise as TD3's defaults
/// (CleanRL's ddpg_continuous_action uses the same, with its actor every second update). The
/// paper's Ornstein-Uhlenbeck noise, weight decay and 400-300 layers are not reproduced.
[[nodiscard]] inline Td3Options ddpg_options() {
  Td3Options o;
  o.twin_critics = false;
  o.policy_delay = 1;
  o.target_noise = 0.0;
  o.target_noise_clip = 0.0;
  return o;
}

/// TD3 (or DDPG, with ddpg_options()) for S-dimensional states and A-dimensional actions in [-1, 1]^A.
template <int S, int A, class H = nn::Hidden<256, 256>, class Scalar = float>
class Td3Agent {
 public:
  using Actor = nn::Mlp<S, A, H, Scalar>;                   ///< f, with mu(s) = tanh(f(s))
  using Critic = TwinCritic<S, A, H, Scalar>;              ///< Q1, Q2
  using Batch = TransitionBatch<S, A, Scalar>;             ///< what update() reads
  using HiddenLayers = H;                                  ///< the hidden layer sizes of every network
  static constexpr int state_size = S;                     ///< dim(S)
  static constexpr int action_size = A;                    ///< dim(A)

  /// An agent for `options` (validated first: an invalid field is an Error) seeded with `seed`.
  static Expected<Td3Agent> create(const Td3Options& options, std::uint64_t seed) {
    if (Expected<void> valid = options.validate(); !valid) return Unexpected<Error>(valid.error());
    return catching_bad_alloc("the agent's networks and workspaces for batch_size " + std::to_string(options.batch_size),
                              [&] { return Td3Agent(options, seed); });
  }

  /// An observation of another size than S: refused at compile time, naming the mismatch
  /// (without this overload, its conversion to Observation<S> fails with Eigen's message).
  template <int N>
    requires(N != S)
  Action<A> act(const Observation<N>&, ActMode) {
    static_assert(N == S, "SAC_ACT_OBSERVATION_SIZE_MISMATCH: Td3Agent::act takes observations of the agent's state size S");
    return {};
  }
  /// mu(s), or clip(mu(s) + N(0, exploration_noise^2), -1, 1) when `mode` is stochastic; allocation-free.
  /// An observation with NaN or Inf gives NaN and changes nothing.
  Action<A> act(const Observation<S>& observation, ActMode mode) {
    expects(!actor_.moved_from(), "Td3Agent::act: the agent was moved from (its networks went with it)");
    const nn::Vector<S, Scalar> s = observation.template cast<Scalar>();
    const nn::ConstBatchMap<A, Scalar> f = actor_.forward(s);
    Action<A> a;
    for (int j = 0; j < A; ++j) {
      Scalar v = std::tanh(f(j, 0));
      if (mode == ActMode::stochastic) v = clip(v + Scalar(options_.exploration_noise) * rng_.normal<Scalar>(), Scalar(1));
      a[j] = float(v);
    }
    return a;
  }

  /// One update (steps 1-3, and 4-5 on every policy_delay-th call) from `batch` (size
  /// options().batch_size); allocation-free. `actor_loss` is the last computed L_mu; the
  /// entropy and temperature fields stay 0.
  UpdateStats update(const Batch& batch) {
    expects(!actor_.moved_from(), "Td3Agent::update: the agent was moved from (its networks went with it)");
    expects(batch.size() == options_.batch_size, "Td3Agent::update: the batch size differs from options.batch_size");
    UpdateStats stats;
    compute_target(batch);                                      // steps 1 and 2
    stats.critic_loss = critic_update(batch, &stats.mean_q);    // step 3
    ++updates_;
    if (updates_ % options_.policy_delay == 0) {
      actor_loss_ = actor_loss_backward(batch);                 // step 4
      actor_step();
      polyak_update_targets();                                  // step 5
    }
    stats.actor_loss = double(actor_loss_);
    return stats;
  }

  // --- The update's pieces, public so that tests can check each one. -----------------------

  /// Steps 1 and 2: a' = clip(mu'(s') + clip(eps, -c, c), -1, 1), y = r + gamma (1 - d) min_i Q'_i(s', a').
  void compute_target(const Batch& batch) {
    const nn::Index b = batch.size();
    forward_actor(target_actor_, batch.next_states());
    nn::BatchMap<A, Scalar> a_next = nn::batch_map<A>(next_action_.data(), b);
    a_next = target_actor_.output().array().tanh();
    if (options_.target_noise > 0.0) {
      const Scalar sigma = Scalar(options_.target_noise), c = Scalar(options_.target_noise_clip);
      for (nn::Index i = 0; i < b; ++i) {
        for (int j = 0; j < A; ++j) a_next(j, i) = clip(a_next(j, i) + clip(sigma * rng_.normal<Scalar>(), c), Scalar(1));
      }
    }
    target_.forward(batch.next_states(), std::as_const(a_next), &runner_);
    nn::BatchMap<1, Scalar> y = target_y();
    const Scalar gamma = Scalar(options_.gamma);
    for (nn::Index i = 0; i < b; ++i) {
      const Scalar q_next = min_q(target_.q1()(0, i), target_.q2()(0, i));  // q2() is Q1' with one critic
      y(0, i) = batch.rewards()(0, i) + gamma * (Scalar(1) - batch.dones()(0, i)) * q_next;
    }
  }
  /// Step 3 for each critic in turn (at once with two threads): Q_i(s, a), L_i = mean((Q_i -
  /// y)^2), dL_i/dQ_i = 2 (Q_i - y) / B, backward, Adam step. The same bits as
  /// critic_loss_backward() then critic_step(). Returns L_Q; writes mean(Q1) to `mean_q` if given.
  Scalar critic_update(const Batch& batch, double* mean_q = nullptr) {
    const nn::Index b = batch.size();
    const typename nn::Adam<Scalar>::StepCoefficients c = critic_adam_.begin_step();
    if (critic_.splits_single(&runner_)) {  // DDPG's one wide critic on two threads: its own work split
      const Scalar loss = critic_.single_update(batch.states(), batch.actions(), target_values(), work1(b), critic_adam_, c,
                                                nullptr, Scalar(0), &runner_);  // the targets move in step 5 only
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
    }, &runner_);
    if (mean_q != nullptr) *mean_q = double(critic_.q1().mean());
    return loss[0] + loss[1];
  }
  /// Step 3 without the optimiser: returns L_Q and stores dL_Q/dtheta in the critics.
  Scalar critic_loss_backward(const Batch& batch) {
    critic_.forward(batch.states(), batch.actions(), &runner_);
    const nn::Index b = batch.size();
    nn::BatchMap<1, Scalar> g1 = work1(b), g2 = work2(b);
    Scalar loss = mse_gradient(critic_.q1(), target_values(), g1);
    if (critic_.twin()) loss += mse_gradient(critic_.q2(), target_values(), g2);
    critic_.backward(g1, g2, &runner_);
    return loss;
  }
  /// Step 3's optimiser: one Adam step on the critics' parameters.
  void critic_step() { critic_.adam_step(critic_adam_); }
  /// Step 4 without the optimiser: returns L_mu = -mean(Q1(s, mu(s))) and stores dL_mu/dphi in
  /// the actor. The critics' weight gradients are not touched.
  Scalar actor_loss_backward(const Batch& batch) {
    const nn::Index b = batch.size();
    forward_actor(actor_, batch.states());
    nn::BatchMap<A, Scalar> a = nn::batch_map<A>(action_.data(), b);
    a = actor_.output().array().tanh();                                 // mu(s) = tanh(f(s))
    typename Critic::Network& q1 = critic_.q1_network();
    q1.load(critic_.load_input(batch.states(), std::as_const(a)));  // Q1 alone: two halves of its columns on two threads
    Critic::Network::split_columns(b, q1_runner(), [&](nn::Index begin, nn::Index count) { q1.forward_columns(begin, count); });
    const nn::ConstBatchMap<1, Scalar> q = q1.output();
    const Scalar loss = -q.mean();                                      // L_mu = -mean(Q1(s, mu(s)))
    nn::BatchMap<1, Scalar> g = work1(b);
    g.setConstant(-Scalar(1) / Scalar(b));                              // dL/dQ1 = -1 / B
    const nn::ConstBatchMap<S + A, Scalar> dx = q1.backward_input(g);  // dL/d(s, a), no weight gradients
    nn::BatchMap<A, Scalar> dz = nn::batch_map<A>(grad_action_.data(), b);
    dz = dx.template bottomRows<A>().array() * (Scalar(1) - a.array().square());  // dL/df = dL/da (1 - a^2)
    if (actor_runner() != nullptr) {
      actor_.backward(dz, *actor_runner());
    } else {
      actor_.backward(dz);
    }
    return loss;
  }
  /// Step 4's optimiser: one Adam step on the actor's parameters.
  void actor_step() { actor_adam_.step(actor_.parameters(), actor_.gradients()); }
  /// Step 5: every target network moves towards its online network by tau.
  void polyak_update_targets() {
    const Scalar tau = Scalar(options_.tau);
    nn::polyak_update(target_actor_.parameters(), std::as_const(actor_).parameters(), tau);
    polyak_update(target_, critic_, tau);
  }

  // --- State. -------------------------------------------------------------------------------

  /// The validated options.
  [[nodiscard]] const Td3Options& options() const noexcept { return options_; }
  /// Updates done (the count policy_delay divides).
  [[nodiscard]] long long updates() const noexcept { return updates_; }
  /// f (mu = tanh(f)).
  [[nodiscard]] Actor& actor() noexcept { return actor_; }
  /// f (mu = tanh(f)).
  [[nodiscard]] const Actor& actor() const noexcept { return actor_; }
  /// f' of the target actor.
  [[nodiscard]] Actor& target_actor() noexcept { return target_actor_; }
  /// f' of the target actor.
  [[nodiscard]] const Actor& target_actor() const noexcept { return target_actor_; }
  /// Q1, Q2.
  [[nodiscard]] Critic& critic() noexcept { return critic_; }
  /// Q1, Q2.
  [[nodiscard]] const Critic& critic() const noexcept { return critic_; }
  /// Q1', Q2'.
  [[nodiscard]] Critic& target_critic() noexcept { return target_; }
  /// Q1', Q2'.
  [[nodiscard]] const Critic& target_critic() const noexcept { return target_; }
  /// The actor's optimiser.
  [[nodiscard]] nn::Adam<Scalar>& actor_optimizer() noexcept { return actor_adam_; }
  /// The actor's optimiser.
  [[nodiscard]] const nn::Adam<Scalar>& actor_optimizer() const noexcept { return actor_adam_; }
  /// The critics' optimiser.
  [[nodiscard]] nn::Adam<Scalar>& critic_optimizer() noexcept { return critic_adam_; }
  /// The critics' optimiser.
  [[nodiscard]] const nn::Adam<Scalar>& critic_optimizer() const noexcept { return critic_adam_; }
  /// The last computed L_mu (what update() reports between the actor's steps).
  [[nodiscard]] Scalar last_actor_loss() const noexcept { return actor_loss_; }
  /// Sets the update count and the last L_mu, when loading a checkpoint: the next update's
  /// policy_delay phase and its reported actor_loss continue from them.
  void set_update_state(long long updates, Scalar last_actor_loss) {
    expects(updates >= 0, "Td3Agent::set_update_state: the update count cannot be negative");
    updates_ = updates;
    actor_loss_ = last_actor_loss;
  }
  /// The generator behind every noise draw (act and update).
  [[nodiscard]] Rng& rng() noexcept { return rng_; }
  /// The generator behind every noise draw.
  [[nodiscard]] const Rng& rng() const noexcept { return rng_; }
  /// a' of the last compute_target(), A x B, in [-1, 1].
  [[nodiscard]] nn::ConstBatchMap<A, Scalar> next_actions() const {
    return nn::batch_map<A>(next_action_.data(), nn::Index(options_.batch_size));
  }
  /// The target y of the last compute_target(), 1 x B.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> target_values() const {
    return nn::batch_map<1>(y_.data(), nn::Index(options_.batch_size));
  }

 private:
  // Streams of one seed: 0 initialises the networks (actor, then Q1, Q2), 1 draws every noise.
  Td3Agent(const Td3Options& options, std::uint64_t seed)
      : options_(options),
        init_rng_(seed, 0),
        actor_(init_rng_, nn::Index(options.batch_size)),
        target_actor_(actor_),  // deep copy: the targets start equal to the online networks
        critic_(init_rng_, nn::Index(options.batch_size), options.twin_critics),
        target_(critic_),
        actor_adam_(Actor::parameter_count, adam(options, options.actor_lr)),
        critic_adam_(critic_.parameter_count(), adam(options, options.critic_lr)),
        rng_(seed, 1),
        y_(std::size_t(options.batch_size)),
        work1_(std::size_t(options.batch_size)),
        work2_(std::size_t(options.batch_size)),
        action_(std::size_t(A) * std::size_t(options.batch_size)),
        next_action_(std::size_t(A) * std::size_t(options.batch_size)),
        grad_action_(std::size_t(A) * std::size_t(options.batch_size)),
        runner_(options.threads) {
    actor_.set_products(options.products);
    target_actor_.set_products(options.products);
    critic_.set_products(options.products);
    target_.set_products(options.products);
  }

  // The runner for the actor's own work (its forwards' column halves, its backward's weight
  // gradients): both cores only for wide actors, as Agent does for its policy. Same bits either way.
  PairRunner* actor_runner() noexcept { return spread_actor && runner_.threads() == 2 ? &runner_ : nullptr; }
  static constexpr bool spread_actor = Actor::macs_per_sample >= 16384;
  // The runner for Q1's forward in the actor step (Q2 idles there): both cores only for wide critics.
  PairRunner* q1_runner() noexcept { return Critic::spread_single && runner_.threads() == 2 ? &runner_ : nullptr; }

  // f(x) for every column of `states` into the network's output workspace: two halves of the
  // columns at once with a two-thread runner (column ranges are independent: the same bits).
  template <class X>
  void forward_actor(Actor& net, const nn::MatrixBase<X>& states) {
    net.load(states);
    Actor::split_columns(states.cols(), actor_runner(), [&](nn::Index begin, nn::Index count) { net.forward_columns(begin, count); });
  }
  // clamp(x, -bound, bound) as torch.clamp: NaN stays NaN.
  static Scalar clip(Scalar x, Scalar bound) { return x < -bound ? -bound : (x > bound ? bound : x); }
  static nn::AdamOptions adam(const Td3Options& o, double lr) {
    return {.lr = lr, .beta1 = o.adam_beta1, .beta2 = o.adam_beta2, .eps = o.adam_eps};
  }
  nn::BatchMap<1, Scalar> target_y() { return nn::batch_map<1>(y_.data(), nn::Index(options_.batch_size)); }
  nn::BatchMap<1, Scalar> work1(nn::Index b) { return nn::batch_map<1>(work1_.data(), b); }
  nn::BatchMap<1, Scalar> work2(nn::Index b) { return nn::batch_map<1>(work2_.data(), b); }

  Td3Options options_;
  Rng init_rng_;
  Actor actor_;
  Actor target_actor_;
  Critic critic_;
  Critic target_;
  nn::Adam<Scalar> actor_adam_;
  nn::Adam<Scalar> critic_adam_;
  Rng rng_;
  long long updates_ = 0;
  Scalar actor_loss_ = 0;
  AlignedBuffer<Scalar> y_, work1_, work2_, action_, next_action_, grad_action_;
  PairRunner runner_;  // Q1 and Q2 at once when options.threads == 2
};

}  // namespace sac::rl
