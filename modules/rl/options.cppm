// SAC's hyperparameters, defaults from the tutorial's table, validated into an Error naming the
// field and its constraint.
module;
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>

export module sac.rl:options;

import sac.core;
import sac.nn;
import :policy;

export namespace sac::rl {

/// The largest batch_size SacOptions and Td3Options take. Every network keeps workspaces of
/// batch_size columns: at hidden 256 on Pendulum about 18 KB a sample in float32 and 25 KB in
/// bfloat16 (`sac train --batch-size 65536` peaks at 1.25 and 1.73 GB).
inline constexpr int max_batch_size = 65536;

/// The batch_size check of SacOptions and Td3Options: 1 to max_batch_size.
[[nodiscard]] inline Expected<void> validate_batch_size(int batch_size) {
  if (batch_size < 1 || batch_size > max_batch_size) {
    return fail(ErrorCode::invalid_options,
                "batch_size must be in [1, " + std::to_string(max_batch_size) + "], not " + std::to_string(batch_size));
  }
  return ok();
}

/// The `products` check of SacOptions and Td3Options: bfloat16 needs a build with AVX512-BF16.
[[nodiscard]] inline Expected<void> validate_products(nn::Products products) {
  if (products == nn::Products::bfloat16 && !nn::bf16_gemm_available) {
    return fail(ErrorCode::invalid_options, "products = bfloat16 needs a build with AVX512-BF16 (SAC_NATIVE=ON on a CPU that has it)");
  }
  return ok();
}

/// Nothing when option `name` = x is > 0 and finite in float32, else the invalid_options Error that says so.
[[nodiscard]] inline Expected<void> positive_option(const char* name, double x) {
  if (nn::positive_in_float32(x)) return ok();
  return fail(ErrorCode::invalid_options, std::string(name) + " must be > 0 and finite in float32 (1.4e-45 to 3.4e38)");
}
/// Nothing when option `name` = x is >= 0 and finite in float32, else the invalid_options Error that says so.
[[nodiscard]] inline Expected<void> non_negative_option(const char* name, double x) {
  if (nn::non_negative_in_float32(x)) return ok();
  return fail(ErrorCode::invalid_options, std::string(name) + " must be >= 0 and finite in float32 (at most 3.4e38)");
}

/// One learning rate of an options struct, with its field's name.
struct NamedRate {
  const char* name;  ///< the field, e.g. "actor_lr"
  double lr;         ///< its value
};

/// The Adam fields of SacOptions, Td3Options and PpoOptions, checked as nn::AdamOptions::validate
/// checks them (so the agents' optimisers take them) in the options' own names: each rate > 0
/// and finite in float32, adam_beta1 and adam_beta2 in [0, 1), adam_eps >= 0 and finite in
/// float32, and each rate's first step rate / (1 - adam_beta1) finite in float32.
[[nodiscard]] inline Expected<void> validate_adam(std::initializer_list<NamedRate> rates, double adam_beta1, double adam_beta2,
                                                  double adam_eps) {
  auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, what); };
  for (const NamedRate& r : rates) {
    if (Expected<void> v = positive_option(r.name, r.lr); !v) return v;
  }
  if (!(adam_beta1 >= 0.0 && adam_beta1 < 1.0)) return bad("adam_beta1 must be in [0, 1)");
  if (!(adam_beta2 >= 0.0 && adam_beta2 < 1.0)) return bad("adam_beta2 must be in [0, 1)");
  if (Expected<void> v = non_negative_option("adam_eps", adam_eps); !v) return v;
  for (const NamedRate& r : rates) {
    if (!nn::finite_in_float32(r.lr / (1.0 - adam_beta1))) {
      return bad(std::string(r.name) + " / (1 - adam_beta1), Adam's first step, must be at most 3.4e38 (float32's largest)");
    }
  }
  return ok();
}

