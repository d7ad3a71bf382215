// The twin soft Q critic (the tutorial's TwinQCritic): Q1 and Q2, each an MLP on concat(s, a).
// A critic is a value: copying it gives the target network, which polyak_update() then moves.
// With twin = false only Q1 is used (the single-Q ablation).
module;
#include <cstddef>
#include <span>
#include <utility>

export module sac.rl:critic;

import sac.core;
import sac.nn;

export namespace sac::rl {

/// min(Q1, Q2) as torch.min computes it: std::min's value, except that a NaN in either gives NaN
/// (std::min(q1, q2) would return q1 when q2 is NaN, hiding a diverged critic).
template <class Scalar>
[[nodiscard]] Scalar min_q(Scalar q1, Scalar q2) {
  return q2 < q1 || q2 != q2 ? q2 : q1;
}

/// A critic's loss L = mean((q - y)^2) over the batch, returned; writes dL/dq = 2 (q - y) / B into g.
template <class Scalar>
Scalar mse_gradient(nn::ConstBatchMap<1, Scalar> q, nn::ConstBatchMap<1, Scalar> y, nn::BatchMap<1, Scalar> g) {
  const nn::Index b = q.cols();
  g = q - y;
  const Scalar loss = g.squaredNorm() / Scalar(b);
  g *= Scalar(2) / Scalar(b);
  return loss;
}

/// Q1(s, a) and Q2(s, a) for S-dimensional states and A-dimensional actions.
template <int S, int A, class H = nn::Hidden<256, 256>, class Scalar = float>
class TwinCritic {
 public:
  using Network = nn::Mlp<S + A, 1, H, Scalar>;  ///< one Q network
  static constexpr int state_size = S;           ///< dim(S)
  static constexpr int action_size = A;          ///< dim(A)

  /// Q1 then Q2 initialised from `rng` as PyTorch's layers, workspaces for max_batch samples.
  TwinCritic(Rng& rng, nn::Index max_batch, bool twin = true)
      : q1_(rng, max_batch),
        q2_(rng, max_batch),
        input_(std::size_t(S + A) * std::size_t(max_batch)),
        columns_(2 * std::size_t(Network::pair_offset(max_batch))),
        dy_(2 * std::size_t(Network::pair_offset(max_batch))),
        twin_(twin) {}

  /// Evaluates Q1 (and Q2 when twin) on the columns of concat(states, actions); with a two-thread
  /// runner Q1 and Q2 run at once (the same bits: they share no data), or, with one wide critic
  /// (splits_single()), two halves of Q1's columns do (the same bits: columns are independent).
  template <class X, class U>
  void forward(const nn::MatrixBase<X>& states, const nn::MatrixBase<U>& actions, PairRunner* runner = nullptr) {
    const nn::ConstBatchMap<S + A, Scalar> x = load_input(states, actions);
    if (splits_single(runner)) {
      q1_.load(x);
      Network::split_columns(batch_, runner, [&](nn::Index begin, nn::Index count) { q1_.forward_columns(begin, count); });
      return;
    }
    both([&] { (void)q1_.forward(x); }, [&] { (void)q2_.forward(x); }, runner);
  }
  /// Whether a runner splits Q1's own work in single-Q mode (forward(), backward(), single_step()):
  /// two threads and a network wide enough to pay for the hand-overs (as the policy's threshold).
  [[nodiscard]] bool splits_single(const PairRunner* runner) const noexcept {
    return !twin_ && spread_single && runner != nullptr && runner->threads() == 2;
  }
  /// Whether Q1 is wide enough to be split over two threads in single-Q mode.
  static constexpr bool spread_single = Network::macs_per_sample >= 16384;
  /// Writes concat(states, actions) into the critic's input workspace and returns it (S + A x B),
  /// for callers that run each network's forward themselves (see each()).
  template <class X, class U>
  nn::ConstBatchMap<S + A, Scalar> load_input(const nn::MatrixBase<X>& states, const nn::MatrixBase<U>& actions) {
    static_assert(X::RowsAtCompileTime == S, "SAC_CRITIC_STATE_ROWS_MISMATCH: states must have S rows");
    static_assert(U::RowsAtCompileTime == A, "SAC_CRITIC_ACTION_ROWS_MISMATCH: actions must have A rows");
    expects(states.cols() == actions.cols(), "TwinCritic::forward: states and actions differ in batch size");
    batch_ = states.cols();
    nn::BatchMap<S + A, Scalar> x = nn::batch_map<S + A>(input_.data(), batch_);
    if constexpr (X::RowsAtCompileTime == S && U::RowsAtCompileTime == A) {  // (else the checks above are the only errors)
      x.template topRows<S>() = states;
      x.template bottomRows<A>() = actions;
    }
    return nn::batch_map<S + A>(std::as_const(input_).data(), batch_);
  }
  /// Calls f(Q1's network, 0) and, when twin, f(Q2's network, 1): at once on a two-thread runner,
  /// so f must touch only what belongs to its network index.
  template <class F>
  void each(F&& f, PairRunner* runner = nullptr) {
    both([&] { f(q1_, 0); }, [&] { f(q2_, 1); }, runner);
  }
  /// Q_i's network, i = 0 (Q1) or 1 (Q2).
  [[nodiscard]] Network& network(int i) noexcept { return i == 0 ? q1_ : q2_; }
  /// Both networks' products from their next load on (nn::Sequential::set_products).
  void set_products(nn::Products p) {
    q1_.set_products(p);
    q2_.set_products(p);
  }
  /// Q1 of the last forward, 1 x B.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> q1() const { return q1_.output(); }
  /// Q2 of the last forward, 1 x B (Q1 again in single-Q mode).
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> q2() const { return twin_ ? q2_.output() : q1_.output(); }

