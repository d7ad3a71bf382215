// Contract checks for programmer errors (broken preconditions), with a replaceable handler.
// Recoverable failures are Error values instead (see expected.cppm).
module;
#include <cstdio>
#include <cstdlib>
#include <source_location>
#include <string_view>

export module sac.core:contract;

export namespace sac {

/// What a failed contract check reports to the handler.
struct ContractViolation {
  std::string_view what;          ///< the broken precondition, in words
  std::source_location location;  ///< where the check stands
};

/// A contract handler; it must not return normally (abort, throw or longjmp).
using ContractHandler = void (*)(const ContractViolation&);

/// The default handler: prints the violation to stderr and aborts.
inline void abort_on_violation(const ContractViolation& v) {
  std::fprintf(stderr, "sac: contract violated: %.*s\n  at %s:%u (%s)\n", static_cast<int>(v.what.size()),
               v.what.data(), v.location.file_name(), static_cast<unsigned>(v.location.line()),
               v.location.function_name());
  std::abort();
}

namespace detail {
inline ContractHandler& contract_handler() noexcept {
  static ContractHandler handler = &abort_on_violation;
  return handler;
}
}  // namespace detail

/// Installs `handler` for contract violations and returns the previous one.
inline ContractHandler set_contract_handler(ContractHandler handler) noexcept {
  ContractHandler previous = detail::contract_handler();
  detail::contract_handler() = handler != nullptr ? handler : &abort_on_violation;
  return previous;
}

/// Checks a precondition; on failure calls the contract handler, which does not return.
constexpr void expects(bool condition, std::string_view what,
                       std::source_location location = std::source_location::current()) {
  if (!condition) [[unlikely]] {
    detail::contract_handler()(ContractViolation{what, location});
    std::abort();  // a handler that returns is itself a contract breach
  }
}

}  // namespace sac
