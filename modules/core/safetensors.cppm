// The safetensors file layout (8-byte little-endian header length, a JSON header naming each
// tensor's dtype, shape and byte offsets, then the raw little-endian data), so files open in
// NumPy and PyTorch. Writes are atomic (a temporary file, fsync, rename); reads check everything
// (sizes, offsets, JSON, a checksum of the data) and report a clear Error.
module;
#include <algorithm>
#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

export module sac.core:safetensors;

import :expected;
import :contract;
import :printable;
import :atomic_file;

static_assert(std::endian::native == std::endian::little, "safetensors data is little-endian; this build assumes a little-endian host");

export namespace sac {

/// Element types the checkpoints use, with their safetensors names.
enum class Dtype : std::uint8_t { f32, f64, i64, u64, u8 };

/// The safetensors name of a dtype ("F32", ...).
[[nodiscard]] constexpr std::string_view dtype_name(Dtype d) noexcept {
  switch (d) {
    case Dtype::f32: return "F32";
    case Dtype::f64: return "F64";
    case Dtype::i64: return "I64";
    case Dtype::u64: return "U64";
    case Dtype::u8: return "U8";
  }
  return "?";
}
/// Bytes per element of a dtype.
[[nodiscard]] constexpr std::size_t dtype_size(Dtype d) noexcept {
  switch (d) {
    case Dtype::f32: return 4;
    case Dtype::f64: case Dtype::i64: case Dtype::u64: return 8;
    case Dtype::u8: return 1;
  }
  return 0;
}

/// FNV-1a (64-bit) of a byte range: the data checksum stored in the metadata.
[[nodiscard]] inline std::uint64_t fnv1a(std::span<const std::byte> bytes, std::uint64_t h = 0xCBF29CE484222325ULL) noexcept {
  for (std::byte b : bytes) {
    h ^= static_cast<std::uint8_t>(b);
    h *= 0x100000001B3ULL;
  }
  return h;
}

/// Collects named tensors and metadata, then writes one safetensors file atomically.
class TensorWriter {
 public:
  /// Adds a tensor of `values` (copied) with the given shape; preconditions: T's size is the
  /// dtype's, and those of add_bytes.
  template <class T>
  void add(std::string name, Dtype dtype, std::vector<std::int64_t> shape, std::span<const T> values) {
    expects(sizeof(T) == dtype_size(dtype), "TensorWriter::add: the values' type must have the dtype's size");
    const auto* bytes = reinterpret_cast<const std::byte*>(values.data());
    add_bytes(std::move(name), dtype, std::move(shape), std::span<const std::byte>(bytes, values.size_bytes()));
  }
  /// Adds a tensor from raw bytes; preconditions: the name is new and not "__metadata__", and the
  /// bytes are the shape's element count times the dtype's size (the file would not read back, and
  /// write_atomic would have replaced a good file with it).
  void add_bytes(std::string name, Dtype dtype, std::vector<std::int64_t> shape, std::span<const std::byte> bytes) {
    expects(name != "__metadata__", "TensorWriter::add: \"__metadata__\" is safetensors' metadata, not a tensor name");
    expects(std::none_of(tensors_.begin(), tensors_.end(), [&](const Entry& t) { return t.name == name; }),
            "TensorWriter::add: a tensor of this name was added already");
    std::size_t count = dtype_size(dtype);
    for (std::int64_t d : shape) {
      expects(d >= 0, "TensorWriter::add: a dimension is negative");
      expects(d == 0 || count <= bytes.size() / std::size_t(d), "TensorWriter::add: the shape holds more bytes than given");
      count *= std::size_t(d);
    }
    expects(count == bytes.size(), "TensorWriter::add: the bytes must be the shape's element count times the dtype's size");
    const std::size_t begin = data_.size();
    data_.insert(data_.end(), bytes.begin(), bytes.end());
    tensors_.push_back({std::move(name), dtype, std::move(shape), begin, data_.size()});
  }
  /// The metadata key of the data's checksum, which write_atomic sets.
  static constexpr std::string_view checksum_key = "checksum_fnv1a64";
  /// Sets a metadata entry (a string, as safetensors requires), replacing one of the same key;
  /// precondition: the key is not checksum_key.
  void metadata(std::string key, std::string value) {
    expects(key != checksum_key, "TensorWriter::metadata: checksum_fnv1a64 is the data's checksum, written by write_atomic");
    metadata_[std::move(key)] = std::move(value);
  }
  /// Whether a metadata entry of this key has been set.
  [[nodiscard]] bool has_metadata(const std::string& key) const { return metadata_.count(key) != 0; }