  /// Stores dL/dparameters given dL/dQ1 and dL/dQ2 (the latter ignored in single-Q mode); a
  /// two-thread runner runs Q1 and Q2 at once, or pipelines Q1's backward when splits_single().
  template <class G1, class G2>
  void backward(const nn::MatrixBase<G1>& grad_q1, const nn::MatrixBase<G2>& grad_q2, PairRunner* runner = nullptr) {
    if (splits_single(runner)) {
      q1_.backward(grad_q1, *runner);
      return;
    }
    both([&] { q1_.backward(grad_q1); }, [&] { q2_.backward(grad_q2); }, runner);
  }
  /// dL/da (A x B, written to `grad_actions`) given dL/dQ1 and dL/dQ2, without computing any
  /// weight gradient: the actor's gradient flows through the critic, which stays untouched.
  template <class G1, class G2, class GA>
  void backward_actions(const nn::MatrixBase<G1>& grad_q1, const nn::MatrixBase<G2>& grad_q2,
                        const nn::MatrixBase<GA>& grad_actions, PairRunner* runner = nullptr) {
    static_assert(G1::RowsAtCompileTime == 1 && G2::RowsAtCompileTime == 1, "SAC_CRITIC_GRADIENT_ROWS_MISMATCH: dL/dQ has one row");
    static_assert(GA::RowsAtCompileTime == A, "SAC_CRITIC_ACTION_ROWS_MISMATCH: dL/da must have A rows");
    if constexpr (G1::RowsAtCompileTime == 1 && G2::RowsAtCompileTime == 1 && GA::RowsAtCompileTime == A) {  // (else those are the only errors)
      auto& out = const_cast<nn::MatrixBase<GA>&>(grad_actions);
      both([&] { (void)q1_.backward_input(grad_q1); }, [&] { (void)q2_.backward_input(grad_q2); }, runner);
      out = q1_.input_gradient().template bottomRows<A>();
      if (twin_) out += q2_.input_gradient().template bottomRows<A>();
    }
  }

