// Test support: whether a message holds printable ASCII alone (what sac::printable promises of
// the text it quotes).
#pragma once
#include <string_view>

namespace sac::test {

/// Whether every byte of `s` is printable ASCII (0x20 to 0x7e).
inline bool printable_ascii(std::string_view s) {
  for (const char c : s) {
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) return false;
  }
  return true;
}

}  // namespace sac::test
