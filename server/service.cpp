#include "server/service.h"

#include <malloc.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <random>

#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/parallel.h"
#include "proto/wire.h"
#include "server/job.h"
#include "server/status.h"

namespace isoslice::server {

namespace {

using Clock = std::chrono::steady_clock;

// Output messages queued ahead of the writer; the job thread waits beyond.
constexpr size_t kMaxQueued = 4;

// A log value in quotes, with quotes, backslashes and control characters escaped.
std::string quoted(std::string_view s, size_t max = 200) {
  std::string out = "\"";
  for (size_t i = 0; i < s.size() && i < max; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20 || c == 0x7f) {
      out += ' ';
    } else {
      out += static_cast<char>(c);
    }
  }
  if (s.size() > max) out += "...";
  return out + "\"";
}

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Compares without an early exit, so the time does not tell how much matched.
bool equal_constant_time(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

class RunReactor;

// What the reactor and the job thread share: the output queue with its one
// outstanding write, the cancel flag, and the job's figures for the log
// line, written when the last of them lets go.
class RunState final : public JobSink, public WatchedInput {
 public:
  RunState(IsosliceService& svc, RunReactor* reactor, std::string request_id, std::string peer)
      : svc_(svc), reactor_(reactor), request_id_(std::move(request_id)), peer_(std::move(peer)) {}
  ~RunState() override;

  void progress(const char* phase, uint64_t done, uint64_t total) override;
  void send(v1::JobOutput&& out) override;

  /// Ends the call with `s` once the pending writes are out (right away, with
  /// the queue dropped, for an error). The first call wins.
  void finish(grpc::Status s);
  void on_write_done(bool ok);
  void on_cancel(bool deadline);
  void end_idle(grpc::Status s) override { finish(std::move(s)); }
  bool finish_requested() {
    std::lock_guard<std::mutex> lock(mutex_);
    return finish_requested_;
  }

  /// Holds the input's ticket (from the header on).
  void set_ticket(Admission::Ticket t) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!finish_requested_) ticket = std::move(t);
  }
  /// The input has `bytes` in memory so far: held against the budget.
  void hold_input(Admission& admission, size_t bytes) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!finish_requested_) admission.hold(ticket, bytes);
  }
  /// The input is complete: takes a compute slot and the announced bytes,
  /// and from now on a driver owns the job: it releases the ticket, not
  /// finish(). False if the call already ended; throws StatusError if no
  /// slot is free.
  bool hand_to_driver(Admission& admission, size_t announced) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (finish_requested_) return false;
    admission.hold(ticket, announced);
    admission.start_job(ticket);
    driver_ = true;
    return true;
  }
  /// Frees the admission share before the final status goes out, so a client
  /// that sends its next job on seeing the status finds the slot free.
  void release_ticket() {
    std::lock_guard<std::mutex> lock(mutex_);
    ticket.release();
  }
  /// Counts the call against its peer until the status goes out (pump).
  void set_peer_ticket(Admission::PeerTicket t) {
    std::lock_guard<std::mutex> lock(mutex_);
    peer_ticket_ = std::move(t);
  }

  const std::string& request_id() const { return request_id_; }
  std::atomic<bool> cancel{false};
  std::atomic<uint64_t> bytes_in{0};
  JobFigures figures;             // written by the job thread
  Admission::Ticket ticket;       // released with the state
  std::string mesh_name;
  size_t isovalues = 0;

 private:
  void pump(std::unique_lock<std::mutex>& lock);
  IsosliceService& svc_;
  std::mutex mutex_;
  std::condition_variable space_cv_;
  std::deque<v1::JobOutput> queue_;
  v1::JobOutput current_;  // the message being written
  RunReactor* reactor_;    // null once Finish has been called
  Admission::PeerTicket peer_ticket_;  // one of the peer's calls, until Finish
  bool writing_ = false, finish_requested_ = false, deadline_ = false, driver_ = false;
  grpc::Status status_;
  uint64_t bytes_out_ = 0;
  const Clock::time_point start_ = Clock::now();
  const std::string request_id_, peer_;
};

