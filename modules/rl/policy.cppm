// The squashed-Gaussian policy (the tutorial's GaussianActor): a trunk MLP whose last layer holds
// both heads (rows [0, A) are the mean, rows [A, 2A) the log standard deviation; two separate heads
// are the same maths), log_std clamped, a reparameterised sample a = tanh(mu + sigma eps) and
// log pi(a|s) with the tanh correction summed over action dimensions.
module;
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <span>
#include <string>
#include <utility>

export module sac.rl:policy;

import sac.core;
import sac.nn;

export namespace sac::rl {

/// How log pi(a|s) corrects for the tanh squashing, per action dimension.
enum class LogProbForm : std::uint8_t {
  tutorial,  ///< log N(z) - log(1 - a^2 + 1e-6): the tutorial's formula (SB3 and CleanRL use it too), so results compare
  exact,     ///< log N(z) - 2 (log 2 - z - softplus(-2 z)): exact and finite at saturation (OpenAI Spinning Up's form)
};

/// log |d tanh(z)/dz| = log(1 - a^2) with a = tanh(z), in the given form: the tutorial's
/// log(1 - a^2 + 1e-6), or the exact 2 (log 2 - z - softplus(-2 z)), finite for every z.
template <class Scalar>
[[nodiscard]] Scalar tanh_log_det_jacobian(Scalar z, Scalar a, LogProbForm form) {
  if (form == LogProbForm::tutorial) return std::log(Scalar(1) - a * a + Scalar(1e-6));
  const Scalar x = Scalar(-2) * z;  // softplus(x) = max(x, 0) + log1p(exp(-|x|)), overflow-free
  const Scalar softplus = (x > 0 ? x : Scalar(0)) + std::log1p(std::exp(-std::abs(x)));
  return Scalar(2) * (std::numbers::ln2_v<Scalar> - z - softplus);
}

/// The policy's options; defaults are the tutorial's.
struct PolicyOptions {
  double log_std_min = -20.0;              ///< lower clamp of log sigma (the tutorial's LOG_STD_MIN)
  double log_std_max = 2.0;                ///< upper clamp of log sigma (the tutorial's LOG_STD_MAX)
  LogProbForm log_prob = LogProbForm::tutorial;  ///< the tanh correction (see LogProbForm)
};

/// The squashed-Gaussian policy pi(a|s) for S-dimensional states and A-dimensional actions.
template <int S, int A, class H = nn::Hidden<256, 256>, class Scalar = float>
class SquashedGaussianPolicy {
 public:
  using Network = nn::Mlp<S, 2 * A, H, Scalar>;  ///< trunk and both heads
  static constexpr int state_size = S;            ///< dim(S)
  static constexpr int action_size = A;           ///< dim(A)

  /// A policy initialised as PyTorch's layers, with workspaces for batches of up to max_batch
  /// (and for sample_pair() of two such batches).
  SquashedGaussianPolicy(Rng& rng, nn::Index max_batch, PolicyOptions options = {})
      : net_(rng, pair_columns(max_batch)),
        options_(options),
        eps_(std::size_t(A) * std::size_t(pair_columns(max_batch))),
        sigma_(std::size_t(A) * std::size_t(pair_columns(max_batch))),
        action_(std::size_t(A) * std::size_t(pair_columns(max_batch))),
        log_prob_(std::size_t(pair_columns(max_batch))),
        grad_out_(std::size_t(2 * A) * std::size_t(max_batch)),
        max_batch_(max_batch) {
    expects(options.log_std_min < options.log_std_max, "SquashedGaussianPolicy: log_std_min must be < log_std_max");
  }