  /// Writes `path` atomically (write_file_atomically: a temporary file beside it, fsync, then
  /// renamed over the old file), so a crash mid-save leaves the previous file intact.
  [[nodiscard]] Expected<void> write_atomic(const std::filesystem::path& path) const {
    std::string header = "{\"__metadata__\":{";
    bool first = true;
    std::map<std::string, std::string> meta = metadata_;
    meta[std::string(checksum_key)] = hex(fnv1a(data_));
    for (const auto& [k, v] : meta) {
      header += first ? "" : ",";
      first = false;
      header += quote(k) + ":" + quote(v);
    }
    header += "}";
    for (const Entry& t : tensors_) {
      header += "," + quote(t.name) + ":{\"dtype\":\"" + std::string(dtype_name(t.dtype)) + "\",\"shape\":[";
      for (std::size_t i = 0; i < t.shape.size(); ++i) header += (i ? "," : "") + std::to_string(t.shape[i]);
      header += "],\"data_offsets\":[" + std::to_string(t.begin) + "," + std::to_string(t.end) + "]}";
    }
    header += "}";
    while (header.size() % 8 != 0) header += ' ';  // safetensors pads the header with spaces
    const std::uint64_t n = header.size();

    const std::string_view length(reinterpret_cast<const char*>(&n), sizeof n);  // little-endian, asserted above
    const std::string_view data(reinterpret_cast<const char*>(data_.data()), data_.size());
    return write_file_atomically(path, {length, header, data});
  }

