// The examples' one writing of a double for a person to read and a program to read back: the
// shortest text that converts back to the same bits.
#pragma once
#include <charconv>
#include <string>
#include <system_error>

namespace sac_examples {

/// A double as the shortest text that reads back to it ("-200", "0.001", "0.99123456789012").
inline std::string shortest(double x) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, x);
  return ec == std::errc{} ? std::string(buf, end) : std::string("?");
}

}  // namespace sac_examples
