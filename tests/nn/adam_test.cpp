#include <doctest/doctest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstddef>
#include <span>
#include <vector>

#include "../support/contract_throw.hpp"

import sac.core;
import sac.nn;

namespace adam_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

// One parameter p = 1, lr = 0.1, betas (0.9, 0.999), eps 1e-8, gradients 0.5, -0.25, 1.0.
// Step 1: m = 0.1 * 0.5 = 0.05; v = 0.001 * 0.25 = 2.5e-4; bias corrections 1 - 0.9 = 0.1 and
//   1 - 0.999 = 0.001; denom = sqrt(2.5e-4) / sqrt(0.001) + 1e-8 = 0.5 + 1e-8;
//   p = 1 - (0.1 / 0.1) * 0.05 / 0.50000001 = 0.900000002.
// Step 2: m = 0.9 * 0.05 + 0.1 * (-0.25) = 0.02; v = 0.999 * 2.5e-4 + 0.001 * 0.0625 = 3.1225e-4;
//   corrections 0.19 and 0.001999; denom = sqrt(3.1225e-4 / 0.001999) + 1e-8 = 0.395225390701667;
//   p = 0.900000002 - (0.1 / 0.19) * 0.02 / 0.395225390701667 = 0.8733662987078463.
// Step 3: m = 0.9 * 0.02 + 0.1 * 1.0 = 0.118; v = 0.999 * 3.1225e-4 + 0.001 = 1.31193775e-3;
//   corrections 0.271 and 0.002997001; denom = 0.6616269347878361;
//   p = 0.8733662987078463 - (0.1 / 0.271) * 0.118 / 0.6616269347878361 = 0.8075551396770898.
TEST_CASE("Adam matches PyTorch's update, computed by hand") {
  std::vector<double> p{1.0};
  std::vector<double> g{0.5};
  sac::nn::Adam<double> adam(1, {.lr = 0.1, .beta1 = 0.9, .beta2 = 0.999, .eps = 1e-8});
  adam.step(p, g);
  CHECK(adam.steps() == 1);
  CHECK(adam.first_moments()[0] == doctest::Approx(0.05).epsilon(1e-14));
  CHECK(adam.second_moments()[0] == doctest::Approx(2.5e-4).epsilon(1e-14));
  CHECK(p[0] == doctest::Approx(0.900000002).epsilon(1e-14));
  g[0] = -0.25;
  adam.step(p, g);
  CHECK(p[0] == doctest::Approx(0.8733662987078463).epsilon(1e-14));
  g[0] = 1.0;
  adam.step(p, g);
  CHECK(p[0] == doctest::Approx(0.8075551396770898).epsilon(1e-14));
}

TEST_CASE("Adam over several groups equals Adam over their concatenation") {
  std::vector<float> a{0.1f, -0.2f}, b{0.3f}, whole{0.1f, -0.2f, 0.3f};
  std::vector<float> ga{1.0f, 2.0f}, gb{-3.0f}, gwhole{1.0f, 2.0f, -3.0f};
  sac::nn::Adam<float> split(3, {}), joined(3, {});
  for (int i = 0; i < 5; ++i) {
    split.step({{a, ga}, {b, gb}});
    joined.step(whole, gwhole);
  }
  CHECK(sac::nn::bitwise_equal(std::vector<float>{a[0], a[1], b[0]}, whole));
}

// Gradients of every magnitude Adam meets: most of them normal(0, 1) times a scale from 1e-20
// (v = (1 - beta2) g^2 is then subnormal) to 1e3, some exact zeros and some tiny values.
std::vector<float> spread_gradients(sac::Rng& rng, std::size_t n) {
  std::vector<float> g(n);
  for (float& x : g) {
    const double kind = rng.uniform_double();
    const double scale = std::pow(10.0, -20.0 + 23.0 * rng.uniform_double());
    x = kind < 0.05 ? 0.0f : float(double(rng.normal_float()) * scale);
  }
  return g;
}