/// How the temperature alpha is set.
enum class AlphaMode : std::uint8_t {
  automatic,  ///< tuned by gradient descent on log_alpha towards target_entropy (the tutorial's default)
  fixed,      ///< held at `alpha` (0.2 for the ablation; 0 for no entropy bonus, TD3-like)
};

/// Everything an Agent's update needs to know; defaults are the tutorial's table.
struct SacOptions {
  double actor_lr = 3e-4;         ///< Adam learning rate of the policy (tutorial)
  double critic_lr = 3e-4;        ///< Adam learning rate of both critics (tutorial)
  double alpha_lr = 3e-4;         ///< Adam learning rate of log_alpha (tutorial)
  double gamma = 0.99;            ///< discount (tutorial)
  double tau = 0.005;             ///< Polyak coefficient of the target critics (tutorial)
  int batch_size = 256;           ///< transitions per update (tutorial), 1 to max_batch_size
  AlphaMode alpha_mode = AlphaMode::automatic;  ///< tuned alpha (tutorial's auto_alpha=True)
  double alpha = 0.2;             ///< alpha when fixed (the tutorial's alpha=0.2 argument)
  double initial_log_alpha = 0.0; ///< log_alpha at the start when tuned (tutorial: zeros, so alpha = 1)
  std::optional<double> target_entropy;  ///< H_target; unset means -dim(A) (tutorial)
  bool twin_critics = true;       ///< min of two critics; false is the single-Q ablation
  PolicyOptions policy{};         ///< log_std bounds [-20, 2] and the log-prob form (tutorial)
  double adam_beta1 = 0.9;        ///< Adam's beta1 for all three optimisers (PyTorch default)
  double adam_beta2 = 0.999;      ///< Adam's beta2 (PyTorch default)
  double adam_eps = 1e-8;         ///< Adam's eps (PyTorch default)
  int threads = 1;                ///< 1, or 2 to split each update over two cores (the same bits either way)
  /// The hidden-by-hidden layers' products in the update and in act (nn::Products): float32 (the
  /// default), or bfloat16 operands with float sums: 1.5-1.7x the updates/s at hidden 256 on one
  /// core and act in about two thirds of the time, other bits (AVX512-BF16 builds only).
  nn::Products products = nn::Products::float32;

  /// The first invalid field, as an Error whose detail names the field and the constraint.
  [[nodiscard]] Expected<void> validate() const {
    auto bad = [](const std::string& what) { return fail(ErrorCode::invalid_options, what); };
    if (Expected<void> a = validate_adam({{"actor_lr", actor_lr}, {"critic_lr", critic_lr}, {"alpha_lr", alpha_lr}}, adam_beta1,
                                         adam_beta2, adam_eps);
        !a) {
      return a;
    }
    if (!(gamma >= 0.0 && gamma <= 1.0)) return bad("gamma must be in [0, 1]");
    if (!(tau > 0.0 && tau <= 1.0)) return bad("tau must be in (0, 1]");
    if (Expected<void> b = validate_batch_size(batch_size); !b) return b;
    if (Expected<void> v = non_negative_option("alpha", alpha); !v) return v;
    if (!nn::exp_in_float32(initial_log_alpha)) {
      return bad("initial_log_alpha must be in [-88.7, 88.7] (alpha = exp(initial_log_alpha) finite and above 0 in float32)");
    }
    if (target_entropy && !nn::finite_in_float32(*target_entropy)) return bad("target_entropy must be finite in float32 (|H| <= 3.4e38)");
    if (!nn::exp_in_float32(policy.log_std_min) || !nn::exp_in_float32(policy.log_std_max)) {
      return bad("policy.log_std_min and policy.log_std_max must be in [-88.7, 88.7] (sigma = exp(log sigma) finite and above 0 in float32)");
    }
    if (!(policy.log_std_min < policy.log_std_max)) return bad("policy.log_std_min must be < policy.log_std_max");
    if (threads != 1 && threads != 2) return bad("threads must be 1 or 2");
    return validate_products(products);
  }
};

}  // namespace sac::rl
