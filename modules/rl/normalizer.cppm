// Running mean and variance of a stream of vectors (Gymnasium's RunningMeanStd: the parallel
// update of Chan, Golub and LeVeque, starting from mean 0, variance 1 and a count of 1e-4), and
// the two normalisations PPO's rollouts use with it: an observation as (x - mean) / sqrt(var +
// 1e-8) clipped to [-c, c] (NormalizeObservation), and a reward divided by the running standard
// deviation of the discounted return (NormalizeReward).
module;
#include <cmath>

export module sac.rl:normalizer;

import sac.core;
import sac.nn;

export namespace sac::rl {

/// Running mean and population variance of N-vectors, in double.
template <int N>
class RunningMeanStd {
 public:
  /// A vector of N doubles.
  using Vector = nn::Vector<N, double>;

  /// Adds one sample: a batch of one (mean x, variance 0, count 1) merged into the statistics.
  template <class X>
  void update(const nn::MatrixBase<X>& x) {
    const Vector sample = x.template cast<double>();
    const double total = count_ + 1.0;
    const Vector delta = sample - mean_;
    mean_ += delta / total;                                              // mean + delta n_b / n
    var_ = (var_ * count_ + delta.array().square().matrix() * (count_ / total)) / total;  // (M_a + M_b + delta^2 n_a n_b / n) / n
    count_ = total;
  }
  /// The mean.
  [[nodiscard]] const Vector& mean() const noexcept { return mean_; }
  /// The (population) variance.
  [[nodiscard]] const Vector& variance() const noexcept { return var_; }
  /// The number of samples seen plus the initial 1e-4.
  [[nodiscard]] double count() const noexcept { return count_; }
  /// Whether (mean, variance, count) could be statistics: finite, variance >= 0, count > 0.
  [[nodiscard]] static bool valid_state(const Vector& mean, const Vector& variance, double count) {
    return mean.allFinite() && variance.allFinite() && (variance.array() >= 0.0).all() && std::isfinite(count) && count > 0.0;
  }
  /// Sets the statistics (restoring a checkpoint); precondition: valid_state(mean, variance, count).
  void set_state(const Vector& mean, const Vector& variance, double count) {
    expects(valid_state(mean, variance, count), "RunningMeanStd::set_state: the statistics must be finite, the variance >= 0, the count > 0");
    mean_ = mean;
    var_ = variance;
    count_ = count;
  }

 private:
  Vector mean_ = Vector::Zero();
  Vector var_ = Vector::Ones();
  double count_ = 1e-4;
};

/// Observation normalisation: clip((x - mean) / sqrt(var + 1e-8), -clip, clip), in Scalar.
template <class Scalar, int N, class X>
[[nodiscard]] nn::Vector<N, Scalar> normalize_observation(const RunningMeanStd<N>& rms, const nn::MatrixBase<X>& x, double clip) {
  nn::Vector<N, Scalar> out;
  for (int j = 0; j < N; ++j) {
    const double z = (double(x[j]) - rms.mean()[j]) / std::sqrt(rms.variance()[j] + 1e-8);
    out[j] = Scalar(z < -clip ? -clip : (z > clip ? clip : z));
  }
  return out;
}

/// Reward scaling by the running standard deviation of the discounted return (Gymnasium's
/// NormalizeReward, then CleanRL's clip): G <- gamma (1 - terminated) G + r with this step's
/// `terminated`, the statistics take G, and the reward becomes clip(r / sqrt(var(G) + 1e-8),
/// -clip, clip). As in Gymnasium, a terminating step drops the return before it, and a truncated
/// episode's return carries into the next.
class RewardScaler {
 public:
  /// A scaler for discount `gamma` that clips scaled rewards to [-clip, clip].
  RewardScaler(double gamma, double clip) : gamma_(gamma), clip_(clip) {
    expects(gamma >= 0.0 && gamma <= 1.0 && clip > 0.0, "RewardScaler: gamma must be in [0, 1] and clip > 0");
  }
  /// Takes one reward (and whether its step terminated) and returns it scaled.
  double scale(double reward, bool terminated) {
    discounted_ = discounted_ * gamma_ * (terminated ? 0.0 : 1.0) + reward;
    stats_.update(nn::Vector<1, double>(discounted_));
    const double r = reward / std::sqrt(stats_.variance()[0] + 1e-8);
    return r < -clip_ ? -clip_ : (r > clip_ ? clip_ : r);
  }
  /// The statistics of the discounted return.
  [[nodiscard]] const RunningMeanStd<1>& statistics() const noexcept { return stats_; }

 private:
  double gamma_, clip_;
  double discounted_ = 0.0;
  RunningMeanStd<1> stats_;
};

}  // namespace sac::rl
