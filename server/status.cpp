#include "server/status.h"

#include <exception>
#include <new>

#include "core/errors.h"

namespace isoslice::server {

grpc::Status status_from_current_exception() {
  try {
    throw;
  } catch (const StatusError& e) {
    return e.status();
  } catch (const InvalidInput& e) {
    return {grpc::StatusCode::INVALID_ARGUMENT, e.what()};
  } catch (const LimitExceeded& e) {
    // The core's caps are set from server flags of the same name; an
    // unnamed cap is the core's own.
    if (e.cap().empty()) return {grpc::StatusCode::RESOURCE_EXHAUSTED, e.what()};
    const std::string flag = e.cap() == "max_points" ? "--max_output_points" : "--" + e.cap();
    return {grpc::StatusCode::RESOURCE_EXHAUSTED, std::string(e.what()) + " (this server's " + flag + ")"};
  } catch (const Cancelled& e) {
    return {grpc::StatusCode::CANCELLED, e.what()};
  } catch (const IoError& e) {
    return {grpc::StatusCode::INTERNAL, std::string("server I/O error: ") + e.what()};
  } catch (const std::bad_alloc&) {
    return {grpc::StatusCode::RESOURCE_EXHAUSTED, "out of memory on the server"};
  } catch (const InternalError& e) {
    return {grpc::StatusCode::INTERNAL, std::string("internal error: ") + e.what()};
  } catch (const std::exception& e) {
    return {grpc::StatusCode::INTERNAL, std::string("internal error: ") + e.what()};
  } catch (...) {
    return {grpc::StatusCode::INTERNAL, "internal error: unknown exception"};
  }
}

const char* code_name(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK: return "OK";
    case grpc::StatusCode::CANCELLED: return "CANCELLED";
    case grpc::StatusCode::UNKNOWN: return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND: return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS: return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED: return "PERMISSION_DENIED";
    case grpc::StatusCode::UNAUTHENTICATED: return "UNAUTHENTICATED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION: return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED: return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE: return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED: return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL: return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE: return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS: return "DATA_LOSS";
    default: return "UNKNOWN";
  }
}

}  // namespace isoslice::server
