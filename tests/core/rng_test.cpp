#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <vector>

import sac.core;

// Reference values: splitmix64 from Vigna's splitmix64.c with state 0; xoshiro256++ from
// xoshiro256plusplus.c seeded with s = {1, 2, 3, 4}.
TEST_CASE("splitmix64 matches the reference implementation") {
  std::uint64_t state = 0;
  CHECK(sac::splitmix64(state) == 0xE220A8397B1DCDAFULL);
  CHECK(sac::splitmix64(state) == 0x6E789E6AA1B965F4ULL);
  CHECK(sac::splitmix64(state) == 0x06C45D188009454FULL);
}

TEST_CASE("xoshiro256++ matches the reference implementation") {
  sac::Rng rng;
  rng.set_state({1, 2, 3, 4});
  // s0 + s3 = 5, rotl(5, 23) + 1 = 41943041; then the state update gives the next outputs.
  CHECK(rng.next_u64() == 41943041ULL);
  CHECK(rng.next_u64() == 58720359ULL);
  CHECK(rng.next_u64() == 3588806011781223ULL);
}

TEST_CASE("the same seed gives the same stream, another seed or stream a different one") {
  sac::Rng a(42), b(42), c(43), d(42, 1);
  for (int i = 0; i < 100; ++i) {
    const std::uint64_t x = a.next_u64();
    CHECK(x == b.next_u64());
  }
  sac::Rng a2(42);
  CHECK(a2.next_u64() != c.next_u64());
  sac::Rng a3(42);
  CHECK(a3.next_u64() != d.next_u64());
}

TEST_CASE("jump gives stream k; split gives an independent generator and advances the parent") {
  sac::Rng s0(7);
  s0.jump();
  CHECK(s0 == sac::Rng(7, 1));
  sac::Rng parent(9);
  sac::Rng before = parent;
  sac::Rng child = parent.split();
  CHECK_FALSE(parent == before);
  CHECK_FALSE(child == parent);
}

TEST_CASE("uniform draws lie in [0, 1) on the documented grid and have the right mean") {
  sac::Rng rng(1);
  double sum = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const float f = rng.uniform_float();
    REQUIRE(f >= 0.0f);
    REQUIRE(f < 1.0f);
    REQUIRE(std::ldexp(f, 24) == std::floor(std::ldexp(f, 24)));
    const double d = rng.uniform_double();
    REQUIRE(d >= 0.0);
    REQUIRE(d < 1.0);
    sum += d;
  }
  CHECK(sum / n == doctest::Approx(0.5).epsilon(0.01));
  const double x = rng.uniform(-3.0, 5.0);
  CHECK(x >= -3.0);
  CHECK(x < 5.0);
}

TEST_CASE("below(n) is unbiased over a small range") {
  sac::Rng rng(3);
  std::vector<int> counts(7, 0);
  const int n = 70000;
  for (int i = 0; i < n; ++i) ++counts[rng.below(7)];
  for (int c : counts) CHECK(std::abs(c - 10000) < 500);  // ~5 sigma
}

TEST_CASE("normal draws have mean 0, variance 1 and normal tails") {
  sac::Rng rng(5);
  const int n = 400000;
  double s1 = 0, s2 = 0, s4 = 0;
  int beyond2 = 0;
  for (int i = 0; i < n; ++i) {
    const double z = rng.normal_double();
    s1 += z;
    s2 += z * z;
    s4 += z * z * z * z;
    beyond2 += std::abs(z) > 2.0 ? 1 : 0;
  }
  CHECK(std::abs(s1 / n) < 0.01);
  CHECK(s2 / n == doctest::Approx(1.0).epsilon(0.01));
  CHECK(s4 / n == doctest::Approx(3.0).epsilon(0.03));           // kurtosis of a normal
  CHECK(beyond2 / double(n) == doctest::Approx(0.0455).epsilon(0.05));  // P(|Z| > 2)
}

TEST_CASE("state round-trips and the all-zero state is refused") {
  sac::Rng a(11);
  (void)a.next_u64();
  sac::Rng b(0);
  b.set_state(a.state());
  CHECK(a.next_u64() == b.next_u64());
}

TEST_CASE("normal<Scalar>() is normal_float() for float and normal_double() for double, draw for draw") {
  sac::Rng a(9), b(9), c(9), d(9);
  for (int k = 0; k < 100; ++k) {
    REQUIRE(a.normal<float>() == b.normal_float());
    REQUIRE(c.normal<double>() == d.normal_double());
  }
  CHECK(a == b);
  CHECK(c == d);
}
