#include <doctest/doctest.h>

#include <string>

#include "../support/contract_throw.hpp"

import sac.core;

namespace {
sac::Expected<int> parse_positive(int x) {
  if (x <= 0) return sac::fail(sac::ErrorCode::invalid_argument, "x must be > 0, got " + std::to_string(x));
  return x * 2;
}
sac::Expected<void> check(bool good) {
  if (!good) return sac::fail(sac::ErrorCode::io, "disk on fire");
  return sac::ok();
}
}  // namespace

TEST_CASE("Expected holds a value or an error, never both") {
  const sac::Expected<int> good = parse_positive(4);
  REQUIRE(good.has_value());
  CHECK(static_cast<bool>(good));
  CHECK(*good == 8);
  CHECK(good.value_or(-1) == 8);

  const sac::Expected<int> bad = parse_positive(-3);
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().code == sac::ErrorCode::invalid_argument);
  CHECK(bad.error().detail == "x must be > 0, got -3");
  CHECK(bad.error().message() == "invalid_argument: x must be > 0, got -3");
  CHECK(bad.value_or(-1) == -1);
}

TEST_CASE("Expected<void> reports success or the error") {
  CHECK(check(true).has_value());
  const sac::Expected<void> e = check(false);
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == sac::ErrorCode::io);
}

TEST_CASE("Reading the wrong half of an Expected is a contract violation") {
  sac::test::ThrowOnContract guard;
  const sac::Expected<int> bad = parse_positive(0);
  CHECK_THROWS_AS((void)bad.value(), sac::test::ContractBroken);
  const sac::Expected<int> good = parse_positive(1);
  CHECK_THROWS_AS((void)good.error(), sac::test::ContractBroken);
  CHECK_THROWS_AS((void)check(true).error(), sac::test::ContractBroken);
}

TEST_CASE("Expected moves its value out") {
  sac::Expected<std::string> s = std::string("weights");
  const std::string taken = std::move(s).value();
  CHECK(taken == "weights");
}