class RunReactor final : public grpc::ServerBidiReactor<v1::JobInput, v1::JobOutput> {
 public:
  RunReactor(IsosliceService& svc, grpc::CallbackServerContext* ctx) : svc_(svc), ctx_(ctx) {
    svc.live_call_count().fetch_add(1);
    std::string id = request_id(ctx);
    ctx->AddInitialMetadata("x-request-id", id);
    state_ = std::make_shared<RunState>(svc, this, std::move(id), ctx->peer());
    if (!svc.authorized(ctx)) {
      state_->finish(unauthenticated());
    } else if (svc.admission().draining()) {
      state_->finish({grpc::StatusCode::UNAVAILABLE, "the server is shutting down; retry on another replica"});
    } else {
      try {
        state_->set_peer_ticket(svc.admission().admit_call(ctx->peer()));
      } catch (...) {
        state_->finish(status_from_current_exception());
        return;
      }
      svc.watchdog().watch(state_);
      StartRead(&in_);
    }
  }

  void OnReadDone(bool ok) override {
    if (!ok) return input_ended();
    state_->touch();
    const size_t size = in_.ByteSizeLong();
    state_->bytes_in += size;
    svc_.metrics().add_bytes_in(size);
    if (state_->finish_requested()) return;  // ended meanwhile (idle timeout, cancel): read no more
    try {
      handle(in_);
      if (req_) state_->hold_input(svc_.admission(), input_bytes());
    } catch (...) {
      state_->close_input();
      return state_->finish(status_from_current_exception());
    }
    ++messages_;
    if (!state_->finish_requested()) StartRead(&in_);
  }

  void OnWriteDone(bool ok) override { state_->on_write_done(ok); }

  void OnCancel() override {
    state_->close_input();
    // A client's own deadline resets the stream at about the moment the
    // server's copy (which starts a transit later) expires: count that as
    // the deadline too.
    state_->on_cancel(ctx_->deadline() <= std::chrono::system_clock::now() + std::chrono::milliseconds(250));
  }

  void OnDone() override {
    IsosliceService& svc = svc_;
    delete this;  // the state (and its log line) may outlive this, with the driver
    svc.live_call_count().fetch_sub(1);
  }

 private:
  void handle(const v1::JobInput& in) {
    const std::string where = "message " + std::to_string(messages_);
    switch (in.kind_case()) {
      case v1::JobInput::kHeader:
        if (req_) throw InvalidInput(where + ": a second job header (send the header once, first)");
        return on_header(in.header());
      case v1::JobInput::kMesh:
        if (!req_) throw InvalidInput(where + ": the first message must be the job header, got a mesh chunk");
        if (!req_->mesh)
          throw InvalidInput(where + ": a mesh chunk, but the header names cached mesh_id " +
                             req_->header.mesh_id() + " (send either mesh_id or mesh chunks, not both)");
        check_coordinates(in.mesh(), where + " (mesh)");
        return req_->mesh->add(in.mesh());
      case v1::JobInput::kData:
        if (!req_) throw InvalidInput(where + ": the first message must be the job header, got a data chunk");
        if (req_->mesh && !req_->mesh->complete())
          throw InvalidInput(where + ": a data chunk before the mesh is complete (send every mesh chunk first)");
        check_coordinates(in.data(), where + " (data)");
        return req_->data->add(in.data());
      default:
        throw InvalidInput(where + ": empty JobInput (set header, mesh or data)");
    }
  }

