#include <Eigen/Core>
#include <doctest/doctest.h>

#include <vector>

#include "../support/gradcheck.hpp"

import sac.nn;

namespace activation_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
template <class Activation>
void check_activation(std::uint64_t seed) {
  sac::Rng rng(seed);
  sac::nn::Batch<7, double> x(7, 3), c(7, 3);
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    x.data()[i] = rng.normal_double();
    if (std::abs(x.data()[i]) < 1e-3) x.data()[i] = 0.5;  // keep ReLU's kink out of the differences
    c.data()[i] = rng.normal_double();
  }
  auto loss = [&] {
    sac::nn::Batch<7, double> y = x;
    Activation::forward(y);
    return (c.array() * y.array()).sum();
  };
  sac::nn::Batch<7, double> y = x;
  Activation::forward(y);
  sac::nn::Batch<7, double> g = c;
  Activation::backward(g, y);
  const std::vector<double> analytic(g.data(), g.data() + g.size());
  const auto r = sac::test::check_gradient(std::span<double>(x.data(), std::size_t(x.size())), analytic, loss);
  CHECK(r.max_rel_error < 1e-6);
  CHECK(r.max_abs_numeric > 0.0);
}
}  // namespace

TEST_CASE("ReLU and Tanh backward match central differences") {
  check_activation<sac::nn::Relu>(1);
  check_activation<sac::nn::Tanh>(2);
}

TEST_CASE("ReLU's gradient at 0 is 0, as PyTorch's") {
  sac::nn::Batch<1, double> y = sac::nn::Batch<1, double>::Zero(1, 1);
  sac::nn::Batch<1, double> g = sac::nn::Batch<1, double>::Ones(1, 1);
  sac::nn::Relu::backward(g, y);
  CHECK(g(0, 0) == 0.0);
}

}  // namespace activation_test
