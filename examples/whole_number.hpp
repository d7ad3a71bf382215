// The examples' one reading of a whole decimal number from a command-line word.
#pragma once
#include <charconv>
#include <string_view>
#include <system_error>

namespace sac_examples {

/// Whether all of `text` is one decimal number that fits T, stored in `out`: no fraction, no
/// exponent, no '+', no sign for an unsigned T, and no overflow (atoi and strtoll saturate or stop early).
template <class T>
[[nodiscard]] bool parse_whole(std::string_view text, T& out) {
  const char* const last = text.data() + text.size();
  const auto [end, ec] = std::from_chars(text.data(), last, out);
  return ec == std::errc{} && end == last;
}

}  // namespace sac_examples
