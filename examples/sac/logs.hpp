// The temporary files that a stop during a write left in a run folder (remove_stale_temporaries;
// the files are written whole by sac::write_file_atomically), and its logs cut back to its
// checkpoint's step for a run resumed in its own folder (trim_log, last_row_step). A run stopped
// without its last save (killed, out of power, a crash) has logged rows past the checkpoint it
// resumes from, and perhaps a last line cut short. Resumed, it writes those steps again:
// appended after them, they stood twice, the cut line ran into the next row and `sac plot`
// refused it.
#pragma once
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <ios>
#include <iterator>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>

#include "../whole_number.hpp"

import sac.core;

namespace sac_cli {

/// Removes the temporary files that a run stopped during a write left in run folder `dir`:
/// `checkpoint.safetensors`, `options.ini`, `metrics.csv` or `eval.csv` + ".tmp-" + a process id
/// (a checkpoint's can be tens of MB). Call it only while holding the folder (FolderLock): no
/// other run's write is then under way. Returns how many it removed.
inline std::size_t remove_stale_temporaries(const std::filesystem::path& dir) {
  std::size_t removed = 0;
  std::error_code ec;
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string file = it->path().filename().string();
    for (const std::string_view name : {"checkpoint.safetensors", "options.ini", "metrics.csv", "eval.csv"}) {
      const std::string prefix = std::string(name) + ".tmp-";
      unsigned long pid = 0;
      std::error_code e;
      if (file.rfind(prefix, 0) == 0 && sac_examples::parse_whole(std::string_view(file).substr(prefix.size()), pid) &&
          it->is_regular_file(e) && std::filesystem::remove(it->path(), e)) {
        ++removed;
      }
    }
  }
  return removed;
}

/// The step that a log row gives in its comma-separated field `column` (0-based), if it reads
/// as a whole number.
inline std::optional<long long> row_step(std::string_view row, int column) {
  for (int i = 0; i < column; ++i) {
    const std::size_t comma = row.find(',');
    if (comma == std::string_view::npos) return std::nullopt;
    row.remove_prefix(comma + 1);
  }
  long long step = 0;
  if (!sac_examples::parse_whole(row.substr(0, row.find(',')), step)) return std::nullopt;
  return step;
}

/// Log file `path` (a header line, then rows whose field `column` is the step) without its rows
/// past `last_step` and without a last line that lacks its newline (a write cut short cannot be
/// told from a whole row), rewritten whole (sac::write_file_atomically) when there is any to
/// drop. Rows whose step does not read stay as they are. Returns how many lines were dropped
/// (0 for a file that does not exist), or an io Error.
inline sac::Expected<std::size_t> trim_log(const std::filesystem::path& path, int column, long long last_step) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return std::size_t{0};
  if (std::filesystem::is_directory(path, ec)) return sac::fail(sac::ErrorCode::io, "cannot read " + path.string() + ": a directory");
  std::ifstream in(path, std::ios::binary);
  std::string text;
  try {  // libstdc++'s filebuf throws out of a failed read
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  } catch (const std::ios_base::failure& e) {
    return sac::fail(sac::ErrorCode::io, "cannot read " + path.string() + ": " + e.what());
  }
  if (!in.is_open() || in.bad()) return sac::fail(sac::ErrorCode::io, "cannot read " + path.string());
  std::string kept;
  std::size_t dropped = 0;
  for (std::size_t begin = 0, line = 0; begin < text.size(); ++line) {
    const std::size_t newline = text.find('\n', begin);
    if (newline == std::string::npos) {  // cut short
      ++dropped;
      break;
    }
    const std::string_view row(text.data() + begin, newline - begin);
    const std::optional<long long> step = line == 0 ? std::nullopt : row_step(row, column);
    if (step && *step > last_step) {
      ++dropped;
    } else {
      kept.append(row).push_back('\n');
    }
    begin = newline + 1;
  }
  if (dropped == 0) return dropped;
  if (sac::Expected<void> written = sac::write_file_atomically(path, {kept}); !written) {
    return sac::Unexpected<sac::Error>(written.error());
  }
  return dropped;
}

/// The step of the last whole row of log file `path` (field `column`), if it has one that reads.
inline std::optional<long long> last_row_step(const std::filesystem::path& path, int column) {
  std::ifstream in(path, std::ios::binary);
  std::string line, last;
  bool header = true;
  try {
    while (std::getline(in, line)) {
      if (in.eof()) break;  // no newline after it: cut short
      if (!header) last = line;
      header = false;
    }
  } catch (const std::ios_base::failure&) {  // a folder
    return std::nullopt;
  }
  if (last.empty()) return std::nullopt;
  return row_step(last, column);
}

}  // namespace sac_cli