  void on_header(const v1::JobHeader& h) {
    auto req = std::make_unique<JobRequest>();
    req->header = h;
    req->request_id = state_->request_id();
    req->max_output_points = svc_.options().limits.max_output_points;
    uint64_t nv = 0, nf = 0;
    size_t cached_bytes = 0;
    if (!h.mesh_id().empty()) {
      req->cached_mesh = svc_.cache().find(h.mesh_id());
      if (!req->cached_mesh)
        throw StatusError(grpc::StatusCode::NOT_FOUND,
                          "header: mesh_id " + h.mesh_id().substr(0, 80) +
                              " is not in this server's mesh cache (never uploaded, or evicted); "
                              "upload it again with UploadMesh");
      nv = req->cached_mesh->num_vertices();
      nf = req->cached_mesh->num_faces();
      cached_bytes = wire::mesh_bytes(*req->cached_mesh);
    } else {
      if (!h.has_mesh())
        throw InvalidInput("header: give mesh_id (a cached mesh) or mesh (the sizes of the streamed mesh)");
      nv = h.mesh().num_vertices();
      nf = h.mesh().num_faces();
    }
    check_header(h, nv, nf, svc_.options().limits);
    announced_bytes_ = announced_input_bytes(h, cached_bytes);
    req->data = std::make_unique<wire::DataAssembler>(wire::data_arrays(h.field(), nv));
    // An expression first: a typo should not wait for a large mesh.
    if (h.field().has_expression()) req->expression = make_expression(h.field().expression().expression());
    if (!req->cached_mesh) req->mesh = std::make_unique<wire::MeshAssembler>(h.mesh(), "mesh");
    // Nothing is held for the announced bytes yet: a header that stalls
    // must not block other jobs. They are held as they arrive.
    state_->set_ticket(svc_.admission().admit_job_input(announced_bytes_));
    state_->mesh_name = h.mesh_name();
    state_->isovalues = h.isovalues_size();
    state_->figures.faces = nf;
    state_->figures.vertices = nv;
    req_ = std::move(req);
  }

  // Input bytes in memory so far: the mesh and field data received.
  size_t input_bytes() const {
    return (req_->mesh ? req_->mesh->bytes() : 0) + (req_->data ? req_->data->bytes() : 0);
  }

  void input_ended() {
    state_->close_input();
    v1::JobInput().Swap(&in_);  // the last chunk's arrays, kept for reuse by reads that will not come
    if (state_->finish_requested()) return;  // already ended (idle timeout, bad input, cancel)
    if (ctx_->IsCancelled()) return state_->finish({grpc::StatusCode::CANCELLED, "cancelled by the client"});
    try {
      if (!req_)
        throw InvalidInput("the input ended without a job header (send JobInput.header first)");
      if (req_->mesh && !req_->mesh->complete()) req_->mesh->take();  // throws "incomplete: ..."
      if (!req_->data->complete())
        throw InvalidInput("the input ended before the field data was complete: " + req_->data->missing());
      if (!state_->hand_to_driver(svc_.admission(), announced_bytes_)) return;
    } catch (...) {
      return state_->finish(status_from_current_exception());
    }
    IsosliceService& svc = svc_;
    svc.drivers().post([&svc, state = state_, req = std::shared_ptr<JobRequest>(std::move(req_))] {
      svc.running_jobs().fetch_add(1);
      grpc::Status status;
      try {
        if (state->cancel.load()) throw Cancelled();
        run_job(*req, svc.pool(), state->cancel, *state, svc.computing(), state->figures);
      } catch (...) {
        status = status_from_current_exception();
      }
      if (state->figures.extracted) svc.metrics().add_faces(state->figures.faces);
      req->cached_mesh.reset();
      req->mesh.reset();
      req->data.reset();
      state->release_ticket();
      state->finish(std::move(status));
      // Give the job's freed memory back to the system when the server is idle.
      if (svc.running_jobs().fetch_sub(1) == 1) malloc_trim(0);
    });
  }

  IsosliceService& svc_;
  grpc::CallbackServerContext* ctx_;
  std::shared_ptr<RunState> state_;
  v1::JobInput in_;
  std::unique_ptr<JobRequest> req_;
  size_t messages_ = 0;
  size_t announced_bytes_ = 0;
};

