// Typed errors thrown by the core library. The server maps them to gRPC
// status codes in exactly one place; the CLI maps them to exit code 2.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>

namespace isoslice {

/// Input that cannot be processed: a malformed mesh, an index out of range,
/// NaN coordinates, a bad expression, a wrong data count. The message says
/// what and where, e.g. "face 1203 references vertex 99999 of 5000".
class InvalidInput : public std::runtime_error {
 public:
  explicit InvalidInput(const std::string& what) : std::runtime_error(what) {}
};

/// A file that cannot be opened, read or written.
class IoError : public std::runtime_error {
 public:
  explicit IoError(const std::string& what) : std::runtime_error(what) {}
};

/// The caller asked the computation to stop (cancellation or deadline).
class Cancelled : public std::runtime_error {
 public:
  explicit Cancelled(const std::string& what = "cancelled") : std::runtime_error(what) {}
};

/// A request needs more than a configured cap allows (a service's limit on
/// the work of one job, say); `cap` names it (empty: a fixed cap of the core's).
class LimitExceeded : public std::runtime_error {
 public:
  LimitExceeded(const std::string& what, std::string cap) : std::runtime_error(what), cap_(std::move(cap)) {}
  const std::string& cap() const { return cap_; }

 private:
  std::string cap_;
};

/// An internal invariant failed: a bug in isoslice, never the caller's fault.
class InternalError : public std::logic_error {
 public:
  explicit InternalError(const std::string& what) : std::logic_error(what) {}
};

}  // namespace isoslice

/// Checks an internal invariant. Stays on in every build type: the checks are
/// cheap and a silent wrong answer is worse than an error.
#define ISOSLICE_ASSERT(cond, msg)                                                        \
  do {                                                                                    \
    if (!(cond))                                                                          \
      throw ::isoslice::InternalError(std::string(__FILE__) + ":" + std::to_string(__LINE__) + \
                                      ": " #cond ": " + (msg));                           \
  } while (0)
