// Errors as values: Error (a code and a readable detail) and Expected<T, E>, a [[nodiscard]]
// subset of C++23 std::expected so that switching later is one `using`.
module;
#include <cstdint>
#include <new>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <variant>

export module sac.core:expected;

import :contract;

export namespace sac {

/// What kind of recoverable failure an Error reports.
enum class ErrorCode : std::uint8_t {
  invalid_argument,    ///< a value given by the caller is outside its documented range
  invalid_options,     ///< an options struct failed validation (the detail names the field)
  non_finite,          ///< NaN or Inf met where a finite number is required
  io,                  ///< a file could not be opened, read, written or renamed
  corrupt_data,        ///< a file's contents are malformed, truncated or fail a checksum
  mismatch,            ///< data is well formed but does not fit (sizes, dtype, version)
  unsupported,         ///< a valid request that this build or version does not handle
  out_of_memory,       ///< memory the request needs (workspaces, a replay buffer) could not be allocated
  invalid_state,       ///< the object cannot do this now (a training step left half done by an exception)
};

/// The name of an ErrorCode, as written in messages ("invalid_options").
[[nodiscard]] constexpr std::string_view to_string(ErrorCode code) noexcept {
  switch (code) {
    case ErrorCode::invalid_argument: return "invalid_argument";
    case ErrorCode::invalid_options: return "invalid_options";
    case ErrorCode::non_finite: return "non_finite";
    case ErrorCode::io: return "io";
    case ErrorCode::corrupt_data: return "corrupt_data";
    case ErrorCode::mismatch: return "mismatch";
    case ErrorCode::unsupported: return "unsupported";
    case ErrorCode::out_of_memory: return "out_of_memory";
    case ErrorCode::invalid_state: return "invalid_state";
  }
  return "unknown";
}

/// A recoverable failure: a machine-readable code and a human-readable detail.
struct Error {
  ErrorCode code;      ///< what kind of failure
  std::string detail;  ///< what exactly went wrong, for a person

  /// "code: detail", the form printed by the command line.
  [[nodiscard]] std::string message() const {
    std::string m(to_string(code));
    m += ": ";
    m += detail;
    return m;
  }
};

/// The error half of an Expected, as std::unexpected.
template <class E>
class Unexpected {
 public:
  /// Wraps an error value.
  constexpr explicit Unexpected(E e) : error_(std::move(e)) {}
  /// The wrapped error.
  [[nodiscard]] constexpr const E& error() const& noexcept { return error_; }
  /// The wrapped error, moved out.
  [[nodiscard]] constexpr E&& error() && noexcept { return std::move(error_); }

 private:
  E error_;
};

/// Builds an Unexpected<Error> from a code and a detail: `return fail(ErrorCode::io, "...")`.
[[nodiscard]] inline Unexpected<Error> fail(ErrorCode code, std::string detail) {
  return Unexpected<Error>(Error{code, std::move(detail)});
}

/// A value of type T or an error of type E (default Error); a subset of std::expected.
template <class T, class E = Error>
class [[nodiscard]] Expected {
 public:
  using value_type = T;  ///< the success type
  using error_type = E;  ///< the failure type

  /// A success holding T{} (only when T is default-constructible).
  constexpr Expected()
    requires std::is_default_constructible_v<T>
      : v_(std::in_place_index<0>) {}
  /// A success holding `value`.
  constexpr Expected(const T& value) : v_(std::in_place_index<0>, value) {}  // NOLINT: implicit like std::expected
  /// A success holding `value`, moved in.
  constexpr Expected(T&& value) : v_(std::in_place_index<0>, std::move(value)) {}  // NOLINT
  /// A failure holding the error of `u`.
  template <class G>
  constexpr Expected(const Unexpected<G>& u) : v_(std::in_place_index<1>, u.error()) {}  // NOLINT
  /// A failure holding the error of `u`, moved in.
  template <class G>
  constexpr Expected(Unexpected<G>&& u) : v_(std::in_place_index<1>, std::move(u).error()) {}  // NOLINT

