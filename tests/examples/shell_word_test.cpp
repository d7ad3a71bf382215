// shell_word (examples/shell_word.hpp): the words the `sac` program prints in commands to paste
// must reach a POSIX shell's program as the same text.
#include <doctest/doctest.h>

#include <cstdio>
#include <string>
#include <vector>

#include "shell_word.hpp"

namespace shell_word_test {

// What /bin/sh passes to printf for `word` (the text printf writes back with %s).
std::string as_the_shell_reads(const std::string& word) {
  const std::string command = "printf '%s' " + word;
  std::FILE* pipe = ::popen(command.c_str(), "r");
  REQUIRE(pipe != nullptr);
  std::string out;
  char buf[256];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, pipe)) > 0;) out.append(buf, n);
  REQUIRE(::pclose(pipe) == 0);
  return out;
}

TEST_CASE("shell_word leaves a plain path as it is") {
  CHECK(sac_examples::shell_word("runs/pendulum-0/checkpoint.safetensors") == "runs/pendulum-0/checkpoint.safetensors");
  CHECK(sac_examples::shell_word("/tmp/a_b+c,d:e=f@g%h") == "/tmp/a_b+c,d:e=f@g%h");
}

TEST_CASE("shell_word quotes what a shell would split, expand or take as syntax") {
  CHECK(sac_examples::shell_word("runs/a b") == "'runs/a b'");
  CHECK(sac_examples::shell_word("it's") == "'it'\\''s'");
  CHECK(sac_examples::shell_word("") == "''");
  CHECK(sac_examples::shell_word("~/runs") == "'~/runs'");
}

TEST_CASE("the shell reads each shell_word back as the text it came from") {
  const std::vector<std::string> texts = {
      "runs/plain", "runs/a b", "it's", "'", "''", "a'b'c", "$HOME", "`date`", "$(date)", "*", "a;b", "a&b", "a|b",
      "a\\b", "\"q\"", "~", "#x", "tab\there", "new\nline", "!", "{a,b}", "[ab]", "é ü", "-x", "",
  };
  for (const std::string& text : texts) {
    CAPTURE(text);
    CHECK(as_the_shell_reads(sac_examples::shell_word(text)) == text);
  }
}

}  // namespace shell_word_test