 private:
  struct Entry {
    std::string name;
    Dtype dtype;
    std::vector<std::int64_t> shape;
    std::size_t begin, end;
  };
  static std::string quote(const std::string& s) {
    std::string q = "\"";
    for (char c : s) {
      if (c == '"' || c == '\\') {
        q += '\\';
        q += c;
      } else if (static_cast<unsigned char>(c) < 0x20) {
        static constexpr char digits[] = "0123456789abcdef";
        q += "\\u00";
        q += digits[(c >> 4) & 0xF];
        q += digits[c & 0xF];
      } else {
        q += c;
      }
    }
    return q + "\"";
  }
  static std::string hex(std::uint64_t v) {
    static constexpr char digits[] = "0123456789abcdef";
    std::string s(16, '0');
    for (int i = 15; i >= 0; --i, v >>= 4) s[std::size_t(i)] = digits[v & 0xF];
    return s;
  }
  std::vector<Entry> tensors_;
  std::map<std::string, std::string> metadata_;
  std::vector<std::byte> data_;
};

/// A safetensors file read and checked: its metadata and tensors (by name).
class TensorFile {
 public:
  /// Reads and checks `path`, which must be a regular file: header size, JSON, dtypes, shapes against
  /// byte ranges, ranges inside the data and not overlapping, and the data checksum. Any failure is an Error:
  /// io, unsupported for a tensor of a safetensors dtype this reader has no type for (BF16, F16, ...),
  /// corrupt_data for everything else.
  [[nodiscard]] static Expected<TensorFile> read(const std::filesystem::path& path) {
    // Only a regular file: a directory made the read throw out of the stream, and a device or a
    // pipe (/dev/zero) could be read without end.
    std::error_code ec;
    const std::filesystem::file_status status = std::filesystem::status(path, ec);
    if (!std::filesystem::exists(status)) {
      return fail(ErrorCode::io, "cannot open " + path.string() + ": " + (ec ? ec.message() : std::string("no such file")));
    }
    if (!std::filesystem::is_regular_file(status)) {
      return fail(ErrorCode::io, "cannot open " + path.string() + ": " +
                                     (std::filesystem::is_directory(status) ? "a directory" : "not a regular file"));
    }
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    std::ifstream in(path, std::ios::binary);
    if (ec || !in) return fail(ErrorCode::io, "cannot open " + path.string());
    Expected<std::vector<char>> read_buffer = catching_bad_alloc(
        "a buffer of " + std::to_string(size) + " bytes for " + path.string(), [&] { return std::vector<char>(std::size_t(size)); });
    if (!read_buffer) return Unexpected<Error>(read_buffer.error());
    std::vector<char>& file = *read_buffer;
    in.read(file.data(), std::streamsize(file.size()));
    if (std::size_t(in.gcount()) != file.size()) return fail(ErrorCode::io, "cannot read " + path.string());
    const std::string where = path.string() + ": ";
    if (file.size() < 8) return fail(ErrorCode::corrupt_data, where + "truncated (no header length)");
    std::uint64_t n = 0;
    std::memcpy(&n, file.data(), 8);
    if (n > file.size() - 8) return fail(ErrorCode::corrupt_data, where + "truncated (header longer than the file)");
    TensorFile t;
    const std::string_view header(file.data() + 8, std::size_t(n));
    if (Expected<void> parsed = t.parse(header); !parsed) {
      // A well-formed header this reader cannot take (a dtype it has no type for) is unsupported;
      // anything else wrong in it is corrupt_data.
      if (parsed.error().code == ErrorCode::unsupported) return fail(ErrorCode::unsupported, where + parsed.error().detail);
      return fail(ErrorCode::corrupt_data, where + "bad header: " + parsed.error().detail);
    }
    t.data_.assign(reinterpret_cast<const std::byte*>(file.data()) + 8 + n,
                   reinterpret_cast<const std::byte*>(file.data()) + file.size());
    std::vector<std::pair<std::size_t, std::size_t>> ranges;
    for (const auto& [name, info] : t.tensors_) {
      // The element count in bytes, which must not wrap: every count of a file that reads back is
      // at most its size, so a larger product is corrupt data rather than a number to wrap.
      std::size_t bytes = dtype_size(info.dtype);
      for (std::int64_t d : info.shape) {
        if (d < 0) return fail(ErrorCode::corrupt_data, where + printable(name) + ": negative dimension");
        if (d != 0 && bytes > t.data_.size() / std::size_t(d)) {
          return fail(ErrorCode::corrupt_data, where + printable(name) + ": shape larger than the file (truncated?)");
        }
        bytes *= std::size_t(d);
      }
      if (info.end < info.begin || info.end > t.data_.size()) {
        return fail(ErrorCode::corrupt_data, where + printable(name) + ": data outside the file (truncated?)");
      }
      if (info.end - info.begin != bytes) {
        return fail(ErrorCode::corrupt_data, where + printable(name) + ": byte range does not match dtype and shape");
      }
      ranges.emplace_back(info.begin, info.end);
    }
    std::sort(ranges.begin(), ranges.end());
    for (std::size_t i = 1; i < ranges.size(); ++i) {
      if (ranges[i].first < ranges[i - 1].second) return fail(ErrorCode::corrupt_data, where + "overlapping tensors");
    }
    const std::string* sum = t.metadata("checksum_fnv1a64");
    if (sum == nullptr) return fail(ErrorCode::corrupt_data, where + "no checksum in the metadata");
    if (*sum != hex(fnv1a(t.data_))) return fail(ErrorCode::corrupt_data, where + "checksum mismatch (corrupt data)");
    return t;
  }