  /// True when this holds a value.
  [[nodiscard]] constexpr bool has_value() const noexcept { return v_.index() == 0; }
  /// True when this holds a value.
  constexpr explicit operator bool() const noexcept { return has_value(); }

  /// The value; a contract violation when this holds an error.
  [[nodiscard]] constexpr T& value() & { check_value(); return std::get<0>(v_); }
  /// The value; a contract violation when this holds an error.
  [[nodiscard]] constexpr const T& value() const& { check_value(); return std::get<0>(v_); }
  /// The value, moved out; a contract violation when this holds an error.
  [[nodiscard]] constexpr T&& value() && { check_value(); return std::get<0>(std::move(v_)); }
  /// The value (precondition: has_value()).
  [[nodiscard]] constexpr T& operator*() & { return value(); }
  /// The value (precondition: has_value()).
  [[nodiscard]] constexpr const T& operator*() const& { return value(); }
  /// The value, moved out (precondition: has_value()).
  [[nodiscard]] constexpr T&& operator*() && { return std::move(*this).value(); }
  /// Member access to the value (precondition: has_value()).
  [[nodiscard]] constexpr T* operator->() { return &value(); }
  /// Member access to the value (precondition: has_value()).
  [[nodiscard]] constexpr const T* operator->() const { return &value(); }
  /// The error; a contract violation when this holds a value.
  [[nodiscard]] constexpr const E& error() const& { check_error(); return std::get<1>(v_); }
  /// The error, moved out; a contract violation when this holds a value.
  [[nodiscard]] constexpr E&& error() && { check_error(); return std::get<1>(std::move(v_)); }
  /// The value, or `fallback` when this holds an error.
  template <class U>
  [[nodiscard]] constexpr T value_or(U&& fallback) const& {
    return has_value() ? std::get<0>(v_) : static_cast<T>(std::forward<U>(fallback));
  }

 private:
  constexpr void check_value() const { expects(has_value(), "Expected::value() called on an error"); }
  constexpr void check_error() const { expects(!has_value(), "Expected::error() called on a value"); }
  std::variant<T, E> v_;
};

/// Success-or-error without a value, as std::expected<void, E>.
template <class E>
class [[nodiscard]] Expected<void, E> {
 public:
  using value_type = void;  ///< the success type
  using error_type = E;     ///< the failure type

  /// A success.
  constexpr Expected() = default;
  /// A failure holding the error of `u`.
  template <class G>
  constexpr Expected(const Unexpected<G>& u) : error_(u.error()), ok_(false) {}  // NOLINT
  /// A failure holding the error of `u`, moved in.
  template <class G>
  constexpr Expected(Unexpected<G>&& u) : error_(std::move(u).error()), ok_(false) {}  // NOLINT

  /// True on success.
  [[nodiscard]] constexpr bool has_value() const noexcept { return ok_; }
  /// True on success.
  constexpr explicit operator bool() const noexcept { return ok_; }
  /// Nothing; a contract violation on failure.
  constexpr void value() const { expects(ok_, "Expected<void>::value() called on an error"); }
  /// The error; a contract violation on success.
  [[nodiscard]] constexpr const E& error() const& {
    expects(!ok_, "Expected<void>::error() called on a value");
    return error_;
  }

 private:
  E error_{};
  bool ok_ = true;
};

/// Shorthand for the success of an Expected<void>.
[[nodiscard]] constexpr Expected<void> ok() noexcept { return {}; }

/// make()'s value, or an out_of_memory Error saying that `what` could not be allocated when make()
/// throws std::bad_alloc: where an allocation the caller sized (workspaces, a replay buffer)
/// becomes an error value instead of ending the process.
template <class F>
[[nodiscard]] Expected<std::invoke_result_t<F&>> catching_bad_alloc(const std::string& what, F&& make) {
  try {
    return make();
  } catch (const std::bad_alloc&) {
    return fail(ErrorCode::out_of_memory, what + " could not be allocated");
  }
}

}  // namespace sac
