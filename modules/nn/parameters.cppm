// Operations on flat parameter arrays: Polyak averaging, bitwise comparison, hashing, and flat
// views across several networks that compose with range-v3.
module;
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <type_traits>
#include <utility>
#include <range/v3/view/concat.hpp>
#include <range/v3/view/zip.hpp>

export module sac.nn:parameters;

import sac.core;

export namespace sac::nn {

/// Polyak averaging theta' <- tau theta + (1 - tau) theta' over two arrays of equal size.
/// tau = 1 copies; precondition 0 < tau <= 1.
template <class Scalar>
void polyak_update(std::span<Scalar> target, std::span<const Scalar> online, Scalar tau) {
  expects(target.size() == online.size(), "polyak_update: target and online differ in size");
  expects(tau > Scalar(0) && tau <= Scalar(1), "polyak_update: tau must be in (0, 1]");
  const Scalar keep = Scalar(1) - tau;
  Scalar* __restrict t = target.data();
  const Scalar* __restrict o = online.data();
  for (std::size_t i = 0; i < target.size(); ++i) t[i] = tau * o[i] + keep * t[i];
}

/// One flat range over several parameter arrays, in order (range-v3's concat), e.g.
/// `flat_view(critic.q1().parameters(), critic.q2().parameters())`.
template <class... Spans>
[[nodiscard]] auto flat_view(Spans... spans) {
  return ranges::views::concat(spans...);
}

/// Pairs of (a, b) over two ranges of equal length (range-v3's zip).
template <class A, class B>
[[nodiscard]] auto zip_view(A&& a, B&& b) {
  return ranges::views::zip(std::forward<A>(a), std::forward<B>(b));
}

/// The bits of a float or double, for exact comparisons (never `==`: it equates 0 and -0 and
/// tells NaNs apart from themselves).
template <class Scalar>
[[nodiscard]] constexpr auto bits_of(Scalar x) noexcept {
  if constexpr (sizeof(Scalar) == 4) {
    return std::bit_cast<std::uint32_t>(x);
  } else {
    static_assert(sizeof(Scalar) == 8, "bits_of: float or double");
    return std::bit_cast<std::uint64_t>(x);
  }
}

/// True when two ranges of numbers have the same length and the same bits, element by element.
template <class RangeA, class RangeB>
[[nodiscard]] bool bitwise_equal(const RangeA& a, const RangeB& b) {
  auto ia = a.begin();
  auto ib = b.begin();
  for (; ia != a.end() && ib != b.end(); ++ia, ++ib) {
    if (bits_of(*ia) != bits_of(*ib)) return false;
  }
  return ia == a.end() && ib == b.end();
}

/// FNV-1a (64-bit) of the bits of a range of numbers: a fingerprint of a network's state.
template <class Range>
[[nodiscard]] std::uint64_t hash_bits(const Range& values, std::uint64_t h = 0xCBF29CE484222325ULL) {
  for (const auto& x : values) {
    auto bits = bits_of(x);
    for (std::size_t i = 0; i < sizeof(bits); ++i) {
      h ^= static_cast<std::uint8_t>(bits >> (8 * i));
      h *= 0x100000001B3ULL;
    }
  }
  return h;
}

}  // namespace sac::nn
