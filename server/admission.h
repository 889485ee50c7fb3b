// Admission control: how many jobs compute at once, how many input bytes
// and uploads the server holds, how many calls one peer host may have open,
// plus the per-request caps checked when a job's header arrives.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>

#include "isoslice/v1/isoslice.pb.h"

namespace isoslice::server {

/// Per-request caps (server flags). A request over one gets
/// RESOURCE_EXHAUSTED naming the flag.
struct Limits {
  uint64_t max_faces = 20'000'000;        ///< --max_faces
  uint64_t max_vertices = 20'000'000;     ///< --max_vertices
  uint64_t max_isovalues = 4096;          ///< --max_isovalues
  uint64_t max_samples = 1000;            ///< --max_samples: samples per edge (power), at most kMaxSamples.
  uint64_t max_sample_points = 256'000'000;  ///< --max_sample_points: estimated field samples.
  uint64_t max_picture_pixels = 64'000'000;  ///< --max_picture_pixels
  uint64_t max_output_points = 10'000'000;  ///< --max_output_points: curve points a job makes.
};

/// Bytes the job's input will take in memory once received, from the sizes
/// its header announces: the streamed mesh (as doubles and uint32 indices)
/// and the field's data arrays. `cached_mesh_bytes`: the size of the cached
/// mesh it names, counted only if the job copies it (normalize).
/// Throws InvalidInput for a field description without a kind.
size_t announced_input_bytes(const v1::JobHeader& header, size_t cached_mesh_bytes);

/// Bytes of a mesh of these sizes in memory.
size_t announced_mesh_bytes(const v1::MeshInfo& info);

/// Checks the header against the caps for a mesh of `num_vertices` and
/// `num_faces`. Throws StatusError (RESOURCE_EXHAUSTED) over a cap and
/// InvalidInput for values no server accepts (no isovalues, NaN, negative
/// samples, unknown enum values, picture sizes out of range).
void check_header(const v1::JobHeader& header, uint64_t num_vertices, uint64_t num_faces,
                  const Limits& limits);

/// Largest coordinate magnitude the server accepts (mesh positions,
/// reference meshes, point clouds, grid boxes). Beyond it, differences and
/// products inside the geometric predicates overflow to infinity, and CGAL's
/// exact fallback aborts the process (GMP raises SIGFPE on infinity).
inline constexpr double kMaxCoordinate = 1e30;

/// Throws InvalidInput naming the chunk and vertex if a POSITIONS chunk
/// holds a coordinate beyond kMaxCoordinate (non-finite values are the
/// assemblers' to report). `what` names the mesh ("mesh chunk 3").
void check_coordinates(const v1::MeshChunk& chunk, const std::string& what);
/// The same for REFERENCE_POSITIONS and POINTS data chunks.
void check_coordinates(const v1::DataChunk& chunk, const std::string& what);

/// The peer a call is counted against for --max_calls_per_peer: gRPC's peer
/// string without the port ("ipv4:10.0.0.7:51324" -> "ipv4:10.0.0.7"), so
/// that one host's many connections share one count.
std::string peer_host(std::string_view peer);

/// Counts calls per peer, input bytes held, uploads receiving, and jobs
/// computing. A call's input bytes count what it has received, not what its
/// header announces; a job takes a compute slot only once its input is
/// complete. So a call that sends a header and stalls holds nothing but its
/// per-peer count, until the input idle timeout ends it.
class Admission {
 public:
  struct Caps {
    size_t max_jobs = 4;             ///< --max_concurrent_jobs: jobs computing at once.
    size_t max_bytes = size_t{4} << 30;  ///< --max_inflight_bytes: input bytes held.
    size_t max_uploads = 16;         ///< --max_concurrent_uploads: UploadMesh calls receiving.
    size_t max_calls_per_peer = 128; ///< --max_calls_per_peer: live calls of one peer host.
  };
  explicit Admission(const Caps& caps) : caps_(caps) {}
  Admission(size_t max_jobs, size_t max_bytes) : Admission(Caps{max_jobs, max_bytes}) {}

  /// A call's share: its input bytes, and its upload or job slot. Not
  /// thread-safe: its owner serializes the calls on it.
  class Ticket {
   public:
    Ticket() = default;
    Ticket(Ticket&& o) noexcept { *this = std::move(o); }
    Ticket& operator=(Ticket&& o) noexcept;
    ~Ticket() { release(); }
    void release();
    explicit operator bool() const { return owner_ != nullptr; }
    size_t bytes() const { return bytes_; }

   private:
    friend class Admission;
    Admission* owner_ = nullptr;
    size_t bytes_ = 0;
    bool job_ = false, upload_ = false;
  };

  /// Holds one live call of a peer host until released or destroyed. The
  /// server releases it just before the call's status goes out.
  class PeerTicket {
   public:
    PeerTicket() = default;
    PeerTicket(PeerTicket&& o) noexcept { *this = std::move(o); }
    PeerTicket& operator=(PeerTicket&& o) noexcept;
    ~PeerTicket() { release(); }
    void release();

   private:
    friend class Admission;
    Admission* owner_ = nullptr;
    std::string host_;
  };

  /// Counts a new call of `peer` (gRPC's peer string). Throws StatusError:
  /// RESOURCE_EXHAUSTED when that host already has max_calls_per_peer live
  /// calls.
  PeerTicket admit_call(std::string_view peer);

  /// A ticket for a job's input, holding no bytes yet. Throws UNAVAILABLE
  /// while draining, RESOURCE_EXHAUSTED if max_jobs jobs are computing (a
  /// cheap early refusal; the slot itself is taken by start_job) or if
  /// `announced` bytes would not fit the budget now.
  Ticket admit_job_input(size_t announced);
  /// The same for an upload, which takes one of max_uploads upload slots.
  Ticket admit_upload(size_t announced);
  /// Raises t's bytes to `bytes` (no change if it holds that many already).
  /// Throws RESOURCE_EXHAUSTED if that exceeds max_bytes.
  void hold(Ticket& t, size_t bytes);
  /// Takes a compute slot for t's job, its input complete (also while
  /// draining: the call was admitted before). Throws RESOURCE_EXHAUSTED if
  /// max_jobs jobs compute.
  void start_job(Ticket& t);

  /// From now on every admission fails with UNAVAILABLE.
  void start_draining();
  bool draining() const;

  size_t jobs() const;
  size_t uploads() const;
  size_t bytes() const;
  /// Calls counted for --max_calls_per_peer, all peers together.
  size_t calls() const;
  const Caps& caps() const { return caps_; }

 private:
  void check_room_locked(size_t bytes, const char* what) const;
  void check_job_slot_locked() const;
  void release(Ticket& t);
  void release(PeerTicket& t);
  const Caps caps_;
  mutable std::mutex mutex_;
  size_t jobs_ = 0, uploads_ = 0, bytes_ = 0, calls_ = 0;
  std::map<std::string, size_t, std::less<>> calls_by_host_;
  bool draining_ = false;
};

}  // namespace isoslice::server
