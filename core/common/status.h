// The one status type of natmo's core (STYLE.md §8): every fallible core function
// returns Status or Result<T>; no exception crosses a module boundary. The server
// converts it to grpc::Status in exactly one place (server/grpc_status.cc).
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace natmo {

// Codes mirror the gRPC canonical codes that the service maps them to.
enum class StatusCode {
  kOk = 0,
  kInvalidArgument,    // malformed input: a file, a request field, a flag
  kNotFound,           // a file, model or joint that does not exist
  kFailedPrecondition, // valid input that does not fit (wrong skeleton, wrong rate)
  kResourceExhausted,  // a limit was hit (frames, bytes, streams)
  kDataLoss,           // corrupt or truncated model file, checksum mismatch
  kUnimplemented,      // a feature this build does not have (e.g. newer file format)
  kCancelled,          // the caller gave up
  kDeadlineExceeded,
  kInternal,           // a bug in natmo; also numerical failure (NaN in training)
  kUnavailable,        // I/O failure of the environment
};

std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "INVALID_ARGUMENT: file.bvh:12: expected 6 values, got 5"
  std::string ToString() const;
  // Returns a copy with "context: " prepended to the message (no-op when ok).
  Status WithContext(std::string_view context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status FailedPrecondition(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
inline Status ResourceExhausted(std::string m) { return {StatusCode::kResourceExhausted, std::move(m)}; }
inline Status DataLoss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status Unimplemented(std::string m) { return {StatusCode::kUnimplemented, std::move(m)}; }
inline Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
inline Status Unavailable(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
inline Status Cancelled(std::string m) { return {StatusCode::kCancelled, std::move(m)}; }

// A value or the Status that says why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : v_(std::move(status)) {  // NOLINT
    assert(!std::get<Status>(v_).ok() && "Result built from an OK status");
  }
  bool ok() const { return std::holds_alternative<T>(v_); }
  const Status& status() const {
    static const Status kOk;
    return ok() ? kOk : std::get<Status>(v_);
  }
  T& value() & { assert(ok()); return std::get<T>(v_); }
  const T& value() const& { assert(ok()); return std::get<T>(v_); }
  T&& value() && { assert(ok()); return std::get<T>(std::move(v_)); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

 private:
  std::variant<T, Status> v_;
};

}  // namespace natmo

#define NATMO_CONCAT_INNER_(a, b) a##b
#define NATMO_CONCAT_(a, b) NATMO_CONCAT_INNER_(a, b)

#define NATMO_RETURN_IF_ERROR_IMPL_(tmp, expr) \
  do {                                         \
    ::natmo::Status tmp = (expr);              \
    if (!tmp.ok()) return tmp;                 \
  } while (0)
#define NATMO_RETURN_IF_ERROR(expr) NATMO_RETURN_IF_ERROR_IMPL_(NATMO_CONCAT_(natmo_status_, __LINE__), expr)

#define NATMO_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                 \
  if (!tmp.ok()) return tmp.status();                \
  lhs = std::move(tmp).value()

// NATMO_ASSIGN_OR_RETURN(auto x, MakeX());
#define NATMO_ASSIGN_OR_RETURN(lhs, expr) \
  NATMO_ASSIGN_OR_RETURN_IMPL_(NATMO_CONCAT_(natmo_result_, __LINE__), lhs, expr)