RunState::~RunState() {
  const double seconds = seconds_since(start_);
  grpc::StatusCode code = status_.error_code();
  if (deadline_ && code == grpc::StatusCode::CANCELLED) code = grpc::StatusCode::DEADLINE_EXCEEDED;
  svc_.metrics().job_done(code_name(code), seconds);
  spdlog::info(
      "job request_id={} peer={} mesh={} faces={} vertices={} isovalues={} bytes_in={} bytes_out={} "
      "seconds={:.3f} code={} message={}",
      quoted(request_id_), quoted(peer_), quoted(mesh_name), figures.faces, figures.vertices, isovalues,
      bytes_in.load(), bytes_out_, seconds, code_name(code), quoted(status_.error_message()));
}

void RunState::progress(const char* phase, uint64_t done, uint64_t total) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (finish_requested_) return;
  // A client that is behind gets the latest progress, not every step.
  if (!queue_.empty() && queue_.back().has_progress()) queue_.pop_back();
  v1::JobOutput out;
  v1::Progress* p = out.mutable_progress();
  p->set_phase(phase);
  p->set_done(done);
  p->set_total(total);
  queue_.push_back(std::move(out));
  pump(lock);
}

void RunState::send(v1::JobOutput&& out) {
  std::unique_lock<std::mutex> lock(mutex_);
  space_cv_.wait(lock, [&] { return queue_.size() < kMaxQueued || finish_requested_ || cancel.load(); });
  if (finish_requested_ || cancel.load()) throw Cancelled("the call ended");
  queue_.push_back(std::move(out));
  pump(lock);
}

void RunState::finish(grpc::Status s) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (finish_requested_) return;
  finish_requested_ = true;
  status_ = std::move(s);
  if (!driver_) ticket.release();
  if (!status_.ok()) {
    queue_.clear();
    cancel.store(true);
  }
  space_cv_.notify_all();
  pump(lock);
}

void RunState::on_write_done(bool ok) {
  std::unique_lock<std::mutex> lock(mutex_);
  writing_ = false;
  if (!ok) {
    // The stream is broken (client gone): nothing more can be written.
    cancel.store(true);
    queue_.clear();
    if (!finish_requested_) {
      finish_requested_ = true;
      status_ = grpc::Status(grpc::StatusCode::CANCELLED, "the client went away");
    }
  }
  space_cv_.notify_all();
  pump(lock);
}

void RunState::on_cancel(bool deadline) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    deadline_ = deadline;
  }
  cancel.store(true);
  finish({deadline ? grpc::StatusCode::DEADLINE_EXCEEDED : grpc::StatusCode::CANCELLED,
          deadline ? "deadline exceeded" : "cancelled by the client"});
}

void RunState::pump(std::unique_lock<std::mutex>& lock) {
  if (writing_ || !reactor_) return;
  RunReactor* r = reactor_;
  if (!queue_.empty()) {
    current_ = std::move(queue_.front());
    queue_.pop_front();
    writing_ = true;
    const size_t size = current_.ByteSizeLong();
    bytes_out_ += size;
    space_cv_.notify_all();
    lock.unlock();
    svc_.metrics().add_bytes_out(size);
    r->StartWrite(&current_);
    return;
  }
  if (finish_requested_) {
    reactor_ = nullptr;
    // Before the status: a client that opens its next call on seeing it
    // must find its count down (OnDone and the state's end come later).
    // A cancelled job's driver may still run; its compute slot and bytes
    // stay held until it stops.
    peer_ticket_.release();
    grpc::Status s = status_;
    lock.unlock();
    r->Finish(std::move(s));
  }
}

// ---- UploadMesh ---------------------------------------------------------------

class UploadReactor;

// The part of an upload that the idle watchdog may end from its thread: the
// first finish wins, and the reactor is not touched once Finish is called.
class UploadCall final : public WatchedInput {
 public:
  explicit UploadCall(UploadReactor* r) : reactor_(r) {}
  void finish(grpc::Status s);
  bool finished() {
    std::lock_guard<std::mutex> lock(mutex_);
    return reactor_ == nullptr;
  }
  void end_idle(grpc::Status s) override { finish(std::move(s)); }

