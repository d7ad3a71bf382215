// The project's own random numbers: xoshiro256++ seeded through splitmix64, with uniform and
// standard-normal draws whose algorithms are written here, so a seed gives the same numbers with
// every compiler and standard library (std:: distributions differ between libraries).
module;
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

export module sac.core:rng;

import :contract;

export namespace sac {

/// splitmix64: advances `state` and returns the next output (Steele, Lea, Flood 2014).
[[nodiscard]] constexpr std::uint64_t splitmix64(std::uint64_t& state) noexcept {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// The complete state of an Rng, for checkpoints and equality checks.
using RngState = std::array<std::uint64_t, 4>;

/// xoshiro256++ (Blackman and Vigna 2019): 256-bit state, period 2^256 - 1, passes BigCrush.
/// Independent streams come from `Rng(seed, stream)` (stream k is k jumps of 2^128 draws past
/// stream 0, so streams never overlap) or from `split()`.
class Rng {
 public:
  /// The generator for `seed`, stream `stream` (default 0).
  explicit constexpr Rng(std::uint64_t seed = 0, std::uint64_t stream = 0) noexcept {
    std::uint64_t sm = seed;
    for (std::uint64_t& word : s_) word = splitmix64(sm);
    for (std::uint64_t i = 0; i < stream; ++i) jump();
  }

  /// The next 64 random bits.
  constexpr std::uint64_t next_u64() noexcept {
    const std::uint64_t result = std::rotl(s_[0] + s_[3], 23) + s_[0];
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = std::rotl(s_[3], 45);
    return result;
  }

  /// Advances the state by 2^128 draws (the reference jump polynomial).
  constexpr void jump() noexcept {
    constexpr std::array<std::uint64_t, 4> kJump = {0x180EC6D33CFD0ABAULL, 0xD5A61266F0C9392CULL,
                                                    0xA9582618E03FC9AAULL, 0x39ABDC4529B1661CULL};
    RngState acc{};
    for (std::uint64_t word : kJump) {
      for (int b = 0; b < 64; ++b) {
        if ((word & (std::uint64_t{1} << b)) != 0) {
          for (int i = 0; i < 4; ++i) acc[static_cast<std::size_t>(i)] ^= s_[static_cast<std::size_t>(i)];
        }
        (void)next_u64();
      }
    }
    s_ = acc;
  }

  /// A new generator independent of this one: seeded from this one's next output, which it consumes.
  [[nodiscard]] constexpr Rng split() noexcept { return Rng(next_u64()); }

  /// Uniform float in [0, 1): the top 24 bits, so every value is a multiple of 2^-24.
  constexpr float uniform_float() noexcept {
    return static_cast<float>(next_u64() >> 40) * 0x1.0p-24f;
  }
  /// Uniform double in [0, 1): the top 53 bits, so every value is a multiple of 2^-53.
  constexpr double uniform_double() noexcept {
    return static_cast<double>(next_u64() >> 11) * 0x1.0p-53;
  }
  /// Uniform double in [low, high): low + (high - low) u, as numpy's `uniform(low, high)`.
  constexpr double uniform(double low, double high) noexcept { return low + (high - low) * uniform_double(); }
  /// Uniform float in [low, high).
  constexpr float uniform(float low, float high) noexcept { return low + (high - low) * uniform_float(); }

  /// Uniform integer in [0, n), unbiased (Lemire's multiply-and-reject); precondition n > 0.
  constexpr std::uint64_t below(std::uint64_t n) {
    expects(n > 0, "Rng::below(n) needs n > 0");
    __extension__ using u128 = unsigned __int128;
    u128 m = static_cast<u128>(next_u64()) * n;
    auto low = static_cast<std::uint64_t>(m);
    if (low < n) {
      const std::uint64_t threshold = (0 - n) % n;
      while (low < threshold) {
        m = static_cast<u128>(next_u64()) * n;
        low = static_cast<std::uint64_t>(m);
      }
    }
    return static_cast<std::uint64_t>(m >> 64);
  }

  /// Standard normal double (Marsaglia's polar method; no value is cached between calls, so the
  /// state is only the four words).
  double normal_double() noexcept {
    for (;;) {
      const double u = 2.0 * uniform_double() - 1.0;
      const double v = 2.0 * uniform_double() - 1.0;
      const double s = u * u + v * v;
      if (s > 0.0 && s < 1.0) return u * std::sqrt(-2.0 * std::log(s) / s);
    }
  }
  /// Standard normal float: a normal double rounded to float.
  float normal_float() noexcept { return static_cast<float>(normal_double()); }
  /// Standard normal in Scalar: normal_float() for 4-byte Scalar, else the normal double converted.
  template <class Scalar>
  Scalar normal() noexcept {
    if constexpr (sizeof(Scalar) == 4) {
      return normal_float();
    } else {
      return Scalar(normal_double());
    }
  }

  /// The state, for checkpoints.
  [[nodiscard]] constexpr const RngState& state() const noexcept { return s_; }
  /// Restores a state taken with state(); precondition: not all zero (xoshiro's one bad state).
  constexpr void set_state(const RngState& state) {
    expects((state[0] | state[1] | state[2] | state[3]) != 0, "Rng state must not be all zero");
    s_ = state;
  }
  /// Two generators are equal when their states are.
  friend constexpr bool operator==(const Rng&, const Rng&) = default;

 private:
  RngState s_{};
};

}  // namespace sac
