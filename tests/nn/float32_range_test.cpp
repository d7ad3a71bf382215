#include <doctest/doctest.h>

#include <cmath>
#include <limits>

import sac.nn;

namespace float32_range_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

using sac::nn::exp_in_float32;
using sac::nn::finite_in_float32;
using sac::nn::non_negative_in_float32;
using sac::nn::positive_in_float32;

constexpr double inf = std::numeric_limits<double>::infinity();
constexpr double nan = std::numeric_limits<double>::quiet_NaN();
constexpr double flt_max = double(std::numeric_limits<float>::max());
constexpr double flt_tiny = double(std::numeric_limits<float>::denorm_min());

TEST_CASE("finite_in_float32 takes what converts to a finite float32, and no double beyond it") {
  for (double x : {0.0, -0.0, 1.0, -1e38, 1e-300, flt_max, -flt_max}) {
    CAPTURE(x);
    CHECK(finite_in_float32(x));
    CHECK(std::isfinite(static_cast<float>(x)));
  }
  for (double x : {1e39, -1e39, 1e300, inf, -inf, nan}) {
    CAPTURE(x);
    CHECK_FALSE(finite_in_float32(x));  // each would be +-inf (or NaN) as a float32
  }
  // A double just above float32's largest: refused, though it rounds to that value (the check
  // errs on the safe side by less than half a float32 ulp).
  CHECK_FALSE(finite_in_float32(std::nextafter(flt_max, inf)));
}

TEST_CASE("positive_in_float32 takes what stays above 0 in float32; non_negative_in_float32 takes 0 too") {
  for (double x : {flt_tiny, 1e-40, 3e-4, flt_max}) {
    CAPTURE(x);
    CHECK(positive_in_float32(x));
    CHECK(static_cast<float>(x) > 0.0f);
    CHECK(non_negative_in_float32(x));
  }
  CHECK(static_cast<float>(1e-50) == 0.0f);  // what the check guards against: a positive rate that is 0 in float32
  for (double x : {0.0, 1e-50, flt_tiny / 4, -1e-3, 1e39, inf, nan}) {
    CAPTURE(x);
    CHECK_FALSE(positive_in_float32(x));
  }
  CHECK(non_negative_in_float32(0.0));
  CHECK(non_negative_in_float32(1e-50));
  for (double x : {-1e-300, -1.0, 1e39, inf, nan}) {
    CAPTURE(x);
    CHECK_FALSE(non_negative_in_float32(x));
  }
}

TEST_CASE("exp_in_float32's bound keeps exp(x) finite and above 0 in float32, and is close to where it overflows") {
  constexpr double bound = sac::nn::float32_exp_bound;
  CHECK(exp_in_float32(bound));
  CHECK(exp_in_float32(-bound));
  CHECK(exp_in_float32(0.0));
  const float high = std::exp(static_cast<float>(bound)), low = std::exp(static_cast<float>(-bound));
  CHECK(std::isfinite(high));
  CHECK(low > 0.0f);
  CHECK(std::isinf(std::exp(static_cast<float>(bound + 0.05))));  // log(3.4e38) = 88.72
  for (double x : {bound + 1e-9, -bound - 1e-9, 89.0, 1e300, -inf, nan}) {
    CAPTURE(x);
    CHECK_FALSE(exp_in_float32(x));
  }
}

}  // namespace float32_range_test
