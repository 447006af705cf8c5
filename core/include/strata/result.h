/// @file result.h
/// @brief Result<T>: a value or a typed Error, for expected failures (bad input, I/O).
///
/// Libraries return Result for failures a caller must handle and throw only for
/// broken invariants. The HTTP edge and the CLI map ErrorCode to a status.
#pragma once

#include <cassert>
#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace strata {

/// What kind of failure; stable, mapped to HTTP statuses and exit codes at the edges.
enum class ErrorCode {
  kInvalidArgument,  ///< the caller's input is malformed (usage, parameters)
  kCorrupt,          ///< data failed an integrity check (CRC, parse)
  kTruncated,        ///< data ends early
  kUnsupported,      ///< valid but of a version or kind we do not handle
  kNotFound,
  kIo,  ///< the operating system refused (open, read, write, disk full)
  kConflict,
  kInternal,
};

/// Short lowercase name of an ErrorCode ("corrupt", "io", ...).
inline const char* ToString(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
      return "invalid argument";
    case ErrorCode::kCorrupt:
      return "corrupt";
    case ErrorCode::kTruncated:
      return "truncated";
    case ErrorCode::kUnsupported:
      return "unsupported";
    case ErrorCode::kNotFound:
      return "not found";
    case ErrorCode::kIo:
      return "i/o error";
    case ErrorCode::kConflict:
      return "conflict";
    case ErrorCode::kInternal:
      return "internal error";
  }
  return "error";
}

/// A failure: its kind and a one-line message that names what and where.
struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;
};

/// A value of type T or an Error.
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}      // NOLINT(google-explicit-constructor)
  Result(Error error) : v_(std::move(error)) {}  // NOLINT(google-explicit-constructor)

  bool ok() const { return v_.index() == 0; }
  explicit operator bool() const { return ok(); }

  /// @throw std::logic_error if this holds an error (a broken invariant of the caller).
  T& value() & { return Checked(); }
  const T& value() const& { return const_cast<Result*>(this)->Checked(); }
  T&& value() && { return std::move(Checked()); }
  T* operator->() { return &Checked(); }
  const T* operator->() const { return &const_cast<Result*>(this)->Checked(); }
  T& operator*() & { return Checked(); }
  const T& operator*() const& { return const_cast<Result*>(this)->Checked(); }

  const Error& error() const {
    assert(!ok());
    return std::get<1>(v_);
  }

 private:
  T& Checked() {
    if (!ok()) throw std::logic_error("Result::value() on error: " + std::get<1>(v_).message);
    return std::get<0>(v_);
  }
  std::variant<T, Error> v_;
};

/// Result of an operation with no value.
template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Error error) : error_(std::move(error)), ok_(false) {}  // NOLINT

  bool ok() const { return ok_; }
  explicit operator bool() const { return ok_; }
  const Error& error() const {
    assert(!ok_);
    return error_;
  }

 private:
  Error error_;
  bool ok_ = true;
};

/// An Error of the given kind.
inline Error MakeError(ErrorCode code, std::string message) {
  return Error{code, std::move(message)};
}

}  // namespace strata
