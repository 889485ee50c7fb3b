// The one place where exceptions become gRPC status codes.
//
// Core throws typed exceptions (core/errors.h); the server adds StatusError
// for refusals that carry their own code (NOT_FOUND, RESOURCE_EXHAUSTED,
// UNAVAILABLE, UNAUTHENTICATED). Every reactor and job catches everything
// and calls status_from_current_exception(), so nothing escapes a callback.
#pragma once

#include <stdexcept>
#include <string>

#include <grpcpp/support/status.h>

namespace isoslice::server {

/// A refusal with a specific status code, thrown inside the server.
class StatusError : public std::runtime_error {
 public:
  StatusError(grpc::StatusCode code, const std::string& what)
      : std::runtime_error(what), code_(code) {}
  grpc::StatusCode code() const { return code_; }
  grpc::Status status() const { return grpc::Status(code_, what()); }

 private:
  grpc::StatusCode code_;
};

/// The status for the exception being handled; call only inside a catch
/// block. InvalidInput -> INVALID_ARGUMENT; IoError -> INTERNAL (the server
/// reads no user files: an I/O error is its own temporary file failing);
/// Cancelled -> CANCELLED; std::bad_alloc -> RESOURCE_EXHAUSTED;
/// InternalError, other std::exception and anything else -> INTERNAL.
grpc::Status status_from_current_exception();

/// "OK", "INVALID_ARGUMENT", ...: the code's canonical name, for logs and
/// metric labels.
const char* code_name(grpc::StatusCode code);

}  // namespace isoslice::server
