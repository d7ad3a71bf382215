// A path or value as one word of a POSIX shell command, for the commands the `sac` program prints
// for a person to paste (the resume command of an interrupted run, the folder to resume in).
#pragma once
#include <string>
#include <string_view>

namespace sac_examples {

/// `text` as one shell word: unchanged when every character is one a shell takes literally
/// (letters, digits and `_ - . / + , : = @ %`), else in single quotes, each ' as '\'' ("runs/a b"
/// is 'runs/a b', "it's" is 'it'\''s'); the empty text is ''.
inline std::string shell_word(std::string_view text) {
  const auto literal = [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' || c == '.' ||
           c == '/' || c == '+' || c == ',' || c == ':' || c == '=' || c == '@' || c == '%';
  };
  bool plain = !text.empty();
  for (char c : text) plain = plain && literal(c);
  if (plain) return std::string(text);
  std::string word = "'";
  for (char c : text) word += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return word + "'";
}

}  // namespace sac_examples
