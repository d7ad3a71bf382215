#include <doctest/doctest.h>
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "../support/contract_throw.hpp"
#include "../support/files.hpp"
#include "../support/printable_ascii.hpp"

import sac.core;

namespace safetensors_test {

namespace fs = std::filesystem;

fs::path temp_dir() { return sac::test::temp_dir("sac-safetensors-test"); }
using sac::test::read_bytes;
// A file of header text `header` (the 8-byte length before it) and `data` after it.
void write_file(const fs::path& p, const std::string& header, const std::vector<std::byte>& data = {}) {
  const std::uint64_t n = header.size();
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(&n), 8);
  out.write(header.data(), std::streamsize(header.size()));
  out.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size()));
}
// The checksum entry that makes `data` read as intact.
std::string checksum_of(const std::vector<std::byte>& data) {
  static constexpr char digits[] = "0123456789abcdef";
  std::uint64_t v = sac::fnv1a(data);
  std::string s(16, '0');
  for (int i = 15; i >= 0; --i, v >>= 4) s[std::size_t(i)] = digits[v & 0xF];
  return R"("checksum_fnv1a64":")" + s + "\"";
}
template <class T>
std::vector<T> values_of(std::span<const std::byte> bytes) {
  std::vector<T> v(bytes.size() / sizeof(T));
  std::memcpy(v.data(), bytes.data(), bytes.size());
  return v;
}

TEST_CASE("every dtype, an empty tensor and a scalar round-trip with their shapes, and metadata with escapes") {
  const fs::path dir = temp_dir();
  const std::vector<float> f32{1.5f, -0.0f, 3.0e38f, std::numeric_limits<float>::denorm_min(), 2.0f, 7.0f};
  const std::vector<double> f64{0.1, -2.5e300};
  const std::vector<std::int64_t> i64{-1, INT64_MAX};
  const std::vector<std::uint64_t> u64{UINT64_MAX};
  const std::vector<std::uint8_t> u8{0, 255, 7};
  sac::TensorWriter w;
  w.add("f32", sac::Dtype::f32, {2, 3}, std::span<const float>(f32));
  w.add("f64", sac::Dtype::f64, {2}, std::span<const double>(f64));
  w.add("i64", sac::Dtype::i64, {2, 1}, std::span<const std::int64_t>(i64));
  w.add("u64", sac::Dtype::u64, {}, std::span<const std::uint64_t>(u64));  // a scalar: shape [], one element
  w.add("u8", sac::Dtype::u8, {3}, std::span<const std::uint8_t>(u8));
  w.add("empty", sac::Dtype::f32, {0, 4}, std::span<const float>());
  const std::string tricky = "a \"quoted\" \\ path\n\ttab \x01 and UTF-8 \xce\xb8";
  w.metadata("tricky", tricky);
  w.metadata("tricky key \"", "v");
  w.metadata("replaced", "first");
  w.metadata("replaced", "second");
  CHECK(w.has_metadata("replaced"));
  CHECK_FALSE(w.has_metadata("absent"));
  const fs::path path = dir / "all.safetensors";
  REQUIRE(w.write_atomic(path).has_value());

  // The layout: an 8-byte length, a JSON header padded with spaces to a multiple of 8, then the data.
  const std::vector<char> bytes = read_bytes(path);
  std::uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  CHECK(n % 8 == 0);
  CHECK(bytes[8] == '{');
  CHECK(bytes.size() == 8 + n + 6 * 4 + 2 * 8 + 2 * 8 + 8 + 3);

  const auto f = sac::TensorFile::read(path);
  REQUIRE(f.has_value());
  CHECK(values_of<float>(f->tensor("f32", sac::Dtype::f32, {2, 3}).value()) == f32);
  CHECK(std::signbit(values_of<float>(f->tensor("f32", sac::Dtype::f32, {2, 3}).value())[1]));
  CHECK(values_of<double>(f->tensor("f64", sac::Dtype::f64, {2}).value()) == f64);
  CHECK(values_of<std::int64_t>(f->tensor("i64", sac::Dtype::i64, {2, 1}).value()) == i64);
  CHECK(values_of<std::uint64_t>(f->tensor("u64", sac::Dtype::u64, {}).value()) == u64);
  CHECK(values_of<std::uint8_t>(f->tensor("u8", sac::Dtype::u8, {3}).value()) == u8);
  CHECK(f->tensor("empty", sac::Dtype::f32, {0, 4}).value().empty());
  CHECK(f->shape("f32").value_or(std::vector<std::int64_t>{}) == std::vector<std::int64_t>{2, 3});
  CHECK_FALSE(f->shape("nope").has_value());
  CHECK(f->contains("u8"));
  CHECK_FALSE(f->contains("nope"));
  REQUIRE(f->metadata("tricky") != nullptr);
  CHECK(*f->metadata("tricky") == tricky);
  REQUIRE(f->metadata("tricky key \"") != nullptr);
  CHECK(*f->metadata("replaced") == "second");
  CHECK(f->metadata("absent") == nullptr);

  // Asking for another dtype or shape, or a name it lacks, is a mismatch that says what differs.
  const auto dtype = f->tensor("f32", sac::Dtype::f64, {2, 3});
  REQUIRE_FALSE(dtype.has_value());
  CHECK(dtype.error().code == sac::ErrorCode::mismatch);
  CHECK(dtype.error().detail == "tensor f32 has dtype F32, expected F64");
  const auto shape = f->tensor("f32", sac::Dtype::f32, {3, 2});
  REQUIRE_FALSE(shape.has_value());
  CHECK(shape.error().detail == "tensor f32 has shape [2, 3], expected [3, 2]");
  const auto missing = f->tensor("nope", sac::Dtype::f32, {1});
  REQUIRE_FALSE(missing.has_value());
  CHECK(missing.error().detail == "tensor nope is missing");
  fs::remove_all(dir);
}

