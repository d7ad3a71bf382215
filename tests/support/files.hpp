// Test support: a scratch folder per test process, and whole files read as bytes.
#pragma once
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace sac::test {

/// The folder <temp>/<prefix>-<pid>, made if missing (the test removes it when done).
inline std::filesystem::path temp_dir(const std::string& prefix) {
  const std::filesystem::path d = std::filesystem::temp_directory_path() / (prefix + "-" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d;
}

/// Every byte of the file at `p` (empty when it cannot be read).
inline std::vector<char> read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace sac::test