  /// A metadata value, or null when absent.
  [[nodiscard]] const std::string* metadata(const std::string& key) const {
    auto it = metadata_.find(key);
    return it == metadata_.end() ? nullptr : &it->second;
  }
  /// Whether a tensor of this name exists.
  [[nodiscard]] bool contains(const std::string& name) const { return tensors_.count(name) != 0; }
  /// The bytes of tensor `name`, checked to have `dtype` and `shape`; otherwise an Error naming what differs.
  [[nodiscard]] Expected<std::span<const std::byte>> tensor(const std::string& name, Dtype dtype,
                                                            const std::vector<std::int64_t>& shape) const {
    auto it = tensors_.find(name);
    if (it == tensors_.end()) return fail(ErrorCode::mismatch, "tensor " + name + " is missing");
    if (it->second.dtype != dtype) {
      return fail(ErrorCode::mismatch, "tensor " + name + " has dtype " + std::string(dtype_name(it->second.dtype)) +
                                           ", expected " + std::string(dtype_name(dtype)));
    }
    if (it->second.shape != shape) {
      return fail(ErrorCode::mismatch, "tensor " + name + " has shape " + shape_text(it->second.shape) + ", expected " +
                                           shape_text(shape));
    }
    return std::span<const std::byte>(data_.data() + it->second.begin, it->second.end - it->second.begin);
  }
  /// The shape of tensor `name`, if present.
  [[nodiscard]] std::optional<std::vector<std::int64_t>> shape(const std::string& name) const {
    auto it = tensors_.find(name);
    if (it == tensors_.end()) return std::nullopt;
    return it->second.shape;
  }

 private:
  struct Info {
    Dtype dtype = Dtype::u8;
    std::vector<std::int64_t> shape;
    std::size_t begin = 0, end = 0;
  };
  static std::string shape_text(const std::vector<std::int64_t>& s) {
    std::string t = "[";
    for (std::size_t i = 0; i < s.size(); ++i) t += (i ? ", " : "") + std::to_string(s[i]);
    return t + "]";
  }
  static std::string hex(std::uint64_t v) {
    static constexpr char digits[] = "0123456789abcdef";
    std::string s(16, '0');
    for (int i = 15; i >= 0; --i, v >>= 4) s[std::size_t(i)] = digits[v & 0xF];
    return s;
  }

  // A small JSON reader for the header: objects, strings, arrays of non-negative integers.
  struct Parser {
    std::string_view s;
    std::size_t i = 0;
    void ws() {
      while (i < s.size() && (s[i] == ' ' || s[i] == '\n' || s[i] == '\r' || s[i] == '\t')) ++i;
    }
    bool eat(char c) {
      ws();
      if (i < s.size() && s[i] == c) {
        ++i;
        return true;
      }
      return false;
    }
    std::optional<std::string> string() {
      if (!eat('"')) return std::nullopt;
      std::string out;
      while (i < s.size() && s[i] != '"') {
        char c = s[i++];
        if (c == '\\') {
          if (i >= s.size()) return std::nullopt;
          const char e = s[i++];
          switch (e) {
            case '"': case '\\': case '/': out += e; break;
            case 'n': out += '\n'; break;
            case 't': out += '\t'; break;
            case 'r': out += '\r'; break;
            case 'b': out += '\b'; break;
            case 'f': out += '\f'; break;
            case 'u': {
              if (i + 4 > s.size()) return std::nullopt;
              unsigned v = 0;
              for (int k = 0; k < 4; ++k) {
                const char h = s[i++];
                const int digit = h >= '0' && h <= '9' ? h - '0' : (h >= 'a' && h <= 'f' ? h - 'a' + 10 : (h >= 'A' && h <= 'F' ? h - 'A' + 10 : -1));
                if (digit < 0) return std::nullopt;  // a bad last digit once passed, read as 99
                v = v * 16 + unsigned(digit);
              }
              if (v >= 0x80) return std::nullopt;  // our files write ASCII only
              out += char(v);
              break;
            }
            default: return std::nullopt;
          }
        } else if (static_cast<unsigned char>(c) < 0x20) {
          return std::nullopt;  // JSON strings hold control characters only escaped (\n, \u001b)
        } else {
          out += c;
        }
      }
      if (i >= s.size()) return std::nullopt;
      ++i;
      return out;
    }
    std::optional<std::uint64_t> integer() {
      ws();
      const std::size_t start = i;
      std::uint64_t v = 0;
      while (i < s.size() && s[i] >= '0' && s[i] <= '9') {
        if (v > (UINT64_MAX - 9) / 10) return std::nullopt;
        v = v * 10 + std::uint64_t(s[i++] - '0');
      }
      if (i == start) return std::nullopt;
      return v;
    }
    std::optional<std::vector<std::uint64_t>> int_array() {
      if (!eat('[')) return std::nullopt;
      std::vector<std::uint64_t> v;
      if (eat(']')) return v;
      do {
        auto x = integer();
        if (!x) return std::nullopt;
        v.push_back(*x);
      } while (eat(','));
      if (!eat(']')) return std::nullopt;
      return v;
    }
  };

