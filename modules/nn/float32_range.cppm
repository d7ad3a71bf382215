// What "finite" means for an option that the networks hold in float32. Options are doubles, the
// agents compute in float32 (their default scalar): a double beyond float32's range converts to
// +-inf there (1e300 as a learning rate, 1e39 as alpha), and an option used as exp(x) (log alpha,
// log sigma) overflows float32 long before x does. The validate() functions check these ranges,
// so such options are refused before a run, not found as a NaN (or an unsaveable checkpoint) after.
module;
#include <limits>

export module sac.nn:float32_range;

export namespace sac::nn {

/// float32's largest finite value, 3.4e38, as a double.
inline constexpr double float32_max = double(std::numeric_limits<float>::max());
/// float32's smallest positive value, 1.4e-45 (a subnormal), as a double.
inline constexpr double float32_min_positive = double(std::numeric_limits<float>::denorm_min());
/// The bound on |x| of an option used as exp(x): exp(88.7) = 3.3e38 is finite in float32 and
/// exp(-88.7) = 3.0e-39 above 0 (log(3.4e38) = 88.72).
inline constexpr double float32_exp_bound = 88.7;

/// Whether `x` is finite once converted to float32: not NaN, and |x| <= float32_max.
[[nodiscard]] constexpr bool finite_in_float32(double x) noexcept { return x >= -float32_max && x <= float32_max; }
/// Whether `x` is >= 0 and finite in float32.
[[nodiscard]] constexpr bool non_negative_in_float32(double x) noexcept { return x >= 0.0 && x <= float32_max; }
/// Whether `x` is > 0 and finite once converted to float32 (a double below 1.4e-45 converts to 0).
[[nodiscard]] constexpr bool positive_in_float32(double x) noexcept {
  return x >= float32_min_positive && x <= float32_max;
}
/// Whether exp(x) is finite and above 0 in float32: |x| <= float32_exp_bound.
[[nodiscard]] constexpr bool exp_in_float32(double x) noexcept { return x >= -float32_exp_bound && x <= float32_exp_bound; }

}  // namespace sac::nn
