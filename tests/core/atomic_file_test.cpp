// write_file_atomically (modules/core/atomic_file.cppm): a file replaced whole or not at all. The
// new bytes are the pieces joined; a failure at any step (the temporary file cannot be made, a
// write fails part-way, the rename fails) leaves the old file as it was and no temporary file.
#include <doctest/doctest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <string>
#include <vector>

#include "../support/files.hpp"

import sac.core;

namespace atomic_file_test {

namespace fs = std::filesystem;

std::string text_of(const fs::path& p) {
  const std::vector<char> bytes = sac::test::read_bytes(p);
  return {bytes.begin(), bytes.end()};
}

std::string temporary_of(const fs::path& p) { return p.string() + ".tmp-" + std::to_string(::getpid()); }

// While alive, files this process writes may hold at most `bytes` bytes: a longer write fails with
// EFBIG (SIGXFSZ, which would end the process, is ignored meanwhile), as a full disk fails one.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    ::getrlimit(RLIMIT_FSIZE, &saved_);
    old_handler_ = std::signal(SIGXFSZ, SIG_IGN);
    rlimit limit = saved_;
    limit.rlim_cur = bytes;
    ok_ = ::setrlimit(RLIMIT_FSIZE, &limit) == 0;
  }
  FileSizeLimit(const FileSizeLimit&) = delete;
  FileSizeLimit& operator=(const FileSizeLimit&) = delete;
  ~FileSizeLimit() {
    ::setrlimit(RLIMIT_FSIZE, &saved_);
    std::signal(SIGXFSZ, old_handler_);
  }
  [[nodiscard]] bool ok() const noexcept { return ok_; }

 private:
  rlimit saved_{};
  void (*old_handler_)(int) = SIG_DFL;
  bool ok_ = false;
};

TEST_CASE("write_file_atomically replaces the file with its pieces joined and leaves no temporary file") {
  const fs::path dir = sac::test::temp_dir("sac-atomic-file-test");
  const fs::path path = dir / "options.ini";
  REQUIRE(sac::write_file_atomically(path, {"env = pendulum\n", "steps = 300\n"}).has_value());
  CHECK(text_of(path) == "env = pendulum\nsteps = 300\n");
  REQUIRE(sac::write_file_atomically(path, {"steps = 400\n"}).has_value());  // shorter: nothing of the old is left
  CHECK(text_of(path) == "steps = 400\n");
  REQUIRE(sac::write_file_atomically(path, {}).has_value());
  CHECK(fs::file_size(path) == 0);
  const std::string zeros("\0\0a\0", 4);  // bytes, not C strings
  REQUIRE(sac::write_file_atomically(path, {zeros, zeros}).has_value());
  CHECK(text_of(path) == zeros + zeros);
  CHECK_FALSE(fs::exists(temporary_of(path)));
  fs::remove_all(dir);
}

TEST_CASE("write_file_atomically fails with the reason and leaves the old file when a write fails part-way") {
  const fs::path dir = sac::test::temp_dir("sac-atomic-file-test");
  const fs::path path = dir / "checkpoint.safetensors";
  REQUIRE(sac::write_file_atomically(path, {"the old file\n"}).has_value());
  const std::string big(100000, 'x');
  sac::Expected<void> written = sac::ok();
  {
    const FileSizeLimit limit(4096);
    REQUIRE(limit.ok());
    written = sac::write_file_atomically(path, {"head\n", big});
  }
  REQUIRE_FALSE(written.has_value());
  CHECK(written.error().code == sac::ErrorCode::io);
  CHECK(written.error().detail == "cannot write " + temporary_of(path) + ": File too large");
  CHECK(text_of(path) == "the old file\n");
  CHECK_FALSE(fs::exists(temporary_of(path)));
  fs::remove_all(dir);
}

TEST_CASE("write_file_atomically fails and leaves what is there when the temporary file or the rename cannot be made") {
  const fs::path dir = sac::test::temp_dir("sac-atomic-file-test");
  // A folder in the way: the rename fails, the folder stays and no temporary file is left.
  const fs::path folder = dir / "a-folder.ini";
  fs::create_directories(folder);
  const sac::Expected<void> over_folder = sac::write_file_atomically(folder, {"x\n"});
  REQUIRE_FALSE(over_folder.has_value());
  CHECK(over_folder.error().code == sac::ErrorCode::io);
  CHECK(over_folder.error().detail.find("cannot rename " + temporary_of(folder) + " to " + folder.string() + ": ") == 0);
  CHECK(fs::is_directory(folder));
  CHECK_FALSE(fs::exists(temporary_of(folder)));
  // A folder that does not exist: the temporary file cannot be made.
  const fs::path nowhere = dir / "no-such-folder" / "options.ini";
  const sac::Expected<void> unmade = sac::write_file_atomically(nowhere, {"x\n"});
  REQUIRE_FALSE(unmade.has_value());
  CHECK(unmade.error().code == sac::ErrorCode::io);
  CHECK(unmade.error().detail == "cannot create " + temporary_of(nowhere) + ": No such file or directory");
  CHECK_FALSE(fs::exists(nowhere.parent_path()));
  fs::remove_all(dir);
}

}  // namespace atomic_file_test
