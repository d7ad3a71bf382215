// Test support: central finite differences in double precision against an analytic gradient.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <span>
#include <vector>

namespace sac::test {

/// Result of comparing an analytic gradient with central differences.
struct GradCheck {
  double max_rel_error = 0.0;  ///< max over entries of |a - n| / max(1e-4, |a| + |n|): below 1e-4 the error counts absolutely
  double max_abs_numeric = 0.0;  ///< largest numeric entry (a check that all entries are 0 proves little)
  std::size_t checked = 0;       ///< entries compared
};

/// Perturbs each entry of `x` by +-h, evaluates `loss()` and compares (L(x+h) - L(x-h)) / 2h with
/// `analytic` (same size as x). `loss` must read x through the same storage.
template <class Loss>
GradCheck check_gradient(std::span<double> x, std::span<const double> analytic, Loss&& loss, double h = 1e-6) {
  GradCheck r;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double saved = x[i];
    x[i] = saved + h;
    const double up = loss();
    x[i] = saved - h;
    const double down = loss();
    x[i] = saved;
    const double numeric = (up - down) / (2.0 * h);
    const double a = analytic[i];
    const double rel = std::abs(a - numeric) / std::max(1e-4, std::abs(a) + std::abs(numeric));
    r.max_rel_error = std::max(r.max_rel_error, rel);
    r.max_abs_numeric = std::max(r.max_abs_numeric, std::abs(numeric));
    ++r.checked;
  }
  return r;
}

}  // namespace sac::test
