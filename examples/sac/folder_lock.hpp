// A run folder held by one `sac train` run at a time. Two runs in one folder (a second command
// with --overwrite, or the same resume started twice) wrote the same logs and checkpoint at once.
// The hold is an advisory flock(2) on the folder itself: no file is left behind, and the kernel
// lets go when the process ends, however it ends (kill -9 included).
#pragma once
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <string>
#include <system_error>

namespace sac_cli {

/// The hold on a run folder, let go when destroyed (move-only).
class FolderLock {
 public:
  /// What trying to hold a folder came to.
  enum class Outcome {
    held,     ///< this process holds it
    in_use,   ///< another process holds it
    /// no flock could be taken (a folder this user may not read, some network filesystems): the
    /// run goes on without
    unheld,
  };
  FolderLock() = default;
  /// Tries to hold folder `dir` (made first, with its parents, if missing); `error` gets why it
  /// could not be made (then outcome() is unheld and the caller says so).
  FolderLock(const std::filesystem::path& dir, std::string& error) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) {
      error = "cannot create " + dir.string() + ": " + ec.message();
      return;
    }
    fd_ = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd_ < 0) return;  // (a folder with write but no read permission took runs before)
    if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) {
      outcome_ = Outcome::held;
    } else if (errno == EWOULDBLOCK) {
      outcome_ = Outcome::in_use;
    }
  }
  FolderLock(FolderLock&& other) noexcept : fd_(other.fd_), outcome_(other.outcome_) { other.fd_ = -1; }
  FolderLock& operator=(FolderLock&& other) noexcept {
    if (this != &other) {
      release();
      fd_ = other.fd_;
      outcome_ = other.outcome_;
      other.fd_ = -1;
    }
    return *this;
  }
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;
  ~FolderLock() { release(); }

  /// Whether this process holds the folder, another does, or no flock could be taken.
  [[nodiscard]] Outcome outcome() const noexcept { return outcome_; }

  /// Whether another process holds folder `dir` now (false for a folder that does not exist):
  /// a look that holds nothing and makes nothing, for `sac ablate` before its first run.
  [[nodiscard]] static bool in_use(const std::filesystem::path& dir) {
    const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) return false;
    const bool held_elsewhere = ::flock(fd, LOCK_EX | LOCK_NB) != 0 && errno == EWOULDBLOCK;
    ::close(fd);
    return held_elsewhere;
  }

 private:
  void release() noexcept {
    if (fd_ >= 0) ::close(fd_);  // closing lets go of the flock
    fd_ = -1;
  }
  int fd_ = -1;
  Outcome outcome_ = Outcome::unheld;
};

}  // namespace sac_cli