  Expected<void> parse(std::string_view header) {
    Parser p{header};
    auto bad = [&](const std::string& what) { return fail(ErrorCode::corrupt_data, what + " at byte " + std::to_string(p.i)); };
    if (!p.eat('{')) return bad("expected '{'");
    if (p.eat('}')) return ok();
    bool seen_metadata = false;
    do {
      auto key = p.string();
      if (!key) return bad("expected a name");
      if (!p.eat(':') || !p.eat('{')) return bad("expected ': {'");
      // A key given twice (a metadata key, the metadata, a tensor's field) is refused, as a tensor
      // given twice is: which of the two a reader takes is not defined by JSON.
      if (*key == "__metadata__") {
        if (seen_metadata) return bad("a second __metadata__");
        seen_metadata = true;
        if (!p.eat('}')) {
          do {
            auto k = p.string();
            if (!k || !p.eat(':')) return bad("expected a metadata key");
            auto v = p.string();
            if (!v) return bad("metadata values must be strings");
            if (!metadata_.emplace(*k, *v).second) return bad("duplicate metadata key " + printable(*k));
          } while (p.eat(','));
          if (!p.eat('}')) return bad("expected '}'");
        }
        continue;
      }
      Info info;
      bool has_dtype = false, has_shape = false, has_offsets = false;
      do {
        auto field = p.string();
        if (!field || !p.eat(':')) return bad("expected a tensor field");
        if ((*field == "dtype" && has_dtype) || (*field == "shape" && has_shape) || (*field == "data_offsets" && has_offsets)) {
          return bad("tensor " + printable(*key) + " gives " + *field + " twice");
        }
        if (*field == "dtype") {
          auto d = p.string();
          if (!d) return bad("expected a dtype string");
          bool known = false;
          for (Dtype t : {Dtype::f32, Dtype::f64, Dtype::i64, Dtype::u64, Dtype::u8}) {
            if (*d == dtype_name(t)) {
              info.dtype = t;
              known = true;
            }
          }
          if (!known) {
            // One of the format's other dtypes is a valid file this reader has no type for;
            // any other name is not safetensors.
            constexpr std::array<std::string_view, 10> others = {"BOOL", "I8", "U16", "I16", "F16", "BF16",
                                                                 "U32", "I32", "F8_E4M3", "F8_E5M2"};
            if (std::find(others.begin(), others.end(), *d) != others.end()) {
              return fail(ErrorCode::unsupported, "tensor " + printable(*key) + " has dtype " + *d + ", which this reader does not take");
            }
            return bad("tensor " + printable(*key) + " has unknown dtype " + printable(*d));
          }
          has_dtype = true;
        } else if (*field == "shape") {
          auto a = p.int_array();
          if (!a) return bad("expected a shape array");
          for (std::uint64_t d : *a) info.shape.push_back(std::int64_t(d));
          has_shape = true;
        } else if (*field == "data_offsets") {
          auto a = p.int_array();
          if (!a || a->size() != 2) return bad("expected two data offsets");
          info.begin = std::size_t((*a)[0]);
          info.end = std::size_t((*a)[1]);
          has_offsets = true;
        } else {
          return bad("unknown tensor field " + printable(*field));
        }
      } while (p.eat(','));
      if (!p.eat('}')) return bad("expected '}'");
      if (!has_dtype || !has_shape || !has_offsets) return bad("tensor " + printable(*key) + " lacks dtype, shape or data_offsets");
      if (!tensors_.emplace(*key, std::move(info)).second) return bad("duplicate tensor " + printable(*key));
    } while (p.eat(','));
    if (!p.eat('}')) return bad("expected '}' at the end");
    p.ws();
    if (p.i != header.size()) return bad("trailing bytes after the header");
    return ok();
  }

  std::map<std::string, Info> tensors_;
  std::map<std::string, std::string> metadata_;
  std::vector<std::byte> data_;
};

}  // namespace sac
