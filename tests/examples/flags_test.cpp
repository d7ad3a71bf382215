// The examples' flag table (examples/flags.hpp): each flag is read by its own entry, and a flag
// that is not in the table, lacks its value or has a refused one stops the program with code 2.
#include <doctest/doctest.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "flags.hpp"

namespace flags_test {

// argv after the program's name, as the parser reads it.
struct Args {
  std::vector<std::string> words;
  std::vector<char*> pointers;
  explicit Args(std::vector<std::string> w) : words(std::move(w)) {
    for (std::string& s : words) pointers.push_back(s.data());
  }
  std::span<char* const> span() const { return pointers; }
};

struct Table {
  long long steps = 20000;
  std::uint64_t seed = 0;
  std::string out = "runs";
  std::vector<sac_examples::Flag> flags;
  Table() {
    flags = {
        {"--steps", "N", "a whole number of at least 1", std::to_string(steps), sac_examples::whole_at_least(steps, 1LL)},
        {"--seed", "N", "a whole number", std::to_string(seed), sac_examples::whole_at_least(seed, std::uint64_t{0})},
        {"--out", "DIR", "a folder's path", out,
         [this](std::string_view v) {
           out = v;
           return !v.empty();
         }},
    };
  }
  Table(const Table&) = delete;  // the entries write into this object's members
  std::optional<int> parse(std::vector<std::string> words) {
    const Args args(std::move(words));
    return sac_examples::parse_flags("flags_test", args.span(), flags);
  }
};

TEST_CASE("each flag in the table stores its own value; the last of a repeated flag wins") {
  Table t;
  CHECK_FALSE(t.parse({}).has_value());
  CHECK(t.steps == 20000);
  CHECK_FALSE(t.parse({"--seed", "7", "--steps", "600", "--out", "/tmp/x", "--steps", "601"}).has_value());
  CHECK(t.steps == 601);
  CHECK(t.seed == 7);
  CHECK(t.out == "/tmp/x");
  CHECK_FALSE(t.parse({"--seed", "18446744073709551615"}).has_value());
  CHECK(t.seed == 18446744073709551615ULL);
}

TEST_CASE("an unknown flag, a missing value and a refused value are usage errors that leave the value as it was") {
  Table t;
  CHECK(t.parse({"--stepz", "10"}) == 2);
  CHECK(t.parse({"--steps"}) == 2);
  CHECK(t.steps == 20000);
  for (const char* bad : {"0", "-5", "1.5", "1e30", "+3", "12abc", "", "99999999999999999999"}) {
    CAPTURE(bad);
    CHECK(t.parse({"--steps", bad}) == 2);
    CHECK(t.steps == 20000);
  }
  CHECK(t.parse({"--seed", "-1"}) == 2);
  CHECK(t.seed == 0);
  CHECK(t.parse({"--out", ""}) == 2);
  CHECK(t.parse({"7"}) == 2);  // a value without its flag
  // The words after the first error are not read.
  CHECK(t.parse({"--bogus", "--steps", "5"}) == 2);
  CHECK(t.steps == 20000);
}

TEST_CASE("--help and -h end the parse with code 0, before the words after them") {
  Table t;
  CHECK(t.parse({"--help"}) == 0);
  CHECK(t.parse({"-h", "--steps", "5"}) == 0);
  CHECK(t.steps == 20000);
  CHECK(t.parse({"--steps", "5", "--help"}) == 0);  // the words before it are read
  CHECK(t.steps == 5);
}

TEST_CASE("main's arguments: argv[0] is skipped, and argc 0 or 1 reads nothing") {
  Table t;
  std::string program = "flags_test", flag = "--steps", value = "42";
  char* none[] = {nullptr};
  CHECK_FALSE(sac_examples::parse_flags("flags_test", 0, none, t.flags).has_value());
  char* alone[] = {program.data(), nullptr};
  CHECK_FALSE(sac_examples::parse_flags("flags_test", 1, alone, t.flags).has_value());
  CHECK(t.steps == 20000);
  char* three[] = {program.data(), flag.data(), value.data(), nullptr};
  CHECK_FALSE(sac_examples::parse_flags("flags_test", 3, three, t.flags).has_value());
  CHECK(t.steps == 42);
}

TEST_CASE("the usage line names every flag of the table with its placeholder, in order") {
  Table t;
  CHECK(sac_examples::usage_line("flags_test", t.flags) == "usage: flags_test [--steps N] [--seed N] [--out DIR]\n");
}

TEST_CASE("shortest gives the text that reads back to the double") {
  CHECK(sac_examples::shortest(-200.0) == "-200");
  CHECK(sac_examples::shortest(0.001) == "0.001");
  CHECK(sac_examples::shortest(0.1 + 0.2) == "0.30000000000000004");
}

}  // namespace flags_test