// Each element's step against the formulas written out in Scalar, one element at a time, with
// std::sqrt: the vectorised loop must give every element these bits, wherever it sits.
TEST_CASE("Adam gives every element the bits of the scalar formulas, in a vector or in the tail") {
  sac::Rng rng(7);
  const std::size_t n = 1000 + 13;  // a tail after every vector width
  std::vector<float> p(n), m(n, 0.0f), v(n, 0.0f);
  for (float& x : p) x = rng.normal_float() * 1e-4f;  // small against the steps: their last bits show
  const sac::nn::AdamOptions options{.lr = 0.1, .beta1 = 0.9, .beta2 = 0.999, .eps = 1e-8};
  sac::nn::Adam<float> adam(n, options);
  std::vector<float> want = p;
  std::size_t checked = 0;
  for (int t = 1; t <= 6; ++t) {
    const std::vector<float> g = spread_gradients(rng, n);
    adam.step(p, g);
    const auto neg_step = float(-(options.lr / (1.0 - std::pow(options.beta1, double(t)))));
    const auto bc2_sqrt = float(std::sqrt(1.0 - std::pow(options.beta2, double(t))));
    const auto b1 = float(options.beta1), b2 = float(options.beta2), eps = float(options.eps);
    const float one_minus_b1 = float(1.0 - options.beta1), one_minus_b2 = float(1.0 - options.beta2);
    for (std::size_t i = 0; i < n; ++i) {
      m[i] = m[i] * b1 + g[i] * one_minus_b1;
      v[i] = v[i] * b2 + g[i] * g[i] * one_minus_b2;
      want[i] = want[i] + neg_step * m[i] / (std::sqrt(v[i]) / bc2_sqrt + eps);
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (std::bit_cast<std::uint32_t>(p[i]) != std::bit_cast<std::uint32_t>(want[i])) {
        CAPTURE(t);
        CAPTURE(i);
        CHECK(p[i] == want[i]);
        break;
      }
      ++checked;
    }
  }
  CHECK(checked == 6 * n);
  CHECK(sac::nn::bitwise_equal(std::span<const float>(adam.first_moments()), m));
  CHECK(sac::nn::bitwise_equal(std::span<const float>(adam.second_moments()), v));
}

// The two-thread update splits the policy's step in two pieces; each piece's bits must not
// depend on where the split falls (nor on the pieces' alignment).
TEST_CASE("Adam in two pieces gives the bits of one piece, wherever the split falls") {
  sac::Rng rng(11);
  const std::size_t n = 200;
  // Parameters small against the steps, so that a step's last bit shows in the parameter's.
  std::vector<float> start(n);
  for (float& x : start) x = rng.normal_float() * 1e-4f;
  std::vector<std::vector<float>> gradients;
  for (int t = 0; t < 4; ++t) gradients.push_back(spread_gradients(rng, n));
  const sac::nn::AdamOptions options{.lr = 0.1};
  std::vector<float> whole = start;
  sac::nn::Adam<float> joined(n, options);
  for (const std::vector<float>& g : gradients) joined.step(whole, g);
  for (std::size_t split = 0; split <= n; split += 3) {
    CAPTURE(split);
    std::vector<float> p = start;
    sac::nn::Adam<float> pieces(n, options);
    for (const std::vector<float>& g : gradients) {
      const sac::nn::Adam<float>::StepCoefficients c = pieces.begin_step();
      const std::span<float> ps(p);
      const std::span<const float> gs(g);
      pieces.apply(c, split, ps.subspan(split), gs.subspan(split));  // the second piece first
      pieces.apply(c, 0, ps.first(split), gs.first(split));
    }
    CHECK(sac::nn::bitwise_equal(p, whole));
  }
}

TEST_CASE("Adam options are validated, and a wrong group size is a contract violation") {
  CHECK(sac::nn::AdamOptions{}.validate().has_value());
  const auto bad_lr = sac::nn::AdamOptions{.lr = 0.0}.validate();
  REQUIRE_FALSE(bad_lr.has_value());
  CHECK(bad_lr.error().detail.find("lr") != std::string::npos);
  CHECK_FALSE(sac::nn::AdamOptions{.beta1 = 1.0}.validate().has_value());
  CHECK_FALSE(sac::nn::AdamOptions{.beta2 = -0.1}.validate().has_value());
  CHECK_FALSE(sac::nn::AdamOptions{.eps = -1.0}.validate().has_value());
  sac::test::ThrowOnContract guard;
  CHECK_THROWS_AS(sac::nn::Adam<float>(2, {.lr = -1.0}), sac::test::ContractBroken);
  sac::nn::Adam<float> adam(2, {});
  std::vector<float> p{0, 0, 0}, g{0, 0, 0};
  CHECK_THROWS_AS(adam.step(p, g), sac::test::ContractBroken);
}

