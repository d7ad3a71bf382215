#include <doctest/doctest.h>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <new>
#include <utility>

#include "../support/contract_throw.hpp"

import sac.core;

TEST_CASE("AlignedBuffer is zeroed, 64-byte aligned and deep-copied") {
  sac::AlignedBuffer<float> a(37);
  REQUIRE(a.size() == 37);
  CHECK(reinterpret_cast<std::uintptr_t>(a.data()) % sac::buffer_alignment == 0);
  for (float x : a.span()) CHECK(x == 0.0f);
  a[3] = 2.5f;
  sac::AlignedBuffer<float> b = a;
  CHECK(b.data() != a.data());
  CHECK(b[3] == 2.5f);
  b[3] = -1.0f;
  CHECK(a[3] == 2.5f);  // a copy is a deep copy
  sac::AlignedBuffer<float> c = std::move(b);
  CHECK(c[3] == -1.0f);
  CHECK(b.size() == 0);  // NOLINT: moved-from is empty by contract
}

TEST_CASE("copy-assignment between equal sizes reuses the storage") {
  sac::AlignedBuffer<double> a(8), b(8);
  a[0] = 1.0;
  const double* before = b.data();
  b = a;
  CHECK(b.data() == before);
  CHECK(b[0] == 1.0);
}

TEST_CASE("out-of-range access is a contract violation") {
  sac::test::ThrowOnContract guard;
  sac::AlignedBuffer<int> a(4);
  CHECK_THROWS_AS((void)a[4], sac::test::ContractBroken);
}

TEST_CASE("a count too large for a size_t is std::bad_array_new_length, never a wrapped small buffer") {
  constexpr std::size_t max = std::numeric_limits<std::size_t>::max();
  CHECK(sac::element_count(3, 7) == 21);
  CHECK(sac::element_count(0, max) == 0);
  CHECK(sac::element_count(1, max) == max);
  CHECK_THROWS_AS((void)sac::element_count(3, max / 3 + 1), std::bad_array_new_length);
  CHECK_THROWS_AS((void)sac::element_count(max, 2), std::bad_array_new_length);
  // The byte count of max / 4 + 1 floats wraps: refused before any allocation is tried.
  CHECK_THROWS_AS(sac::AlignedBuffer<float>(max / sizeof(float) + 1), std::bad_array_new_length);
  CHECK_THROWS_AS(sac::AlignedBuffer<float>(max / sizeof(float) - 1), std::bad_array_new_length);
}

TEST_CASE("a ScratchBuffer's copy is room of its own of the same size, and a move empties the source") {
  sac::ScratchBuffer<float> a(300);
  REQUIRE(a.size() == 300);
  CHECK(reinterpret_cast<std::uintptr_t>(a.data()) % sac::buffer_alignment == 0);
  a.data()[0] = 1.0f;
  sac::ScratchBuffer<float> b = a;
  CHECK(b.size() == 300);
  CHECK(b.data() != a.data());
  CHECK(reinterpret_cast<std::uintptr_t>(b.data()) % sac::buffer_alignment == 0);
  b.data()[0] = 2.0f;  // (its contents are written before they are read)
  CHECK(a.data()[0] == 1.0f);
  sac::ScratchBuffer<float> c(300);
  const float* before = c.data();
  c = a;
  CHECK(c.data() == before);  // equal sizes: the storage is kept
  sac::ScratchBuffer<float> d(7);
  d = a;
  CHECK(d.size() == 300);
  const float* storage = a.data();
  sac::ScratchBuffer<float> e = std::move(a);
  CHECK(e.data() == storage);
  CHECK(a.size() == 0);  // NOLINT: moved-from is empty by contract
  CHECK(a.data() == nullptr);
  sac::ScratchBuffer<float> empty;
  const sac::ScratchBuffer<float> empty_copy = empty;
  CHECK(empty_copy.size() == 0);
}
