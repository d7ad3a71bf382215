// RunningMeanStd, observation normalisation and reward scaling against their definitions
// (Gymnasium's wrappers), computed here in two passes.
#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

import sac.rl;

namespace normalizer_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

TEST_CASE("RunningMeanStd: the prior (mean 0, var 1, count 1e-4) merged with the samples' two-pass moments") {
  sac::rl::RunningMeanStd<2> rms;
  sac::Rng rng(3);
  std::vector<Eigen::Vector2d> xs;
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector2d x(3.0 + 2.0 * rng.normal_double(), -1.0 + 0.5 * rng.normal_double());
    xs.push_back(x);
    rms.update(x.cast<float>());
  }
  const double n = 500.0, prior = 1e-4;
  for (int j = 0; j < 2; ++j) {
    double mean = 0;
    for (const auto& x : xs) mean += double(float(x[j])) / n;
    double m2 = 0;
    for (const auto& x : xs) m2 += (double(float(x[j])) - mean) * (double(float(x[j])) - mean);
    // Chan et al.'s merge of (0, 1, prior) with (mean, m2 / n, n)
    const double total = prior + n;
    const double merged_mean = mean * n / total;
    const double merged_var = (prior * 1.0 + m2 + mean * mean * prior * n / total) / total;
    CHECK(rms.mean()[j] == doctest::Approx(merged_mean).epsilon(1e-12));
    CHECK(rms.variance()[j] == doctest::Approx(merged_var).epsilon(1e-10));
  }
  CHECK(rms.count() == doctest::Approx(500.0001).epsilon(1e-15));

  const sac::rl::Observation<2> far(1000.0f, -1.0f);
  const auto z = sac::rl::normalize_observation<float>(rms, far, 10.0);
  CHECK(z[0] == 10.0f);  // clipped
  CHECK(double(z[1]) == doctest::Approx((-1.0 - rms.mean()[1]) / std::sqrt(rms.variance()[1] + 1e-8)).epsilon(1e-6));
}

TEST_CASE("RewardScaler: G = gamma (1 - terminated) G + r, r / sqrt(var(G) + 1e-8), clipped") {
  const double gamma = 0.9;
  sac::rl::RewardScaler scaler(gamma, 2.0);
  const std::vector<double> rewards = {1.0, -2.0, 0.5, 3.0, 1.0, -1.0, 100.0};
  const std::vector<bool> terminated = {false, false, true, false, false, false, false};
  std::vector<double> gs;
  double g = 0;
  for (std::size_t t = 0; t < rewards.size(); ++t) {
    g = g * gamma * (terminated[t] ? 0.0 : 1.0) + rewards[t];  // a terminating step drops the return before it
    gs.push_back(g);
    const double scaled = scaler.scale(rewards[t], terminated[t]);
    // var(G) over the prior and the G so far, as a two-pass merge
    const double n = double(gs.size()), prior = 1e-4, total = n + prior;
    double mean = 0;
    for (double x : gs) mean += x / n;
    double m2 = 0;
    for (double x : gs) m2 += (x - mean) * (x - mean);
    const double var = (prior + m2 + mean * mean * prior * n / total) / total;
    double expected = rewards[t] / std::sqrt(var + 1e-8);
    expected = std::max(-2.0, std::min(2.0, expected));
    CAPTURE(t);
    CHECK(scaled == doctest::Approx(expected).epsilon(1e-12));
  }
  CHECK(scaler.scale(1e6, false) == 2.0);  // the clip
}

}  // namespace normalizer_test
