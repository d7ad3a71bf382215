// Test support: counts every heap allocation of the process (operator new and, outside the
// sanitizers, malloc/calloc/realloc/aligned allocations), to prove a hot path allocates nothing.
#pragma once
#include <cstddef>

namespace sac::test {

/// Number of heap allocations made so far by this process.
std::size_t allocation_count() noexcept;
/// True when malloc itself is counted (not under AddressSanitizer, which owns malloc).
bool counts_malloc() noexcept;

/// Arms (or disarms) an abort on the next allocation, when the environment variable
/// SAC_ABORT_ON_ALLOCATION is set: run the test under gdb to see who allocates.
void set_abort_on_allocation(bool armed) noexcept;

/// Allocations made between construction and the call to count().
class AllocationScope {
 public:
  AllocationScope() : start_(allocation_count()) { set_abort_on_allocation(true); }
  ~AllocationScope() { set_abort_on_allocation(false); }
  AllocationScope(const AllocationScope&) = delete;
  AllocationScope& operator=(const AllocationScope&) = delete;
  /// Allocations so far; also disarms the abort switch (what follows is the test's own bookkeeping).
  [[nodiscard]] std::size_t count() const noexcept {
    set_abort_on_allocation(false);
    return allocation_count() - start_;
  }

 private:
  std::size_t start_;
};

}  // namespace sac::test