TEST_CASE("TensorWriter refuses, as broken preconditions, what would write a file that does not read back") {
  sac::test::ThrowOnContract guard;
  const std::vector<float> six(6, 1.0f);
  sac::TensorWriter w;
  w.add("x", sac::Dtype::f32, {2, 3}, std::span<const float>(six));
  // Each wrote a file before, which the reader then refused, after it had replaced a good one.
  CHECK_THROWS_AS(w.add("short", sac::Dtype::f32, {2, 4}, std::span<const float>(six)), sac::test::ContractBroken);
  CHECK_THROWS_AS(w.add("long", sac::Dtype::f32, {5}, std::span<const float>(six)), sac::test::ContractBroken);
  CHECK_THROWS_AS(w.add("wraps", sac::Dtype::f32, {std::int64_t{1} << 62, 4}, std::span<const float>()), sac::test::ContractBroken);
  CHECK_THROWS_AS(w.add("negative", sac::Dtype::f32, {-2, -3}, std::span<const float>(six)), sac::test::ContractBroken);
  CHECK_THROWS_AS(w.add("type", sac::Dtype::f64, {3}, std::span<const float>(six)), sac::test::ContractBroken);
  CHECK_THROWS_AS(w.add("x", sac::Dtype::f32, {6}, std::span<const float>(six)), sac::test::ContractBroken);
  CHECK_THROWS_AS(w.add("__metadata__", sac::Dtype::f32, {6}, std::span<const float>(six)), sac::test::ContractBroken);
  CHECK_THROWS_AS(w.metadata(std::string(sac::TensorWriter::checksum_key), "0"), sac::test::ContractBroken);
  // What was refused left nothing behind: the file holds the one tensor.
  const fs::path dir = temp_dir();
  REQUIRE(w.write_atomic(dir / "one").has_value());
  const auto f = sac::TensorFile::read(dir / "one");
  REQUIRE(f.has_value());
  CHECK(f->contains("x"));
  for (const char* name : {"short", "long", "wraps", "negative", "type"}) CHECK_FALSE(f->contains(name));
  fs::remove_all(dir);
}

