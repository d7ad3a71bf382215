#include <doctest/doctest.h>

#include <string>

#include "../support/contract_throw.hpp"

import sac.core;

TEST_CASE("expects passes through when the condition holds and calls the handler when not") {
  sac::test::ThrowOnContract guard;
  CHECK_NOTHROW(sac::expects(true, "fine"));
  try {
    sac::expects(1 + 1 == 3, "arithmetic broke");
    FAIL("expects returned on a false condition");
  } catch (const sac::test::ContractBroken& e) {
    CHECK(std::string(e.what()) == "arithmetic broke");
  }
}

TEST_CASE("set_contract_handler returns the previous handler and restores it") {
  const sac::ContractHandler original = sac::set_contract_handler(nullptr);  // nullptr means the default
  CHECK((original == &sac::abort_on_violation));
  CHECK((sac::set_contract_handler(original) == &sac::abort_on_violation));
}