 private:
  std::mutex mutex_;
  UploadReactor* reactor_;
};

class UploadReactor final : public grpc::ServerReadReactor<v1::UploadInput> {
 public:
  UploadReactor(IsosliceService& svc, grpc::CallbackServerContext* ctx, v1::UploadReply* reply)
      : svc_(svc), ctx_(ctx), reply_(reply), request_id_(request_id(ctx)), peer_(ctx->peer()),
        call_(std::make_shared<UploadCall>(this)) {
    svc.live_call_count().fetch_add(1);
    ctx->AddInitialMetadata("x-request-id", request_id_);
    if (!svc.authorized(ctx)) {
      finish(unauthenticated());
    } else if (svc.admission().draining()) {
      finish({grpc::StatusCode::UNAVAILABLE, "the server is shutting down; retry on another replica"});
    } else {
      try {
        peer_ticket_ = svc.admission().admit_call(ctx->peer());
      } catch (...) {
        finish(status_from_current_exception());
        return;
      }
      svc.watchdog().watch(call_);
      StartRead(&in_);
    }
  }

  void OnReadDone(bool ok) override {
    if (!ok) return input_ended();
    call_->touch();
    const size_t size = in_.ByteSizeLong();
    bytes_in_ += size;
    svc_.metrics().add_bytes_in(size);
    if (call_->finished()) return;  // ended meanwhile (idle timeout): read no more
    try {
      handle(in_);
      if (mesh_) svc_.admission().hold(ticket_, mesh_->bytes());
    } catch (...) {
      call_->close_input();
      return finish(status_from_current_exception());
    }
    ++messages_;
    if (!call_->finished()) StartRead(&in_);
  }

  void OnCancel() override { call_->close_input(); }

  void OnDone() override {
    const grpc::StatusCode code = status_.error_code();
    svc_.metrics().upload_done(code_name(code));
    spdlog::info(
        "upload request_id={} peer={} mesh={} faces={} vertices={} bytes_in={} cached_bytes={} "
        "seconds={:.3f} code={} message={}",
        quoted(request_id_), quoted(peer_), quoted(name_), faces_, vertices_, bytes_in_,
        reply_->bytes(), seconds_since(start_), code_name(code), quoted(status_.error_message()));
    IsosliceService& svc = svc_;
    delete this;
    svc.live_call_count().fetch_sub(1);
  }

