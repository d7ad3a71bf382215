// Test support: a contract handler that throws, so a test can CHECK_THROWS_AS a broken precondition.
#pragma once
#include <stdexcept>
#include <string>

import sac.core;

namespace sac::test {

/// Thrown by the test contract handler.
struct ContractBroken : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Installs a throwing contract handler for the lifetime of this object.
class ThrowOnContract {
 public:
  ThrowOnContract() : previous_(set_contract_handler([](const ContractViolation& v) {
    throw ContractBroken(std::string(v.what));
  })) {}
  ~ThrowOnContract() { set_contract_handler(previous_); }
  ThrowOnContract(const ThrowOnContract&) = delete;
  ThrowOnContract& operator=(const ThrowOnContract&) = delete;

 private:
  ContractHandler previous_;
};

}  // namespace sac::test
