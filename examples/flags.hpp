// The examples' command lines: `--flag value` pairs read by one table that names each flag once,
// with what its value may be. The usage line, --help, the unknown-flag check and the messages for
// a missing or refused value all come from that table (before, each example listed its flags in a
// `known` array and again in an if-chain, and a flag added to one and not the other was ignored or refused).
#pragma once
#include <algorithm>
#include <charconv>
#include <cstddef>
#include <cstdio>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <system_error>

#include "shortest.hpp"
#include "whole_number.hpp"

namespace sac_examples {

/// One flag that takes a value: its name, the value's placeholder in the usage line, what the value
/// may be (for --help and for the message that refuses one), its default (for --help), and what
/// takes it (false: refused).
struct Flag {
  std::string_view name;                      // "--steps"
  std::string_view placeholder;               // "N", "DIR", "1|2"
  std::string takes;                          // "a whole number of at least 1"
  std::string default_value;                  // "20000"
  std::function<bool(std::string_view)> set;  // stores the value; false when it is not one that `takes` allows
};

/// "usage: <program> [--a N] [--b DIR]\n", from the table.
inline std::string usage_line(std::string_view program, std::span<const Flag> flags) {
  std::string line = "usage: " + std::string(program);
  for (const Flag& f : flags) line += " [" + std::string(f.name) + " " + std::string(f.placeholder) + "]";
  return line + "\n";
}

/// Reads `args` (argv after the program's name) as `--flag value` pairs by `flags`; a flag given
/// twice keeps its last value. Returns nullopt when all were taken, else the exit code: 0 after
/// --help (or -h) printed the usage and each flag's values on stdout; 2 after an unknown flag, a
/// flag without a value or a refused value, said on stderr as "<program>: <why>" and the usage line.
inline std::optional<int> parse_flags(std::string_view program, std::span<char* const> args, std::span<const Flag> flags) {
  const std::string usage = usage_line(program, flags);
  const auto refuse = [&](const std::string& why) {
    std::fprintf(stderr, "%.*s: %s\n%s", int(program.size()), program.data(), why.c_str(), usage.c_str());
    return 2;
  };
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string_view word = args[i];
    if (word == "--help" || word == "-h") {
      std::fputs(usage.c_str(), stdout);
      std::size_t width = 0;
      for (const Flag& f : flags) width = std::max(width, f.name.size() + 1 + f.placeholder.size());
      for (const Flag& f : flags) {
        const std::string left = std::string(f.name) + " " + std::string(f.placeholder);
        std::printf("  %-*s  %s (default %s)\n", int(width), left.c_str(), f.takes.c_str(), f.default_value.c_str());
      }
      return 0;
    }
    const Flag* flag = nullptr;
    for (const Flag& f : flags) {
      if (f.name == word) flag = &f;
    }
    if (flag == nullptr) return refuse("unknown flag: " + std::string(word));
    if (i + 1 >= args.size()) return refuse("missing value after " + std::string(word));
    const std::string_view value = args[++i];
    if (!flag->set(value)) {
      return refuse(std::string(word) + " takes " + flag->takes + ", not " + (value.empty() ? "an empty word" : std::string(value)));
    }
  }
  return std::nullopt;
}

/// parse_flags on main's arguments (argv[0] is the program's path; argc may be 0).
inline std::optional<int> parse_flags(std::string_view program, int argc, char** argv, std::span<const Flag> flags) {
  return parse_flags(program, std::span<char* const>(argv + (argc > 0 ? 1 : 0), std::size_t(argc > 1 ? argc - 1 : 0)), flags);
}

/// A Flag::set that stores a whole decimal number of at least `min` in `out` (parse_whole's rules:
/// "1.5", "1e30", "+3" and overflow are refused).
template <class T>
std::function<bool(std::string_view)> whole_at_least(T& out, T min) {
  return [&out, min](std::string_view text) {
    T v{};
    if (!parse_whole(text, v) || v < min) return false;
    out = v;
    return true;
  };
}

}  // namespace sac_examples