 private:
  void handle(const v1::UploadInput& in) {
    const std::string where = "message " + std::to_string(messages_);
    switch (in.kind_case()) {
      case v1::UploadInput::kHeader: {
        if (mesh_) throw InvalidInput(where + ": a second upload header (send the header once, first)");
        const v1::UploadHeader& h = in.header();
        faces_ = h.mesh().num_faces();
        vertices_ = h.mesh().num_vertices();
        name_ = h.name();
        const Limits& limits = svc_.options().limits;
        if (faces_ > limits.max_faces)
          throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            "the mesh has " + std::to_string(faces_) + " faces; this server's cap is " +
                                std::to_string(limits.max_faces) + " (--max_faces)");
        if (vertices_ > limits.max_vertices)
          throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            "the mesh has " + std::to_string(vertices_) + " vertices; this server's cap is " +
                                std::to_string(limits.max_vertices) + " (--max_vertices)");
        if (announced_mesh_bytes(h.mesh()) > svc_.cache().capacity())
          throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            "a mesh of " + std::to_string(announced_mesh_bytes(h.mesh())) +
                                " bytes does not fit the mesh cache (" + std::to_string(svc_.cache().capacity()) +
                                " bytes, --mesh_cache_bytes)");
        auto mesh = std::make_unique<wire::MeshAssembler>(h.mesh(), "mesh");
        // An upload slot, and the bytes as they arrive (see RunReactor::on_header).
        ticket_ = svc_.admission().admit_upload(announced_mesh_bytes(h.mesh()));
        mesh_ = std::move(mesh);
        return;
      }
      case v1::UploadInput::kMesh:
        if (!mesh_) throw InvalidInput(where + ": the first message must be the upload header, got a mesh chunk");
        check_coordinates(in.mesh(), where + " (mesh)");
        return mesh_->add(in.mesh());
      default:
        throw InvalidInput(where + ": empty UploadInput (set header or mesh)");
    }
  }

  void input_ended() {
    call_->close_input();
    v1::UploadInput().Swap(&in_);  // as in RunReactor
    if (call_->finished()) return;
    if (ctx_->IsCancelled()) return finish({grpc::StatusCode::CANCELLED, "cancelled by the client"});
    if (!mesh_)
      return finish({grpc::StatusCode::INVALID_ARGUMENT,
                     "the input ended without an upload header (send UploadInput.header first)"});
    // Validation and hashing are linear in the mesh: off the reactor.
    svc_.uploads().post([this] {
      try {
        auto mesh = std::make_shared<const TriangleMesh>(mesh_->take());
        mesh_.reset();
        ticket_.release();
        const std::string id = wire::mesh_content_hash(*mesh);
        MeshCache::Inserted ins = svc_.cache().insert(id, std::move(mesh));
        reply_->set_mesh_id(id);
        reply_->set_bytes(ins.bytes);
        reply_->set_already_cached(ins.already_cached);
        finish(grpc::Status::OK);
      } catch (...) {
        finish(status_from_current_exception());
      }
    });
  }

  // Any thread, first call wins (UploadCall::finish). The mesh and the
  // ticket go with the reactor (OnDone), as a watchdog's finish may race
  // the reactor's own reads; the peer ticket, which no read touches, goes
  // with the status.
  void finish(grpc::Status s) { call_->finish(std::move(s)); }

  friend class UploadCall;

  IsosliceService& svc_;
  grpc::CallbackServerContext* ctx_;
  v1::UploadReply* reply_;
  const std::string request_id_, peer_;
  const Clock::time_point start_ = Clock::now();
  v1::UploadInput in_;
  std::shared_ptr<UploadCall> call_;
  std::unique_ptr<wire::MeshAssembler> mesh_;
  Admission::Ticket ticket_;
  Admission::PeerTicket peer_ticket_;
  grpc::Status status_;
  std::string name_;
  uint64_t faces_ = 0, vertices_ = 0, bytes_in_ = 0;
  size_t messages_ = 0;
};

void UploadCall::finish(grpc::Status s) {
  UploadReactor* r;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!reactor_) return;
    r = reactor_;
    reactor_ = nullptr;
  }
  r->status_ = s;
  r->peer_ticket_.release();  // before the status, as in RunState::pump
  r->Finish(std::move(s));
}

void add_parameter(v1::FieldKind* k, const char* name, const char* type, const char* description) {
  v1::Parameter* p = k->add_parameters();
  p->set_name(name);
  p->set_type(type);
  p->set_description(description);
}

v1::FieldKind* add_kind(v1::ListFunctionsReply* reply, const char* name, const char* message,
                        const char* description, std::initializer_list<v1::DataChunk::Array> arrays) {
  v1::FieldKind* k = reply->add_field_kinds();
  k->set_name(name);
  k->set_message(message);
  k->set_description(description);
  for (auto a : arrays) k->add_data_arrays(v1::DataChunk::Array_Name(a));
  return k;
}

