#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "../support/gradcheck.hpp"

import sac.nn;

namespace {
using sac::nn::Batch;

template <int In, int Out>
void check_linear_gradients(int batch, std::uint64_t seed) {
  sac::Rng rng(seed);
  sac::nn::Linear<In, Out, double> layer(rng);
  Batch<In, double> x(In, batch);
  Batch<Out, double> c(Out, batch);  // L = sum(c .* y), so dL/dy = c
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = rng.normal_double();
  for (Eigen::Index i = 0; i < c.size(); ++i) c.data()[i] = rng.normal_double();
  Batch<Out, double> y(Out, batch);
  Batch<In, double> dx(In, batch);
  layer.forward(x, y);
  layer.backward(x, c, dx);
  const std::vector<double> analytic(layer.gradients().begin(), layer.gradients().end());
  REQUIRE(analytic.data() != layer.parameters().data());  // two distinct computations

  auto loss = [&] {
    layer.forward(x, y);
    return (c.array() * y.array()).sum();
  };
  // The loss is linear in every entry, so central differences have no truncation error and a
  // large step keeps rounding noise (eps |L| / h) far below the tolerance.
  const double h = 1e-3;
  const sac::test::GradCheck params = sac::test::check_gradient(layer.parameters(), analytic, loss, h);
  CHECK(params.checked == layer.parameter_count);
  CHECK(params.max_rel_error < 1e-8);
  CHECK(params.max_abs_numeric > 0.0);

  const std::vector<double> analytic_dx(dx.data(), dx.data() + dx.size());
  INFO("Linear<" << In << ", " << Out << "> batch " << batch);
  const sac::test::GradCheck input =
      sac::test::check_gradient(std::span<double>(x.data(), std::size_t(x.size())), analytic_dx, loss, h);
  CHECK(input.max_rel_error < 1e-8);

  // The checker itself catches a wrong gradient: scale one entry by 1%.
  std::vector<double> wrong = analytic;
  wrong[0] *= 1.01;
  wrong[0] += 1e-3;
  CHECK(sac::test::check_gradient(layer.parameters(), wrong, loss, h).max_rel_error > 1e-4);
}
}  // namespace

TEST_CASE("Linear forward is W x + b, with PyTorch's weight layout") {
  sac::Rng rng(0);
  sac::nn::Linear<2, 3, double> layer(rng);
  layer.weight() << 1, 2, 3, 4, 5, 6;  // rows of W (PyTorch's [out, in])
  layer.bias() << 0.5, -0.5, 1;
  CHECK(layer.parameters()[1] == 2.0);  // row-major: W[0][1] is the second number
  CHECK(layer.parameters()[6] == 0.5);  // bias after the weights
  Batch<2, double> x(2, 2);
  x << 1, 0, 0, 1;  // columns e1, e2
  Batch<3, double> y(3, 2);
  layer.forward(x, y);
  CHECK(y(0, 0) == 1.5);
  CHECK(y(1, 0) == 2.5);
  CHECK(y(2, 0) == 6.0);
  CHECK(y(0, 1) == 2.5);
  CHECK(y(2, 1) == 7.0);
}

TEST_CASE("Linear initialisation is PyTorch's U(-1/sqrt(In), 1/sqrt(In)) for W and b") {
  sac::Rng rng(1);
  sac::nn::Linear<16, 64> layer(rng);
  const float bound = 1.0f / 4.0f;
  float lo = 1, hi = -1;
  for (float p : layer.parameters()) {
    lo = std::min(lo, p);
    hi = std::max(hi, p);
  }
  CHECK(lo >= -bound);
  CHECK(hi < bound);
  CHECK(lo < -0.9f * bound);  // the range is used, not a narrower one
  CHECK(hi > 0.9f * bound);
}

TEST_CASE("Linear gradients match central differences at odd sizes") {
  check_linear_gradients<1, 1>(1, 10);
  check_linear_gradients<3, 7>(5, 11);
  check_linear_gradients<7, 1>(3, 12);
  check_linear_gradients<17, 3>(17, 13);
  check_linear_gradients<1, 17>(7, 14);
}

TEST_CASE("backward_input leaves the parameter gradients untouched") {
  sac::Rng rng(2);
  sac::nn::Linear<3, 4, double> layer(rng);
  Batch<3, double> x = Batch<3, double>::Ones(3, 2);
  Batch<4, double> dy = Batch<4, double>::Ones(4, 2);
  Batch<3, double> dx(3, 2);
  layer.backward_input(dy, dx);
  for (double g : layer.gradients()) CHECK(g == 0.0);
  CHECK(dx(0, 0) == doctest::Approx(layer.weight().col(0).sum()));
}