  /// dL/da (A x B, written to `grad_actions`) given dL/dmin(Q1, Q2) per column of the last forward,
  /// without computing any weight gradient. min(Q1, Q2)'s derivative is the smaller critic's, so
  /// each column goes back through that critic alone: each network runs its backward on its own
  /// columns, about half the batch, instead of on all of them with zeros for the rest. A tie (or a
  /// NaN) sends half of the gradient through each, as torch.min's derivative does. The result is
  /// backward_actions() with those gradients (bit for bit where the tiled kernels serve, see
  /// Sequential::backward_input_columns).
  template <class GM, class GA>
  void backward_min_actions(const nn::MatrixBase<GM>& grad_min, const nn::MatrixBase<GA>& grad_actions,
                            PairRunner* runner = nullptr) {
    static_assert(GM::RowsAtCompileTime == 1, "SAC_CRITIC_GRADIENT_ROWS_MISMATCH: dL/dmin Q has one row");
    static_assert(GA::RowsAtCompileTime == A, "SAC_CRITIC_ACTION_ROWS_MISMATCH: dL/da must have A rows");
    if constexpr (GM::RowsAtCompileTime == 1 && GA::RowsAtCompileTime == A) {  // (else the checks above are the only errors)
      min_actions_backward(grad_min, grad_actions, runner);
    }
  }

  /// In single-Q mode, a whole critic step split over two threads when splits_single(runner):
  /// Q1(s, a), L = mean((Q1 - y)^2) with dL/dQ1 in `g`, the backward, then single_step(). Returns L.
  template <class X, class U>
  Scalar single_update(const nn::MatrixBase<X>& states, const nn::MatrixBase<U>& actions, nn::ConstBatchMap<1, Scalar> y,
                       nn::BatchMap<1, Scalar> g, nn::Adam<Scalar>& adam, const typename nn::Adam<Scalar>::StepCoefficients& c,
                       TwinCritic* target, Scalar tau, PairRunner* runner) {
    forward(states, actions, runner);                   // Q1 by column halves
    const Scalar loss = mse_gradient(q1(), y, g);
    backward(g, g, runner);                             // pipelined
    single_step(adam, c, target, tau, runner);          // Adam (and Polyak) by parameter halves
    return loss;
  }
  /// In single-Q mode, the Adam step begun with coefficients `c` on Q1's parameters and, if
  /// `target` is given, its Q1' moved towards them by tau: two halves of the parameters at once
  /// when splits_single(runner) (each element's step is its own: the same bits), else in one go.
  void single_step(nn::Adam<Scalar>& adam, const typename nn::Adam<Scalar>::StepCoefficients& c, TwinCritic* target, Scalar tau,
                   PairRunner* runner) {
    expects(!twin_, "TwinCritic::single_step: for single-Q mode only");
    const std::span<Scalar> p = q1_.parameters();
    const std::span<const Scalar> g = std::as_const(q1_).gradients();
    // (the target's span taken here, once: handing parameters out for writing marks a network's
    // copies of W out of date, which two threads must not do at once)
    const std::span<Scalar> target_p = target != nullptr ? target->q1_.parameters() : std::span<Scalar>{};
    auto part = [&](std::size_t begin, std::size_t count) {
      adam.apply(c, begin, p.subspan(begin, count), g.subspan(begin, count));
      if (target != nullptr) {
        nn::polyak_update(target_p.subspan(begin, count), std::as_const(q1_).parameters().subspan(begin, count), tau);
      }
    };
    const std::size_t half = p.size() / 2;
    if (splits_single(runner)) {
      runner->run([&] { part(0, half); }, [&] { part(half, p.size() - half); });
    } else {
      part(0, p.size());
    }
  }
  /// One step of `adam` (made for parameter_count() parameters) on Q1's and, when twin, Q2's
  /// parameters from their gradients.
  void adam_step(nn::Adam<Scalar>& adam) {
    if (twin_) {
      adam.step({{q1_.parameters(), q1_.gradients()}, {q2_.parameters(), q2_.gradients()}});
    } else {
      adam.step(q1_.parameters(), q1_.gradients());
    }
  }

  /// Whether Q2 is in use.
  [[nodiscard]] bool twin() const noexcept { return twin_; }
  /// Q1's network.
  [[nodiscard]] Network& q1_network() noexcept { return q1_; }
  /// Q2's network.
  [[nodiscard]] Network& q2_network() noexcept { return q2_; }
  /// Q1's network.
  [[nodiscard]] const Network& q1_network() const noexcept { return q1_; }
  /// Q2's network.
  [[nodiscard]] const Network& q2_network() const noexcept { return q2_; }
  /// Parameters in use, in order: Q1's then (when twin) Q2's.
  [[nodiscard]] std::size_t parameter_count() const noexcept {
    return Network::parameter_count * (twin_ ? 2 : 1);
  }