TEST_CASE("a key given twice, in the metadata or a tensor's fields, is corrupt data, as a tensor given twice is") {
  const fs::path dir = temp_dir();
  const std::vector<std::byte> data(4, std::byte{1});
  const std::string sum = checksum_of(data);
  const std::string tensor = R"("t":{"dtype":"U8","shape":[4],"data_offsets":[0,4]})";
  auto expect_corrupt = [&](const std::string& header, const std::string& what) {
    write_file(dir / "f", header, data);
    const auto f = sac::TensorFile::read(dir / "f");
    CAPTURE(header);
    REQUIRE_FALSE(f.has_value());
    CHECK(f.error().code == sac::ErrorCode::corrupt_data);
    CHECK(f.error().detail.find(what) != std::string::npos);
  };
  // The well-formed file reads: the cases below differ from it by one repeated key.
  write_file(dir / "f", "{\"__metadata__\":{" + sum + ",\"k\":\"1\"}," + tensor + "}", data);
  REQUIRE(sac::TensorFile::read(dir / "f").has_value());
  // Each read before as one of its values, the last, without a word.
  expect_corrupt("{\"__metadata__\":{" + sum + ",\"k\":\"1\",\"k\":\"2\"}," + tensor + "}", "duplicate metadata key k");
  expect_corrupt("{\"__metadata__\":{" + sum + "},\"__metadata__\":{\"k\":\"1\"}," + tensor + "}", "a second __metadata__");
  expect_corrupt("{\"__metadata__\":{" + sum + "}," + R"("t":{"dtype":"U8","shape":[4],"shape":[2,2],"data_offsets":[0,4]}})",
                 "tensor t gives shape twice");
  expect_corrupt("{\"__metadata__\":{" + sum + "}," + R"("t":{"dtype":"F32","dtype":"U8","shape":[4],"data_offsets":[0,4]}})",
                 "tensor t gives dtype twice");
  expect_corrupt("{\"__metadata__\":{" + sum + "}," + R"("t":{"dtype":"U8","shape":[4],"data_offsets":[0,4],"data_offsets":[0,4]}})",
                 "tensor t gives data_offsets twice");
  expect_corrupt("{\"__metadata__\":{" + sum + "}," + tensor + "," + tensor + "}", "duplicate tensor t");
  fs::remove_all(dir);
}