  /// Samples a~ = tanh(mu(s) + sigma(s) eps), eps ~ N(0, I) from `rng`, for every column of
  /// `states`, and log pi(a~|s). Results: actions() and log_probs(); backward() follows them.
  /// With a two-thread runner each thread takes half of the columns (the same bits).
  template <class X>
  void sample(const nn::MatrixBase<X>& states, Rng& rng, PairRunner* runner = nullptr) {
    expects_batch(states.cols());
    net_.load(states, runner);  // (a two-thread runner makes the copies of W on both threads, too)
    batch_ = states.cols();
    // eps in the order of the samples, then each sample's maths: draws do not depend on the split.
    for (std::size_t k = 0; k < std::size_t(A) * std::size_t(batch_); ++k) eps_.data()[k] = rng.normal<Scalar>();
    Network::split_columns(batch_, runner, [this](nn::Index begin, nn::Index count) {
      net_.forward_columns(begin, count);
      squash_columns(begin, count);
    });
  }

  /// sample(next_states) then sample(states) in one pass, with the same draws and bits: on a
  /// two-thread runner each thread takes one of the two batches whole (the agent's steps 1 and 3
  /// sample the same policy, which changes only after step 3). actions(), log_probs() and
  /// backward() then refer to `states`; next_actions() and next_log_probs() to `next_states`.
  template <class X, class X2>
  void sample_pair(const nn::MatrixBase<X>& states, const nn::MatrixBase<X2>& next_states, Rng& rng,
                   PairRunner* runner = nullptr) {
    expects_batch(states.cols());
    expects_batch(next_states.cols());
    net_.load_pair(states, next_states, runner);
    batch_ = states.cols();
    next_batch_ = next_states.cols();
    next_begin_ = Network::pair_offset(batch_);
    const nn::Index second = next_begin_;
    for (std::size_t k = 0; k < std::size_t(A) * std::size_t(next_batch_); ++k) {  // sample(next_states)'s draws first
      eps_.data()[std::size_t(A) * std::size_t(second) + k] = rng.normal<Scalar>();
    }
    for (std::size_t k = 0; k < std::size_t(A) * std::size_t(batch_); ++k) eps_.data()[k] = rng.normal<Scalar>();
    auto current = [&] {
      net_.forward_columns(0, batch_);
      squash_columns(0, batch_);
    };
    auto next = [&] {
      net_.forward_columns(second, next_batch_);
      squash_columns(second, next_batch_);
    };
    if (runner != nullptr) {
      runner->run(current, next);
    } else {
      next();
      current();
    }
  }
  /// a' ~ pi(.|s') of the last sample_pair(), A x B'.
  [[nodiscard]] nn::ConstBatchMap<A, Scalar> next_actions() const {
    return nn::batch_map<A>(action_.data() + std::size_t(A) * std::size_t(next_begin_), next_batch_);
  }
  /// log pi(a'|s') of the last sample_pair(), 1 x B'.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> next_log_probs() const {
    return nn::batch_map<1>(log_prob_.data() + next_begin_, next_batch_);
  }

  /// The actions of the last sample(), A x B, in [-1, 1].
  [[nodiscard]] nn::ConstBatchMap<A, Scalar> actions() const { return nn::batch_map<A>(action_.data(), batch_); }
  /// log pi(a~|s) of the last sample(), 1 x B.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> log_probs() const { return nn::batch_map<1>(log_prob_.data(), batch_); }

