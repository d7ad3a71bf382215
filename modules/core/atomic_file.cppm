// A file replaced whole or not at all, and durably: its bytes go into a temporary file beside it
// ("<path>.tmp-<process id>"), are flushed to the disk (fsync), and the temporary file is renamed
// over `path`; then the folder's entry is flushed too. A write stopped at any point (the process
// killed, the power cut, the disk full) leaves the old file or the new one under `path`'s name,
// never a part of one. Checkpoints and a run folder's text files are written so.
module;
#include <fcntl.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <cstddef>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <string>
#include <string_view>
#include <system_error>

export module sac.core:atomic_file;

import :expected;

namespace sac::detail {

// Writes all `size` bytes at `p` to `fd`, retrying short writes and EINTR; false with errno set.
inline bool write_all(int fd, const char* p, std::size_t size) noexcept {
  while (size > 0) {
    const ::ssize_t w = ::write(fd, p, size);
    if (w < 0 && errno == EINTR) continue;
    if (w < 0) return false;
    if (w == 0) {
      errno = EIO;
      return false;
    }
    p += w;
    size -= std::size_t(w);
  }
  return true;
}

// Flushes the entry of a file renamed into `dir` (best effort: some filesystems cannot fsync a
// folder, and the file's bytes are already on the disk).
inline void sync_folder(const std::filesystem::path& dir) noexcept {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  (void)::fsync(fd);
  ::close(fd);
}

}  // namespace sac::detail

export namespace sac {

/// Replaces `path` with the concatenation of `pieces`, whole or not at all (see the file's
/// comment); on failure `path` is untouched, the temporary file is removed and the Error names
/// the file and the system's reason.
[[nodiscard]] inline Expected<void> write_file_atomically(const std::filesystem::path& path,
                                                          std::initializer_list<std::string_view> pieces) {
  const std::filesystem::path tmp = path.string() + ".tmp-" + std::to_string(::getpid());
  std::error_code ec;
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return fail(ErrorCode::io, "cannot create " + tmp.string() + ": " + std::strerror(errno));
  bool written = true;
  for (const std::string_view piece : pieces) {
    if (!(written = detail::write_all(fd, piece.data(), piece.size()))) break;
  }
  written = written && ::fsync(fd) == 0;
  int saved_errno = errno;
  if (::close(fd) != 0 && written) {  // some filesystems (NFS) report a failed write only here
    written = false;
    saved_errno = errno;
  }
  if (!written) {
    std::filesystem::remove(tmp, ec);
    return fail(ErrorCode::io, "cannot write " + tmp.string() + ": " + std::strerror(saved_errno));
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    const std::string why = ec.message();
    std::filesystem::remove(tmp, ec);
    return fail(ErrorCode::io, "cannot rename " + tmp.string() + " to " + path.string() + ": " + why);
  }
  detail::sync_folder(path.parent_path());
  return ok();
}

}  // namespace sac
