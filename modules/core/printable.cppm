// Text read from a file, made fit to quote in a message. A corrupt or crafted checkpoint, options
// file or log could otherwise put control characters and terminal escape sequences (ESC [ 2 J
// clears the screen) into the user's terminal through an error message, or a megabyte-long key.
module;
#include <cstddef>
#include <string>
#include <string_view>

export module sac.core:printable;

export namespace sac {

/// How many bytes of a text printable() quotes by default; enough for any key, name or number
/// that the library's files hold.
inline constexpr std::size_t printable_bytes = 64;

/// `text` as it may go into a message: printable ASCII as it is, a backslash as `\\` and every
/// other byte as `\xNN` (lower-case hex), so that the result is printable ASCII and reads back to
/// `text`; of a text longer than `max_bytes` only the first `max_bytes` bytes, then
/// "... (N bytes)".
[[nodiscard]] inline std::string printable(std::string_view text, std::size_t max_bytes = printable_bytes) {
  constexpr std::string_view hex = "0123456789abcdef";
  const std::size_t quoted = text.size() < max_bytes ? text.size() : max_bytes;
  std::string out;
  out.reserve(quoted + 24);
  for (std::size_t i = 0; i < quoted; ++i) {
    const auto byte = static_cast<unsigned char>(text[i]);
    if (byte == '\\') {
      out += "\\\\";
    } else if (byte >= 0x20 && byte < 0x7f) {
      out += static_cast<char>(byte);
    } else {
      out += "\\x";
      out += hex[byte >> 4];
      out += hex[byte & 0xf];
    }
  }
  if (quoted < text.size()) out += "... (" + std::to_string(text.size()) + " bytes)";
  return out;
}

}  // namespace sac
