#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include <range/v3/algorithm/for_each.hpp>
#include <range/v3/range/conversion.hpp>

import sac.nn;

namespace parameters_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

TEST_CASE("Polyak: tau = 1 copies, small tau moves exactly tau of the way") {
  std::vector<float> online{1.0f, -2.0f, 4.0f};
  std::vector<float> target{0.0f, 0.0f, 0.0f};
  sac::nn::polyak_update<float>(target, online, 1.0f);
  CHECK(sac::nn::bitwise_equal(target, online));
  std::vector<double> t{1.0, 1.0}, o{3.0, -1.0};
  sac::nn::polyak_update<double>(t, o, 0.005);
  CHECK(t[0] == 0.005 * 3.0 + 0.995 * 1.0);
  CHECK(t[1] == 0.005 * -1.0 + 0.995 * 1.0);
}

TEST_CASE("flat_view joins several networks' parameters and composes with range-v3") {
  sac::Rng rng(1);
  sac::nn::Mlp<2, 1, sac::nn::Hidden<3>> a(rng, 1), b(rng, 1);
  auto flat = sac::nn::flat_view(a.parameters(), b.parameters());
  const std::vector<float> copied = flat | ranges::to<std::vector<float>>();
  REQUIRE(copied.size() == a.parameter_count + b.parameter_count);
  CHECK(copied.front() == a.parameters()[0]);
  CHECK(copied.back() == b.parameters()[b.parameter_count - 1]);
  double dot = 0;
  ranges::for_each(sac::nn::zip_view(flat, flat), [&](auto pair) { dot += double(pair.first) * pair.second; });
  CHECK(dot > 0.0);
  CHECK(sac::nn::hash_bits(flat) == sac::nn::hash_bits(copied));
}

TEST_CASE("bitwise_equal compares bits: 0 differs from -0, a NaN equals itself") {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  CHECK_FALSE(sac::nn::bitwise_equal(std::vector<float>{0.0f}, std::vector<float>{-0.0f}));
  CHECK(sac::nn::bitwise_equal(std::vector<float>{nan}, std::vector<float>{nan}));
  CHECK_FALSE(sac::nn::bitwise_equal(std::vector<float>{1.0f}, std::vector<float>{1.0f, 2.0f}));
}

}  // namespace parameters_test