void list_functions(v1::ListFunctionsReply* reply) {
  for (const BuiltinFunction& f : builtin_functions()) {
    v1::BuiltinFunction* b = reply->add_functions();
    b->set_name(f.name);
    b->set_expression(f.expression);
    b->set_description(f.description);
    b->set_smooth(f.smooth);
  }
  using A = v1::DataChunk;
  v1::FieldKind* k = add_kind(reply, "expression", "expression",
                              "A built-in function's name or an expression in x, y, z (numbers, + - * / ^ **, "
                              "parentheses, pi, sqrt cbrt abs exp log sin cos tan min max pow); exact gradients.",
                              {});
  add_parameter(k, "expression", "string", "The name or the expression, at most 64 KiB.");

  k = add_kind(reply, "vertex-values", "vertex_values",
               "One value per mesh vertex, interpolated by a cubic Bezier triangle per face (gradients "
               "estimated by least squares unless given) or linearly.",
               {A::VERTEX_VALUES, A::VERTEX_GRADIENTS});
  add_parameter(k, "has_gradients", "bool", "VERTEX_GRADIENTS (3 per vertex) follow the values.");
  add_parameter(k, "interpolation", "Interpolation", "INTERPOLATION_DEFAULT or CUBIC: cubic; LINEAR: linear.");
  add_parameter(k, "name", "string", "Label for the stats.");

  k = add_kind(reply, "grid", "grid",
               "A regular 3D grid of samples, x fastest; tricubic (Catmull-Rom) or trilinear; points "
               "outside the box take the nearest box point's value.",
               {A::GRID_VALUES});
  add_parameter(k, "nx, ny, nz", "uint64", "Samples per axis (>= 2 each); GRID_VALUES holds nx*ny*nz values.");
  add_parameter(k, "origin_x, origin_y, origin_z", "double", "Position of sample (0, 0, 0).");
  add_parameter(k, "spacing_x, spacing_y, spacing_z", "double", "Distance between samples per axis (> 0).");
  add_parameter(k, "interpolation", "Interpolation", "INTERPOLATION_DEFAULT or CUBIC: tricubic; LINEAR: trilinear.");
  add_parameter(k, "name", "string", "Label for the stats.");

  k = add_kind(reply, "sdf", "mesh_distance",
               "Signed distance to a reference triangle mesh (negative inside, by the generalized "
               "winding number), or the unsigned distance.",
               {A::REFERENCE_POSITIONS, A::REFERENCE_INDICES});
  add_parameter(k, "num_vertices", "uint64", "Reference vertices; REFERENCE_POSITIONS holds 3 per vertex.");
  add_parameter(k, "num_faces", "uint64", "Reference triangles; REFERENCE_INDICES holds 3 per triangle.");
  add_parameter(k, "unsigned_distance", "bool", "|distance| instead of the signed distance.");
  add_parameter(k, "name", "string", "Label for the stats.");

  k = add_kind(reply, "udf", "point_cloud_distance", "Distance to the nearest point of a point cloud.",
               {A::POINTS});
  add_parameter(k, "num_points", "uint64", "Points; POINTS holds x, y, z per point.");
  add_parameter(k, "name", "string", "Label for the stats.");

  k = add_kind(reply, "geodesic", "geodesic",
               "Geodesic distance on the mesh itself from a set of sources (the minimum over them).", {});
  add_parameter(k, "source_vertices", "repeated uint32", "Source vertex ids.");
  add_parameter(k, "source_points", "repeated FaceSource",
                "Sources inside faces: face id and barycentric coordinates b0, b1, b2 (>= 0, sum 1).");
  add_parameter(k, "method", "GeodesicField.Method", "EXACT (default) or HEAT (approximate, faster).");
  add_parameter(k, "name", "string", "Label for the stats.");
}

}  // namespace

// ---- TaskThreads ---------------------------------------------------------------

TaskThreads::TaskThreads(unsigned threads) {
  for (unsigned i = 0; i < threads; ++i)
    threads_.emplace_back([this] {
      for (;;) {
        std::function<void()> task;
        {
          std::unique_lock<std::mutex> lock(mutex_);
          cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
          if (queue_.empty()) return;
          task = std::move(queue_.front());
          queue_.pop_front();
        }
        task();
      }
    });
}

