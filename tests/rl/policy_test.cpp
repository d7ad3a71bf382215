#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <span>
#include <vector>

#include "../support/contract_throw.hpp"
#include "../support/gradcheck.hpp"

import sac.rl;

namespace policy_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using sac::nn::Batch;
using sac::nn::Hidden;
using sac::rl::LogProbForm;

template <LogProbForm Form>
double integrate_density(double& max_log_prob) {
  sac::Rng rng(3);
  sac::rl::SquashedGaussianPolicy<2, 1, Hidden<8>, double> policy(rng, 4096, {.log_prob = Form});
  Batch<2, double> s(2, 1);
  s << 0.3, -0.7;
  // Midpoint rule over (-1, 1) in 4096-point chunks.
  const int n = 1 << 20;
  const double h = 2.0 / n;
  double total = 0;
  max_log_prob = -1e300;
  Batch<2, double> states = s.replicate(1, 4096);
  Batch<1, double> actions(1, 4096);
  for (int start = 0; start < n; start += 4096) {
    for (int i = 0; i < 4096; ++i) actions(0, i) = -1.0 + (start + i + 0.5) * h;
    const auto lp = policy.log_prob(states, actions);
    for (int i = 0; i < 4096; ++i) {
      total += std::exp(lp(0, i)) * h;
      max_log_prob = std::max(max_log_prob, lp(0, i));
    }
  }
  return total;
}
}  // namespace

TEST_CASE("the squashed-Gaussian log-density integrates to 1 over (-1, 1)") {
  double peak = 0;
  const double exact = integrate_density<LogProbForm::exact>(peak);
  CHECK(peak > 0.0);  // a density that is not flat: the check is not trivially about a constant
  CHECK(std::abs(exact - 1.0) < 1e-6);
  // The tutorial's + 1e-6 inside the log loses a little mass, bounded by 1e-6 E[1/(1 - a^2)].
  const double tutorial = integrate_density<LogProbForm::tutorial>(peak);
  CHECK(std::abs(tutorial - 1.0) < 1e-4);
}

TEST_CASE("the exact and tutorial tanh corrections agree away from saturation; the exact one stays finite") {
  for (double z = -3.0; z <= 3.0; z += 0.01) {
    const double a = std::tanh(z);
    const double tut = sac::rl::tanh_log_det_jacobian(z, a, LogProbForm::tutorial);
    const double ex = sac::rl::tanh_log_det_jacobian(z, a, LogProbForm::exact);
    CHECK(std::abs(tut - ex) < 2e-4);  // 1e-6 / (1 - tanh(3)^2) ~ 1e-4
    CHECK(ex == doctest::Approx(std::log(1.0 - a * a)).epsilon(1e-9));
  }
  for (float z : {15.0f, 50.0f, 200.0f, -200.0f}) {
    const float a = std::tanh(z);  // exactly +-1 in float
    const float ex = sac::rl::tanh_log_det_jacobian(z, a, LogProbForm::exact);
    CHECK(std::isfinite(ex));
    CHECK(ex == doctest::Approx(2.0 * (std::log(2.0) - std::abs(double(z)))).epsilon(1e-5));
  }
}

TEST_CASE("sample() draws a = tanh(mu + sigma eps) with log pi that matches log_prob() at those actions") {
  sac::Rng rng(4);
  sac::rl::SquashedGaussianPolicy<3, 2, Hidden<16, 16>, double> policy(rng, 64);
  Batch<3, double> s = Batch<3, double>::Random(3, 64);
  sac::Rng draws(9);
  policy.sample(s, draws);
  const Batch<2, double> a = policy.actions();
  const Batch<1, double> lp = policy.log_probs();
  CHECK(a.cwiseAbs().maxCoeff() < 1.0);
  CHECK(a.cwiseAbs().minCoeff() > 0.0);
  const auto again = policy.log_prob(s, a);
  for (int i = 0; i < 64; ++i) CHECK(again(0, i) == doctest::Approx(lp(0, i)).epsilon(1e-9));
  const auto det = policy.deterministic(s);
  CHECK((det - a).norm() > 0.0);  // sampling adds noise
}

TEST_CASE("policy gradients through the sample and the log-prob match central differences") {
  for (LogProbForm form : {LogProbForm::tutorial, LogProbForm::exact}) {
    sac::Rng rng(5);
    sac::rl::SquashedGaussianPolicy<3, 2, Hidden<7, 5>, double> policy(rng, 5, {.log_std_min = -5, .log_std_max = 2, .log_prob = form});
    Batch<3, double> s(3, 5);
    Batch<2, double> ca(2, 5);
    Batch<1, double> cl(1, 5);
    for (int i = 0; i < s.size(); ++i) s.data()[i] = rng.normal_double();
    for (int i = 0; i < ca.size(); ++i) ca.data()[i] = rng.normal_double();
    for (int i = 0; i < cl.size(); ++i) cl.data()[i] = rng.normal_double();
    const sac::Rng noise(17);
    auto loss = [&] {  // L = sum(ca .* a) + sum(cl .* log pi), the same eps every time
      sac::Rng r = noise;
      policy.sample(s, r);
      return (ca.array() * policy.actions().array()).sum() + (cl.array() * policy.log_probs().array()).sum();
    };
    (void)loss();
    policy.backward(ca, cl);
    const std::vector<double> analytic(policy.network().gradients().begin(), policy.network().gradients().end());
    const auto r = sac::test::check_gradient(policy.network().parameters(), analytic, loss);
    CHECK(r.max_rel_error < 1e-5);
    CHECK(r.max_abs_numeric > 0.0);
  }
}