TEST_CASE("a file whose sizes, offsets, dtypes or checksum do not hold is corrupt data naming what; a dtype not taken is unsupported") {
  const fs::path dir = temp_dir();
  const std::vector<std::byte> data(8, std::byte{2});
  const std::string sum = checksum_of(data);
  auto expect_error = [&](const std::string& header, sac::ErrorCode code, const std::string& what) {
    write_file(dir / "f", header, data);
    const auto f = sac::TensorFile::read(dir / "f");
    CAPTURE(header);
    REQUIRE_FALSE(f.has_value());
    CHECK(f.error().code == code);
    CHECK(f.error().detail.find(what) != std::string::npos);
    CHECK(sac::test::printable_ascii(f.error().detail));  // whatever the file holds
  };
  const auto corrupt = sac::ErrorCode::corrupt_data;
  const std::string meta = "{\"__metadata__\":{" + sum + "}";
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[4],"data_offsets":[0,4]},"b":{"dtype":"U8","shape":[4],"data_offsets":[2,6]}})",
               corrupt, "overlapping tensors");
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[9],"data_offsets":[0,9]}})", corrupt, "a: shape larger than the file");
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[2],"data_offsets":[7,9]}})", corrupt, "a: data outside the file");
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[3],"data_offsets":[0,4]}})", corrupt, "a: byte range does not match");
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[9223372036854775808],"data_offsets":[0,4]}})", corrupt, "a: negative dimension");
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[4],"data_offsets":[99999999999999999999,4]}})", corrupt, "expected two data offsets");
  // A dtype of the format that this reader has no type for is unsupported, not corrupt; a name
  // that is no dtype of the format is corrupt.
  expect_error(meta + R"(,"a":{"dtype":"BF16","shape":[4],"data_offsets":[0,8]}})", sac::ErrorCode::unsupported,
               "a has dtype BF16, which this reader does not take");
  expect_error(meta + R"(,"a":{"dtype":"F8_E4M3","shape":[8],"data_offsets":[0,8]}})", sac::ErrorCode::unsupported,
               "a has dtype F8_E4M3");
  expect_error(meta + R"(,"a":{"dtype":"F36","shape":[4],"data_offsets":[0,8]}})", corrupt, "a has unknown dtype F36");
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[8],"data_offsets":[0,8],"extra":1}})", corrupt, "unknown tensor field extra");
  expect_error(meta + R"(,"a":{"dtype":"U8","shape":[8]}})", corrupt, "a lacks dtype, shape or data_offsets");
  expect_error(meta + "} x", corrupt, "trailing bytes after the header");
  expect_error(R"({"__metadata__":{"k":"v"}})", corrupt, "no checksum in the metadata");
  expect_error(R"({"__metadata__":{"checksum_fnv1a64":"0000000000000000"}})", corrupt, "checksum mismatch");
  expect_error(R"({"__metadata__":{"k":"\u00e9"}})", corrupt, "metadata values must be strings");  // our files are ASCII
  expect_error(R"({"__metadata__":{"k":1}})", corrupt, "metadata values must be strings");
  expect_error("[]", corrupt, "expected '{'");
  // A raw control character in a string is not JSON (escaped, it is); names the file holds are
  // quoted with printable(): an escape sequence in a name reached the terminal as it was.
  expect_error(meta + ",\"a\x1b[2J\":{\"dtype\":\"U8\",\"shape\":[8],\"data_offsets\":[0,8]}}", corrupt, "expected a name at byte");
  expect_error(meta + R"(,"a\u001b[2J":{"dtype":"U8","shape":[8],"data_offsets":[0,8],"e\u001bx":1}})", corrupt,
               "unknown tensor field e\\x1bx");
  expect_error(meta + R"(,"a\u001b[2J":{"dtype":"F\u009b32","shape":[8],"data_offsets":[0,8]}})", corrupt,
               "bad header: expected a dtype string");  // (\u beyond ASCII is refused: our files are ASCII)
  expect_error(meta + ",\"a\x9b" "2J\":{\"dtype\":\"F32\xc3\xa9\",\"shape\":[8],\"data_offsets\":[0,8]}}", corrupt,
               "tensor a\\x9b2J has unknown dtype F32\\xc3\\xa9 at byte");
  expect_error(meta + ",\"a\":{\"dtype\":\"U8\",\"shape\":[8],\"data_offsets\":[0,8]}," +
                   "\"\xff\":{\"dtype\":\"U8\",\"shape\":[8],\"data_offsets\":[0,4]}}",
               corrupt, "\\xff: byte range does not match");
  expect_error(meta + ",\"" + std::string(5000, 'k') + "\":{\"dtype\":\"U8\",\"shape\":[8]}}", corrupt,
               "tensor " + std::string(sac::printable_bytes, 'k') + "... (5000 bytes) lacks dtype, shape or data_offsets");

  // The header length itself: beyond the file, or no room for it.
  {
    std::ofstream out(dir / "long", std::ios::binary);
    const std::uint64_t n = 1000;
    out.write(reinterpret_cast<const char*>(&n), 8);
    out << "{}";
  }
  const auto long_header = sac::TensorFile::read(dir / "long");
  REQUIRE_FALSE(long_header.has_value());
  CHECK(long_header.error().detail.find("header longer than the file") != std::string::npos);
  for (std::size_t size : {0, 1, 7}) {
    {
      std::ofstream out(dir / "short", std::ios::binary | std::ios::trunc);
      out << std::string(size, '\0');
    }
    const auto f = sac::TensorFile::read(dir / "short");
    CAPTURE(size);
    REQUIRE_FALSE(f.has_value());
    CHECK(f.error().code == corrupt);
    CHECK(f.error().detail.find("no header length") != std::string::npos);
  }
  fs::remove_all(dir);
}

TEST_CASE("reading what is not a regular file, or writing where no file can be made, is an io Error") {
  const fs::path dir = temp_dir();
  for (const fs::path& p : {dir / "missing", dir, fs::path("/dev/null")}) {
    const auto f = sac::TensorFile::read(p);
    CAPTURE(p);
    REQUIRE_FALSE(f.has_value());
    CHECK(f.error().code == sac::ErrorCode::io);
  }
  sac::TensorWriter w;
  const auto r = w.write_atomic(dir / "no-such-dir" / "f");
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == sac::ErrorCode::io);
  CHECK(fs::is_empty(dir));  // no temporary file left behind
  fs::remove_all(dir);
}

}  // namespace safetensors_test