TaskThreads::~TaskThreads() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  for (std::thread& t : threads_) t.join();
}

void TaskThreads::post(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(task));
  }
  cv_.notify_one();
}

// ---- Service ---------------------------------------------------------------------

std::string request_id(const grpc::CallbackServerContext* ctx) {
  auto it = ctx->client_metadata().find("x-request-id");
  if (it != ctx->client_metadata().end() && it->second.size() > 0) {
    std::string id;
    for (size_t i = 0; i < it->second.size() && id.size() < 128; ++i) {
      const char c = it->second.data()[i];
      if (c > 0x20 && c < 0x7f) id += c;
    }
    if (!id.empty()) return id;
  }
  thread_local std::mt19937_64 rng(std::random_device{}());
  static constexpr char kHex[] = "0123456789abcdef";
  std::string id(16, '0');
  uint64_t r = rng();
  for (char& c : id) {
    c = kHex[r & 15];
    r >>= 4;
  }
  return id;
}

grpc::Status unauthenticated() {
  return {grpc::StatusCode::UNAUTHENTICATED,
          "this server requires a bearer token: metadata 'authorization: Bearer TOKEN'"};
}

IsosliceService::IsosliceService(const ServiceOptions& opts, ThreadPool& pool, Admission& admission,
                                 MeshCache& cache, Metrics& metrics)
    : opts_(opts),
      pool_(pool),
      admission_(admission),
      cache_(cache),
      metrics_(metrics),
      drivers_(static_cast<unsigned>(std::max<size_t>(1, opts.max_concurrent_jobs))),
      uploads_(1),
      watchdog_(opts.input_idle_timeout) {}

IsosliceService::~IsosliceService() = default;

bool IsosliceService::authorized(const grpc::CallbackServerContext* ctx) const {
  if (opts_.auth_token.empty()) return true;
  const std::string expected = "Bearer " + opts_.auth_token;
  auto range = ctx->client_metadata().equal_range("authorization");
  for (auto it = range.first; it != range.second; ++it)
    if (equal_constant_time(std::string_view(it->second.data(), it->second.size()), expected)) return true;
  return false;
}

grpc::ServerBidiReactor<v1::JobInput, v1::JobOutput>* IsosliceService::Run(grpc::CallbackServerContext* ctx) {
  return new RunReactor(*this, ctx);
}

grpc::ServerReadReactor<v1::UploadInput>* IsosliceService::UploadMesh(grpc::CallbackServerContext* ctx,
                                                                     v1::UploadReply* reply) {
  return new UploadReactor(*this, ctx, reply);
}

grpc::ServerUnaryReactor* IsosliceService::ListFunctions(grpc::CallbackServerContext* ctx,
                                                         const v1::ListFunctionsRequest*,
                                                         v1::ListFunctionsReply* reply) {
  grpc::ServerUnaryReactor* r = ctx->DefaultReactor();
  if (!authorized(ctx)) {
    r->Finish(unauthenticated());
    return r;
  }
  try {
    list_functions(reply);
    r->Finish(grpc::Status::OK);
  } catch (...) {
    r->Finish(status_from_current_exception());
  }
  return r;
}

Metrics::Gauges IsosliceService::gauges() const {
  Metrics::Gauges g;
  const int64_t inflight = static_cast<int64_t>(admission_.jobs());
  const int64_t running = running_jobs_.load();
  g.inflight_jobs = inflight;
  g.queue_depth = inflight > running ? inflight - running : 0;
  const int64_t computing = computing_.load();
  g.busy_workers = pool_.busy() + (computing > 0 ? computing : 0);
  g.workers = pool_.size();
  g.inflight_uploads = admission_.uploads();
  g.open_calls = admission_.calls();
  g.inflight_bytes = admission_.bytes();
  g.mesh_cache_bytes = cache_.bytes();
  g.mesh_cache_entries = cache_.entries();
  g.serving = !admission_.draining();
  return g;
}

}  // namespace isoslice::server