TEST_CASE("Adam options must stay finite in float32, the first step's size lr / (1 - beta1) too") {
  auto refused = [](const sac::nn::AdamOptions& o, const char* field) {
    const auto valid = o.validate("critic_adam");
    REQUIRE_FALSE(valid.has_value());
    CHECK(valid.error().code == sac::ErrorCode::invalid_options);
    CHECK(valid.error().detail.find(field) != std::string::npos);
  };
  refused({.lr = 1e39}, "critic_adam.lr must be > 0 and finite in float32");
  refused({.lr = 1e-50}, "critic_adam.lr must be > 0 and finite in float32");  // 0 as a float32
  refused({.eps = 1e39}, "critic_adam.eps");
  // lr = 1e38 is a float32, but its first step lr / (1 - 0.9) = 1e39 is not.
  refused({.lr = 1e38, .beta1 = 0.9}, "critic_adam.lr / (1 - beta1)");
  CHECK(sac::nn::AdamOptions{.lr = 1e38, .beta1 = 0.0}.validate().has_value());
  CHECK(sac::nn::AdamOptions{.lr = 1.5e-45}.validate().has_value());  // float32's smallest subnormal is 1.4e-45
  // At the bound the steps stay finite: lr = 3e37 with beta1 = 0.9 takes a first step of 3e38.
  std::vector<float> p{0.0f, 1.0f};
  const std::vector<float> g{1.0f, -2.0f};
  sac::nn::Adam<float> adam(2, {.lr = 3e37, .beta1 = 0.9});
  for (int t = 0; t < 3; ++t) {
    adam.step(p, g);
    CAPTURE(t);
    CHECK(std::isfinite(p[0]));
    CHECK(std::isfinite(p[1]));
  }
  // Each step moves p by lr m_hat / sqrt(v_hat) = lr for a constant gradient: 3 lr in all.
  CHECK(p[0] == doctest::Approx(-9e37).epsilon(1e-5));
  CHECK(p[1] == doctest::Approx(9e37).epsilon(1e-5));
}

TEST_CASE("Adam::set_learning_rate: the next steps use the new rate, and it must be positive with a finite first step") {
  std::vector<double> p{1.0}, q{1.0};
  const std::vector<double> g{0.5};
  sac::nn::Adam<double> scheduled(1, {.lr = 0.1});
  sac::nn::Adam<double> fixed(1, {.lr = 0.1});
  scheduled.step(p, g);
  fixed.step(q, g);
  const double after_first = p[0];
  CHECK(after_first == q[0]);
  scheduled.set_learning_rate(0.05);
  CHECK(scheduled.options().lr == 0.05);
  scheduled.step(p, g);
  fixed.step(q, g);
  // A step moves p by lr / bc1 * m / denom, and m, v are the same in both: half the rate, half the move.
  CHECK(after_first - p[0] == doctest::Approx((after_first - q[0]) / 2).epsilon(1e-12));
  CHECK(after_first - q[0] > 0.0);
  sac::test::ThrowOnContract guard;
  CHECK_THROWS_AS(scheduled.set_learning_rate(0.0), sac::test::ContractBroken);
  CHECK_THROWS_AS(scheduled.set_learning_rate(std::nan("")), sac::test::ContractBroken);
  CHECK_THROWS_AS(scheduled.set_learning_rate(1e38), sac::test::ContractBroken);  // a first step of 1e39 (beta1 0.9)
  CHECK_NOTHROW(scheduled.set_learning_rate(1e-50));  // a schedule's end: 0 in float32 is no step, still valid
}

}  // namespace adam_test
