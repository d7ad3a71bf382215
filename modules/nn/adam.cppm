// Adam (Kingma and Ba 2015) with PyTorch's arithmetic (torch.optim.Adam, no weight decay, no
// amsgrad): bias-corrected step size, eps added to sqrt(v_hat).
module;
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <span>
#include <string>

export module sac.nn:adam;

import sac.core;
import :float32_range;

export namespace sac::nn {

/// Adam's hyperparameters; defaults are PyTorch's, except lr, which is the tutorial's 3e-4.
struct AdamOptions {
  double lr = 3e-4;      ///< learning rate (the tutorial's table)
  double beta1 = 0.9;    ///< decay of the first moment (PyTorch's default)
  double beta2 = 0.999;  ///< decay of the second moment (PyTorch's default)
  double eps = 1e-8;     ///< added to sqrt(v_hat) (PyTorch's default)

  /// An error naming the first field outside its range: lr > 0, beta in [0, 1), eps >= 0, lr
  /// and eps finite in float32 (float32_range.cppm), and the first step's size lr / (1 - beta1)
  /// too (the step size lr / (1 - beta1^t) is largest at t = 1, and is converted to the scalar).
  [[nodiscard]] Expected<void> validate(const std::string& prefix = "adam") const {
    auto bad = [&](const std::string& what) { return fail(ErrorCode::invalid_options, prefix + what); };
    if (!positive_in_float32(lr)) return bad(".lr must be > 0 and finite in float32 (1.4e-45 to 3.4e38)");
    if (!(beta1 >= 0.0 && beta1 < 1.0)) return bad(".beta1 must be in [0, 1)");
    if (!(beta2 >= 0.0 && beta2 < 1.0)) return bad(".beta2 must be in [0, 1)");
    if (!non_negative_in_float32(eps)) return bad(".eps must be >= 0 and finite in float32 (at most 3.4e38)");
    if (!finite_in_float32(lr / (1.0 - beta1))) return bad(".lr / (1 - beta1), Adam's first step, must be at most 3.4e38 (float32's largest)");
    return ok();
  }
};

/// One parameter array and its gradient, for an Adam step over several arrays.
template <class Scalar>
struct ParameterGroup {
  std::span<Scalar> parameters;       ///< updated in place
  std::span<const Scalar> gradients;  ///< same size as parameters
};

/// Adam over a fixed set of parameters: `size` scalars, given to step() in the same order each time.
template <class Scalar = float>
class Adam {
 public:
  /// Moments for `size` parameters, zeroed; precondition: options.validate() succeeds.
  Adam(std::size_t size, AdamOptions options) : options_(options), m_(size), v_(size) {
    expects(options.validate().has_value(), "Adam: invalid options (validate them first)");
  }

  /// One step over a single parameter array.
  void step(std::span<Scalar> parameters, std::span<const Scalar> gradients) {
    step({ParameterGroup<Scalar>{parameters, gradients}});
  }
  /// One step over several arrays, whose sizes add up to size().
  void step(std::initializer_list<ParameterGroup<Scalar>> groups) {
    const StepCoefficients c = begin_step();
    std::size_t offset = 0;
    for (const ParameterGroup<Scalar>& group : groups) {
      apply(c, offset, group.parameters, group.gradients);
      offset += group.parameters.size();
    }
    expects(offset == m_.size(), "Adam::step: the groups must cover exactly the optimiser's parameters");
  }

