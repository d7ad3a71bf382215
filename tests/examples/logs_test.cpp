// trim_log, last_row_step and remove_stale_temporaries (examples/sac/logs.hpp): a run's logs cut
// back to its checkpoint's step when `sac train` resumes in the run's folder, the step they end
// at, and the temporary files a stop left. (A file written whole: tests/core/atomic_file_test.cpp.)
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "sac/logs.hpp"

namespace logs_test {

namespace fs = std::filesystem;

// A file of its own under the temporary folder, holding `text`.
fs::path log_file(const std::string& name, const std::string& text) {
  const fs::path dir = fs::temp_directory_path() / "sac-logs-test";
  fs::create_directories(dir);
  const fs::path path = dir / name;
  std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
  return path;
}

std::string contents(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

const std::string metrics_header = "kind,step,return,length,critic_loss,actor_loss,alpha,entropy,mean_q\n";

TEST_CASE("row_step reads the step of a log row's field") {
  CHECK(sac_cli::row_step("episode,400,-1214.2,200,,,,,", 1) == 400);
  CHECK(sac_cli::row_step("update,1000,,,0.5,1,0.2,-1,-30", 1) == 1000);
  CHECK(sac_cli::row_step("800,-1746.1,72.09,0", 0) == 800);
  CHECK_FALSE(sac_cli::row_step("episode", 1).has_value());          // no such field
  CHECK_FALSE(sac_cli::row_step("episode,4e2,-1,200", 1).has_value());  // not a whole number
  CHECK_FALSE(sac_cli::row_step("episode,,-1,200", 1).has_value());
  CHECK_FALSE(sac_cli::row_step("step,mean_return", 0).has_value());  // a header
}

TEST_CASE("trim_log drops the rows past the step and keeps the header and the rows up to it") {
  const fs::path path = log_file("metrics.csv", metrics_header +
                                                    "episode,200,-1651.5,200,,,,,\n"
                                                    "update,300,,,1.5,2,0.9,-0.5,-3\n"
                                                    "episode,400,-1214.2,200,,,,,\n"
                                                    "update,400,,,1.4,2,0.8,-0.6,-4\n"
                                                    "update,500,,,1.3,2,0.7,-0.7,-5\n"
                                                    "episode,600,-1812.9,200,,,,,\n");
  const sac::Expected<std::size_t> dropped = sac_cli::trim_log(path, 1, 400);
  REQUIRE(dropped.has_value());
  CHECK(*dropped == 2);
  CHECK(contents(path) == metrics_header +
                              "episode,200,-1651.5,200,,,,,\n"
                              "update,300,,,1.5,2,0.9,-0.5,-3\n"
                              "episode,400,-1214.2,200,,,,,\n"
                              "update,400,,,1.4,2,0.8,-0.6,-4\n");
  CHECK_FALSE(fs::exists(path.string() + ".tmp-" + std::to_string(::getpid())));
}

TEST_CASE("trim_log drops a last line cut short, even one whose step is not past") {
  const fs::path path = log_file("eval.csv", "step,mean_return,std_return,success_rate\n200,-1439.3,271.7,0\n400,-10");
  const sac::Expected<std::size_t> dropped = sac_cli::trim_log(path, 0, 400);
  REQUIRE(dropped.has_value());
  CHECK(*dropped == 1);
  CHECK(contents(path) == "step,mean_return,std_return,success_rate\n200,-1439.3,271.7,0\n");
}

TEST_CASE("trim_log keeps a row whose step does not read, and a file with nothing past the step") {
  const std::string text = metrics_header + "episode,200,-1651.5,200,,,,,\nepisode,2x0,-1,200,,,,,\n";
  const fs::path path = log_file("odd.csv", text);
  const sac::Expected<std::size_t> dropped = sac_cli::trim_log(path, 1, 200);
  REQUIRE(dropped.has_value());
  CHECK(*dropped == 0);
  CHECK(contents(path) == text);
}

TEST_CASE("trim_log of a header cut short leaves an empty file, of an empty or missing one nothing") {
  const fs::path cut = log_file("cut-header.csv", "kind,st");
  const sac::Expected<std::size_t> dropped = sac_cli::trim_log(cut, 1, 0);
  REQUIRE(dropped.has_value());
  CHECK(*dropped == 1);
  CHECK(fs::file_size(cut) == 0);
  const fs::path empty = log_file("empty.csv", "");
  CHECK(sac_cli::trim_log(empty, 1, 0).value() == 0);
  CHECK(sac_cli::trim_log(empty.parent_path() / "no-such-file.csv", 1, 0).value() == 0);
}

TEST_CASE("trim_log of a folder is an io Error") {
  const fs::path dir = fs::temp_directory_path() / "sac-logs-test" / "a-folder.csv";
  fs::create_directories(dir);
  const sac::Expected<std::size_t> dropped = sac_cli::trim_log(dir, 1, 0);
  REQUIRE_FALSE(dropped.has_value());
  CHECK(dropped.error().code == sac::ErrorCode::io);
  CHECK(dropped.error().detail.find("cannot read") != std::string::npos);
  CHECK(dropped.error().detail.find(": a directory") != std::string::npos);
}

TEST_CASE("last_row_step reads the step of the last whole row") {
  const std::string header = "step,mean_return,std_return,success_rate\n";
  CHECK(sac_cli::last_row_step(log_file("last.csv", header + "200,-1.5,0.5,0\n400,-1.2,0.4,0\n"), 0) == 400);
  CHECK(sac_cli::last_row_step(log_file("last-cut.csv", header + "200,-1.5,0.5,0\n400,-1."), 0) == 200);  // a cut row is no row
  CHECK_FALSE(sac_cli::last_row_step(log_file("last-header.csv", header), 0).has_value());
  CHECK_FALSE(sac_cli::last_row_step(log_file("last-odd.csv", header + "4x0,-1.2,0.4,0\n"), 0).has_value());
  CHECK_FALSE(sac_cli::last_row_step(fs::temp_directory_path() / "sac-logs-test" / "no-such-file.csv", 0).has_value());
}

TEST_CASE("remove_stale_temporaries removes a run file's temporary copies and nothing else") {
  const fs::path dir = fs::temp_directory_path() / "sac-logs-test" / "stale";
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const char* name : {"checkpoint.safetensors.tmp-123", "options.ini.tmp-4", "metrics.csv.tmp-56", "eval.csv.tmp-7",  // removed
                           "checkpoint.safetensors.tmp-", "checkpoint.safetensors.tmp-12a", "notes.tmp-123", "checkpoint.safetensors",
                           "xcheckpoint.safetensors.tmp-1"}) {
    log_file("stale/" + std::string(name), "x");
  }
  fs::create_directories(dir / "eval.csv.tmp-9");  // a folder of that name is not a file left by a write
  CHECK(sac_cli::remove_stale_temporaries(dir) == 4);
  std::vector<std::string> left;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) left.push_back(e.path().filename().string());
  std::sort(left.begin(), left.end());
  CHECK(left == std::vector<std::string>{"checkpoint.safetensors", "checkpoint.safetensors.tmp-", "checkpoint.safetensors.tmp-12a",
                                         "eval.csv.tmp-9", "notes.tmp-123", "xcheckpoint.safetensors.tmp-1"});
}

}  // namespace logs_test
