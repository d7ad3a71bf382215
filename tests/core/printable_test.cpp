#include <doctest/doctest.h>

#include <cstddef>
#include <string>
#include <string_view>

#include "../support/printable_ascii.hpp"

import sac.core;

namespace {
// Reads printable()'s output back to the bytes it quotes (the test's own decoder).
std::string unquote(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '\\') {
      out += s[i];
    } else if (s[i + 1] == '\\') {
      out += '\\';
      ++i;
    } else {
      REQUIRE(s[i + 1] == 'x');
      out += static_cast<char>(std::stoi(std::string(s.substr(i + 2, 2)), nullptr, 16));
      i += 3;
    }
  }
  return out;
}
}  // namespace

TEST_CASE("printable keeps printable ASCII and quotes every other byte as \\xNN, a backslash as \\\\") {
  CHECK(sac::printable("data_offsets") == "data_offsets");
  CHECK(sac::printable(" ~!\"'{}") == " ~!\"'{}");
  CHECK(sac::printable("d\x1b[2Jtype") == "d\\x1b[2Jtype");  // an escape sequence: ESC shown, not sent
  CHECK(sac::printable(std::string_view("a\0b", 3)) == "a\\x00b");
  CHECK(sac::printable("tab\there\nnew\r\x7f") == "tab\\x09here\\x0anew\\x0d\\x7f");
  CHECK(sac::printable("F32\xc3\xa9\x9b") == "F32\\xc3\\xa9\\x9b");  // non-ASCII (UTF-8 or not, C1 CSI 0x9b) quoted
  CHECK(sac::printable("a\\x1b") == "a\\\\x1b");  // a backslash in the text: the quote stays unambiguous
  CHECK(sac::printable("") == "");
}

TEST_CASE("printable's output is printable ASCII for every byte, and reads back to the text") {
  std::string every;
  for (int b = 0; b < 256; ++b) every += static_cast<char>(b);
  const std::string q = sac::printable(every, every.size());
  CHECK(sac::test::printable_ascii(q));
  CHECK(unquote(q) == every);
  CHECK(q.size() == 94 + 2 + 161 * 4);  // 94 printable bytes kept, the backslash doubled, the 161 others as \xNN
}

TEST_CASE("printable quotes at most max_bytes bytes, then says how long the text is") {
  const std::string key(100000, 'k');
  CHECK(sac::printable(key) == std::string(sac::printable_bytes, 'k') + "... (100000 bytes)");
  CHECK(sac::printable("abcdef", 3) == "abc... (6 bytes)");
  CHECK(sac::printable("abc", 3) == "abc");  // exactly max_bytes: whole
  CHECK(sac::printable("\x1b\x1b\x1b\x1b", 2) == "\\x1b\\x1b... (4 bytes)");  // the limit counts the text's bytes
  CHECK(sac::printable("abc", 0) == "... (3 bytes)");
}