  /// The scalars of one step t (PyTorch: step_size = lr / (1 - beta1^t), and the denominator
  /// sqrt(v) / sqrt(1 - beta2^t) + eps), in the parameters' type.
  struct StepCoefficients {
    Scalar neg_step;      ///< -lr / (1 - beta1^t)
    Scalar bc2_sqrt;      ///< sqrt(1 - beta2^t)
    Scalar b1, b2;        ///< beta1, beta2
    Scalar one_minus_b1;  ///< 1 - beta1
    Scalar one_minus_b2;  ///< 1 - beta2
    Scalar eps;           ///< eps
  };
  /// Starts step t + 1 and returns its scalars; then apply() updates the parameters piece by
  /// piece (pieces may go to different threads: each element's update reads only its own state).
  StepCoefficients begin_step() {
    ++t_;
    const double bias_correction1 = 1.0 - std::pow(options_.beta1, static_cast<double>(t_));
    const double bias_correction2 = 1.0 - std::pow(options_.beta2, static_cast<double>(t_));
    return {.neg_step = static_cast<Scalar>(-(options_.lr / bias_correction1)),
            .bc2_sqrt = static_cast<Scalar>(std::sqrt(bias_correction2)),
            .b1 = static_cast<Scalar>(options_.beta1),
            .b2 = static_cast<Scalar>(options_.beta2),
            .one_minus_b1 = static_cast<Scalar>(1.0 - options_.beta1),
            .one_minus_b2 = static_cast<Scalar>(1.0 - options_.beta2),
            .eps = static_cast<Scalar>(options_.eps)};
  }
  /// The step begun by begin_step() for the parameters [offset, offset + size) of the optimiser.
  void apply(const StepCoefficients& c, std::size_t offset, std::span<Scalar> parameters, std::span<const Scalar> gradients) {
    expects(parameters.size() == gradients.size(), "Adam::step: parameters and gradients differ in size");
    expects(offset + parameters.size() <= m_.size(), "Adam::step: more parameters than the optimiser holds");
    Scalar* __restrict const p = parameters.data();
    const Scalar* __restrict const g = gradients.data();
    Scalar* __restrict const m = m_.data() + offset;
    Scalar* __restrict const v = v_.data() + offset;
    // One pass, each element on its own, which the compiler vectorises. The square root is IEEE's
    // (__builtin_elementwise_sqrt: std::sqrt without errno, so a vector instruction), so every
    // element gets the bits of these scalar formulas wherever it sits: in a vector or in the
    // tail, in one piece or another. (Eigen's vectorised sqrt, under its default EIGEN_FAST_MATH,
    // is rsqrt and one Newton step, which differed from std::sqrt in the tail for about a third
    // of the inputs, so an element's bits depended on its position: docs/benchmarks.md.)
    for (std::size_t i = 0; i < parameters.size(); ++i) {
      const Scalar mi = m[i] * c.b1 + g[i] * c.one_minus_b1;         // m = beta1 m + (1 - beta1) g
      const Scalar vi = v[i] * c.b2 + g[i] * g[i] * c.one_minus_b2;  // v = beta2 v + (1 - beta2) g^2
      m[i] = mi;
      v[i] = vi;
      p[i] = p[i] + c.neg_step * mi / (__builtin_elementwise_sqrt(vi) / c.bc2_sqrt + c.eps);  // p -= lr / bc1 * m / (sqrt(v) / sqrt(bc2) + eps)
    }
  }

  /// Number of parameters.
  [[nodiscard]] std::size_t size() const noexcept { return m_.size(); }
  /// Steps taken so far (PyTorch's `state['step']`).
  [[nodiscard]] std::int64_t steps() const noexcept { return t_; }
  /// The hyperparameters.
  [[nodiscard]] const AdamOptions& options() const noexcept { return options_; }
  /// First moments.
  [[nodiscard]] std::span<Scalar> first_moments() noexcept { return m_.span(); }
  /// First moments.
  [[nodiscard]] std::span<const Scalar> first_moments() const noexcept { return m_.span(); }
  /// Second moments.
  [[nodiscard]] std::span<Scalar> second_moments() noexcept { return v_.span(); }
  /// Second moments.
  [[nodiscard]] std::span<const Scalar> second_moments() const noexcept { return v_.span(); }
  /// Sets the learning rate for the next steps (a schedule, as PyTorch's param_group["lr"] = lr);
  /// precondition: lr > 0, and lr / (1 - beta1) finite in float32 (a schedule's rates below the
  /// first one's, down to those float32 rounds to 0, are all valid).
  void set_learning_rate(double lr) {
    expects(lr > 0.0 && finite_in_float32(lr / (1.0 - options_.beta1)),
            "Adam::set_learning_rate: lr must be > 0, and lr / (1 - beta1) finite in float32");
    options_.lr = lr;
  }
  /// Sets the step count (restoring a checkpoint); precondition t >= 0.
  void set_steps(std::int64_t t) {
    expects(t >= 0, "Adam::set_steps: the step count cannot be negative");
    t_ = t;
  }

 private:
  AdamOptions options_;
  AlignedBuffer<Scalar> m_;
  AlignedBuffer<Scalar> v_;
  std::int64_t t_ = 0;
};

}  // namespace sac::nn