 private:
  // backward_min_actions() once its operands' rows are checked.
  template <class GM, class GA>
  void min_actions_backward(const nn::MatrixBase<GM>& grad_min, const nn::MatrixBase<GA>& grad_actions, PairRunner* runner) {
    auto& out = const_cast<nn::MatrixBase<GA>&>(grad_actions);
    expects(grad_min.cols() == batch_ && out.cols() == batch_,
            "TwinCritic::backward_min_actions: the gradients must match the last forward's batch");
    if (!twin_) {  // min(Q1) = Q1: every column through Q1
      out = q1_.backward_input(grad_min).template bottomRows<A>();
      return;
    }
    const nn::ConstBatchMap<1, Scalar> q1 = q1_.output(), q2 = q2_.output();
    const std::size_t half = dy_.size() / 2;  // (a multiple of column_alignment: Q2's half stays aligned for its map)
    nn::Index* const columns[2] = {columns_.data(), columns_.data() + half};
    Scalar* const dy[2] = {dy_.data(), dy_.data() + half};
    nn::Index count[2] = {0, 0};
    bool tie = false;
    for (nn::Index j = 0; j < batch_; ++j) {
      const Scalar g = grad_min(0, j);
      // The critic whose value is min(Q1, Q2) takes the column; Q1 = Q2 (or a NaN): g / 2 through each.
      const int first = q2(0, j) < q1(0, j) ? 1 : 0, last = q1(0, j) < q2(0, j) ? 0 : 1;
      const Scalar share = first == last ? g : g / Scalar(2);
      for (int i = first; i <= last; ++i) {
        columns[i][count[i]] = j;
        dy[i][count[i]++] = share;
      }
      tie = tie || first != last;
    }
    each([&](Network& q, int i) {
      (void)q.backward_input_columns(nn::batch_map<1>(std::as_const(dy_).data() + i * half, count[i]),
                                     std::span<const nn::Index>(columns[i], std::size_t(count[i])));
    }, runner);
    if (tie) out.setZero();  // a tied column adds both halves into its entry
    for (int i = 0; i < 2; ++i) {
      const nn::ConstBatchMap<S + A, Scalar> dx = network(i).input_gradient();
      for (nn::Index c = 0; c < count[i]; ++c) {
        if (tie) {
          out.col(columns[i][c]) += dx.col(c).template bottomRows<A>();
        } else {
          out.col(columns[i][c]) = dx.col(c).template bottomRows<A>();
        }
      }
    }
  }

  // Q1's work and, when twin, Q2's: at once on a two-thread runner, else one after the other.
  template <class F1, class F2>
  void both(F1&& f1, F2&& f2, PairRunner* runner) {
    if (!twin_) {
      f1();
    } else if (runner != nullptr) {
      runner->run(f1, f2);
    } else {
      f1();
      f2();
    }
  }

  Network q1_, q2_;
  AlignedBuffer<Scalar> input_;
  AlignedBuffer<nn::Index> columns_;  // backward_min_actions: Q1's columns, then (from halfway on) Q2's
  AlignedBuffer<Scalar> dy_;          // and their dL/dmin Q, in the same two halves
  nn::Index batch_ = 0;
  bool twin_;
};

/// theta' <- tau theta + (1 - tau) theta' for both Q networks (the soft target update).
template <int S, int A, class H, class Scalar>
void polyak_update(TwinCritic<S, A, H, Scalar>& target, const TwinCritic<S, A, H, Scalar>& online, Scalar tau) {
  nn::polyak_update(target.q1_network().parameters(), online.q1_network().parameters(), tau);
  if (online.twin()) nn::polyak_update(target.q2_network().parameters(), online.q2_network().parameters(), tau);
}

}  // namespace sac::rl
