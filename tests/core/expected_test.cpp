#include <doctest/doctest.h>

#include <new>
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

TEST_CASE("catching_bad_alloc turns std::bad_alloc into an out_of_memory Error and passes values through") {
  const sac::Expected<int> made = sac::catching_bad_alloc("seven", [] { return 7; });
  REQUIRE(made.has_value());
  CHECK(*made == 7);
  const sac::Expected<std::string> failed =
      sac::catching_bad_alloc("a buffer of 10^20 floats", []() -> std::string { throw std::bad_alloc(); });
  REQUIRE_FALSE(failed.has_value());
  CHECK(failed.error().code == sac::ErrorCode::out_of_memory);
  CHECK(failed.error().message() == "out_of_memory: a buffer of 10^20 floats could not be allocated");
  // std::bad_array_new_length (a count that does not fit a size_t) is a bad_alloc too.
  const sac::Expected<int> too_long = sac::catching_bad_alloc("x", []() -> int { throw std::bad_array_new_length(); });
  CHECK(too_long.error().code == sac::ErrorCode::out_of_memory);
}