  /// Given dL/da~ (A x B) and dL/dlog pi (1 x B) for the last sample(), stores dL/dparameters
  /// (on two threads with a two-thread runner, with the same bits).
  template <class GA, class GL>
  void backward(const nn::MatrixBase<GA>& grad_action, const nn::MatrixBase<GL>& grad_log_prob,
                PairRunner* runner = nullptr) {
    expects(grad_action.cols() == batch_ && grad_log_prob.cols() == batch_, "policy backward: batch differs from the last sample");
    const nn::ConstBatchMap<2 * A, Scalar> out = net_.output();
    nn::BatchMap<2 * A, Scalar> g = nn::batch_map<2 * A>(grad_out_.data(), batch_);
    const Scalar lo = Scalar(options_.log_std_min), hi = Scalar(options_.log_std_max);
    for (nn::Index i = 0; i < batch_; ++i) {
      const Scalar gl = grad_log_prob(0, i);
      for (int j = 0; j < A; ++j) {
        const std::size_t k = std::size_t(i) * A + std::size_t(j);
        const Scalar a = action_.data()[k];
        const Scalar eps = eps_.data()[k];
        const Scalar sigma = sigma_.data()[k];
        const Scalar one_minus_a2 = Scalar(1) - a * a;
        // dz = dL/da (1 - a^2) + dL/dlogpi d(-log|det J|)/dz
        const Scalar dz = grad_action(j, i) * one_minus_a2 + gl * d_neg_log_det_dz(a, one_minus_a2);
        g(j, i) = dz;  // dz/dmu = 1
        // dz/dlog_sigma = sigma eps; dlog pi/dlog_sigma = -1 (from log N); zero outside the clamp
        const Scalar raw = out(A + j, i);
        g(A + j, i) = (raw >= lo && raw <= hi) ? dz * sigma * eps - gl : Scalar(0);
      }
    }
    if (runner != nullptr) {
      net_.backward(g, *runner);
    } else {
      net_.backward(g);
    }
  }

  /// log pi(a|s) of given actions in (-1, 1) (z = atanh(a)), 1 x B; for densities and tests
  /// (training uses sample()).
  template <class X, class U>
  nn::ConstBatchMap<1, Scalar> log_prob(const nn::MatrixBase<X>& states, const nn::MatrixBase<U>& actions) {
    static_assert(U::RowsAtCompileTime == A, "SAC_POLICY_ACTION_ROWS_MISMATCH: actions must have A rows");
    expects_batch(states.cols());
    const nn::ConstBatchMap<2 * A, Scalar> out = net_.forward(states);
    batch_ = states.cols();
    for (nn::Index i = 0; i < batch_; ++i) {
      Scalar log_prob = 0;
      for (int j = 0; j < A; ++j) {
        const Scalar log_std = clamp_log_std(out(A + j, i));
        const Scalar a = actions(j, i);
        const Scalar z = std::atanh(a);
        const Scalar eps = (z - out(j, i)) / std::exp(log_std);
        log_prob += log_prob_term(eps, log_std, z, a);
      }
      log_prob_.data()[i] = log_prob;
    }
    return nn::batch_map<1>(std::as_const(log_prob_).data(), batch_);
  }

  /// The deterministic action tanh(mu(s)) for every column of `states` (A x B, a workspace view).
  template <class X>
  nn::ConstBatchMap<A, Scalar> deterministic(const nn::MatrixBase<X>& states) {
    expects_batch(states.cols());
    const nn::ConstBatchMap<2 * A, Scalar> out = net_.forward(states);
    batch_ = states.cols();
    nn::BatchMap<A, Scalar> a = nn::batch_map<A>(action_.data(), batch_);
    a = out.template topRows<A>().array().tanh().matrix();
    return nn::batch_map<A>(std::as_const(action_).data(), batch_);
  }

  /// The network (trunk and heads).
  [[nodiscard]] Network& network() noexcept { return net_; }
  /// The network (trunk and heads).
  [[nodiscard]] const Network& network() const noexcept { return net_; }
  /// The options.
  [[nodiscard]] const PolicyOptions& options() const noexcept { return options_; }

 private:
  // log_std = clamp(raw, log_std_min, log_std_max), as torch.clamp.
  Scalar clamp_log_std(Scalar raw) const {
    const Scalar lo = Scalar(options_.log_std_min), hi = Scalar(options_.log_std_max);
    return raw < lo ? lo : (raw > hi ? hi : raw);
  }
  // One dimension of log pi: log N(z; mu, sigma) - log|d tanh(z)/dz|, with
  // log N(z; mu, sigma) = -eps^2 / 2 - log sigma - log sqrt(2 pi).
  Scalar log_prob_term(Scalar eps, Scalar log_std, Scalar z, Scalar a) const {
    const Scalar half_log_2pi = Scalar(0.5 * std::log(2.0 * std::numbers::pi));
    return -Scalar(0.5) * eps * eps - log_std - half_log_2pi - tanh_log_det_jacobian(z, a, options_.log_prob);
  }
  // d(-log|det J|)/dz: tutorial 2a (1 - a^2) / (1 - a^2 + 1e-6); exact 2 tanh(z) = 2a.
  Scalar d_neg_log_det_dz(Scalar a, Scalar one_minus_a2) const {
    if (options_.log_prob == LogProbForm::tutorial) return Scalar(2) * a * one_minus_a2 / (one_minus_a2 + Scalar(1e-6));
    return Scalar(2) * a;
  }

