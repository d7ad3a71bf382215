// Test support: counts every heap allocation of the process (operator new and, outside the
// sanitizers, malloc/calloc/realloc/aligned allocations), to prove a hot path allocates nothing.
#pragma once
#include <cstddef>

namespace sac::test {

/// Number of heap allocations made so far by this process.
std::size_t allocation_count() noexcept;
/// True when malloc itself is counted (not under AddressSanitizer, which owns malloc).
bool counts_malloc() noexcept;

/// Allocations made between construction and the call to count().
class AllocationScope {
 public:
  AllocationScope() : start_(allocation_count()) {}
  [[nodiscard]] std::size_t count() const noexcept { return allocation_count() - start_; }

 private:
  std::size_t start_;
};

}  // namespace sac::test
