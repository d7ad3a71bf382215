// Replaces the global allocation functions with counting ones. Eigen allocates with std::malloc,
// not operator new, so malloc and its relatives are interposed too (glibc exports __libc_malloc
// and friends for exactly this); AddressSanitizer owns malloc, so there only operator new counts.
#include "allocation_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SAC_TEST_UNDER_ASAN 1
#endif
#endif

namespace {
std::atomic<std::size_t> g_allocations{0};
std::atomic<bool> g_abort{false};
void count_one() noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (g_abort.load(std::memory_order_relaxed)) std::abort();
}
}  // namespace

namespace sac::test {
std::size_t allocation_count() noexcept { return g_allocations.load(std::memory_order_relaxed); }
void set_abort_on_allocation(bool armed) noexcept {
  static const bool enabled = std::getenv("SAC_ABORT_ON_ALLOCATION") != nullptr;
  g_abort.store(armed && enabled, std::memory_order_relaxed);
}
bool counts_malloc() noexcept {
#ifdef SAC_TEST_UNDER_ASAN
  return false;
#else
  return true;
#endif
}
}  // namespace sac::test

#ifndef SAC_TEST_UNDER_ASAN
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);

void* malloc(std::size_t n) {
  count_one();
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) {
  count_one();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) {
  count_one();
  return __libc_realloc(p, n);
}
void* aligned_alloc(std::size_t alignment, std::size_t n) {
  count_one();
  return __libc_memalign(alignment, n);
}
void* memalign(std::size_t alignment, std::size_t n) {
  count_one();
  return __libc_memalign(alignment, n);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t n) {
  count_one();
  void* p = __libc_memalign(alignment, n);
  if (p == nullptr) return 12;  // ENOMEM
  *out = p;
  return 0;
}
void free(void* p) { __libc_free(p); }
}
#endif

// operator new is counted in every build; its storage comes from malloc (counted once only).
namespace {
void* counted_new(std::size_t n, std::size_t alignment) {
#ifdef SAC_TEST_UNDER_ASAN
  count_one();
  void* p = alignment > alignof(std::max_align_t) ? std::aligned_alloc(alignment, (n + alignment - 1) / alignment * alignment)
                                                  : std::malloc(n == 0 ? 1 : n);
#else
  void* p = alignment > alignof(std::max_align_t) ? aligned_alloc(alignment, (n + alignment - 1) / alignment * alignment)
                                                  : malloc(n == 0 ? 1 : n);
#endif
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted_new(n, 0); }
void* operator new[](std::size_t n) { return counted_new(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return counted_new(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted_new(n, static_cast<std::size_t>(a)); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