  // The sampling maths for columns [begin, begin + count) of the network's output, as array
  // expressions over the columns (Eigen vectorises exp, tanh and log; std:: does not):
  //   log_std = clamp(raw, min, max), sigma = exp(log_std), z = mu + sigma eps, a = tanh(z),
  //   log pi = sum_j (log N(z_j; mu_j, sigma_j) - log|d tanh(z_j)/dz_j|).
  void squash_columns(nn::Index begin, nn::Index count) {
    using Block = nn::ArrayMap<A, Scalar>;
    const nn::ConstBatchMap<2 * A, Scalar> out = net_.output_columns(begin, count);
    const nn::ConstArrayMap<A, Scalar> eps(eps_.data() + A * begin, A, count);
    Block sigma(sigma_.data() + A * begin, A, count);
    Block a(action_.data() + A * begin, A, count);
    nn::ArrayMap<1, Scalar> log_prob(log_prob_.data() + begin, 1, count);
    const Scalar lo = Scalar(options_.log_std_min), hi = Scalar(options_.log_std_max);
    const Scalar half_log_2pi = Scalar(0.5 * std::log(2.0 * std::numbers::pi));
    // log_std (held in sigma's buffer until the exp below) = clamp(raw, lo, hi); NaN stays NaN, as in torch.clamp
    sigma = out.template bottomRows<A>().array();
    sigma = (sigma < lo).select(lo, (sigma > hi).select(hi, sigma));
    // log N(z; mu, sigma) = -eps^2 / 2 - log sigma - log sqrt(2 pi)
    log_prob = (Scalar(-0.5) * eps.square() - sigma - half_log_2pi).colwise().sum();
    sigma = sigma.exp();
    a = (out.template topRows<A>().array() + sigma * eps).tanh();  // tanh(mu + sigma eps)
    if (options_.log_prob == LogProbForm::tutorial) {
      log_prob -= (Scalar(1) - a.square() + Scalar(1e-6)).log().colwise().sum();  // log(1 - a^2 + 1e-6)
    } else {
      for (nn::Index i = begin; i < begin + count; ++i) {  // the exact form needs z; rarely used
        for (int j = 0; j < A; ++j) {
          const std::size_t k = std::size_t(i) * A + std::size_t(j);
          const Scalar z = out(j, i - begin) + sigma_.data()[k] * eps_.data()[k];
          log_prob(0, i - begin) -= tanh_log_det_jacobian(z, action_.data()[k], options_.log_prob);
        }
      }
    }
  }

  void expects_batch(nn::Index cols) const {
    expects(cols >= 1 && cols <= max_batch_, "SquashedGaussianPolicy: batch size must be in [1, max_batch]");
  }
  // Columns of the workspaces: two batches of max_batch side by side (Network::load_pair's layout).
  static nn::Index pair_columns(nn::Index max_batch) { return Network::pair_offset(max_batch) + max_batch; }

  Network net_;
  PolicyOptions options_;
  AlignedBuffer<Scalar> eps_, sigma_, action_, log_prob_, grad_out_;
  nn::Index max_batch_;
  nn::Index batch_ = 0;       // columns of the last sample (sample_pair(): of `states`)
  nn::Index next_batch_ = 0;  // columns of sample_pair()'s next_states
  nn::Index next_begin_ = 0;  // and where they start
};

}  // namespace sac::rl