TEST_CASE("log_std is clamped, and no gradient flows through the clamp") {
  sac::Rng rng(6);
  sac::rl::SquashedGaussianPolicy<1, 1, Hidden<>, double> policy(rng, 1, {.log_std_min = -1, .log_std_max = 0.5});
  auto w = policy.network().weight<0>();
  auto b = policy.network().bias<0>();
  w.setZero();
  b << 0.0, 3.0;  // raw log_std 3 > 0.5
  Batch<1, double> s = Batch<1, double>::Ones(1, 1);
  Batch<1, double> a(1, 1);
  a << 0.2;
  const double lp = policy.log_prob(s, a)(0, 0);
  const double z = std::atanh(0.2), sigma = std::exp(0.5);
  const double expected = -0.5 * (z / sigma) * (z / sigma) - 0.5 - 0.5 * std::log(2 * M_PI) - std::log(1 - 0.04 + 1e-6);
  CHECK(lp == doctest::Approx(expected).epsilon(1e-12));
  sac::Rng r(1);
  policy.sample(s, r);
  Batch<1, double> ga = Batch<1, double>::Ones(1, 1), gl = Batch<1, double>::Ones(1, 1);
  policy.backward(ga, gl);
  CHECK(policy.network().gradients()[1] == 0.0);  // d/dW[log_std row] = 0 when clamped
  CHECK(policy.network().gradients()[3] == 0.0);  // d/db[log_std] = 0 when clamped
  CHECK(policy.network().gradients()[2] != 0.0);  // the mean still learns
}

TEST_CASE("sample_pair gives the draws and bits of sample(next_states) then sample(states), and backward() follows states") {
  for (int threads : {1, 2}) {
    sac::Rng r1(6), r2(6);
    sac::rl::SquashedGaussianPolicy<3, 1, Hidden<32, 32>> paired(r1, 40), single(r2, 40);
    sac::PairRunner runner(threads);
    sac::Rng data(1);
    Batch<3> s(3, 40), s2(3, 37);  // batches of different sizes: the second starts at column 48
    for (Eigen::Index i = 0; i < s.size(); ++i) s.data()[i] = data.normal_float();
    for (Eigen::Index i = 0; i < s2.size(); ++i) s2.data()[i] = data.normal_float();
    sac::Rng d1(5), d2(5);
    paired.sample_pair(s, s2, d1, &runner);
    single.sample(s2, d2);
    const Batch<1> next_a = single.actions(), next_lp = single.log_probs();
    single.sample(s, d2);
    CHECK(d1.next_u64() == d2.next_u64());  // the same number of draws
    const auto bits = [](const auto& m) { return std::span<const float>(m.data(), std::size_t(m.size())); };
    CHECK(sac::nn::bitwise_equal(bits(paired.next_actions()), bits(next_a)));
    CHECK(sac::nn::bitwise_equal(bits(paired.next_log_probs()), bits(next_lp)));
    CHECK(sac::nn::bitwise_equal(bits(paired.actions()), bits(single.actions())));
    CHECK(sac::nn::bitwise_equal(bits(paired.log_probs()), bits(single.log_probs())));
    Batch<1> ga(1, 40), gl(1, 40);
    for (Eigen::Index i = 0; i < 40; ++i) {
      ga(0, i) = data.normal_float();
      gl(0, i) = data.normal_float();
    }
    paired.backward(ga, gl);
    single.backward(ga, gl);
    CHECK(sac::nn::bitwise_equal(paired.network().gradients(), single.network().gradients()));
    paired.sample(s2.leftCols(10), d1);  // a later sample() leaves next_actions() the last pair's
    CHECK(sac::nn::bitwise_equal(bits(paired.next_actions()), bits(next_a)));
  }
  sac::Rng rng(2);
  sac::rl::SquashedGaussianPolicy<3, 1, Hidden<8>> policy(rng, 4);
  sac::test::ThrowOnContract guard;
  CHECK_THROWS_AS(policy.sample_pair(Batch<3>::Zero(3, 4), Batch<3>::Zero(3, 5), rng), sac::test::ContractBroken);
  CHECK_THROWS_AS(policy.sample(Batch<3>::Zero(3, 5), rng), sac::test::ContractBroken);  // max_batch still holds
}

}  // namespace policy_test
