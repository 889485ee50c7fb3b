// Admission control: how many jobs run at once and how many input bytes the
// server holds, checked when a job's header arrives (from the sizes it
// announces, before any data), plus the per-request caps.
#pragma once

#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>

#include "isoslice/v1/isoslice.pb.h"

namespace isoslice::server {

/// Per-request caps (server flags). A request over one gets
/// RESOURCE_EXHAUSTED naming the flag.
struct Limits {
  uint64_t max_faces = 20'000'000;        ///< --max_faces
  uint64_t max_vertices = 20'000'000;     ///< --max_vertices
  uint64_t max_isovalues = 4096;          ///< --max_isovalues
  uint64_t max_samples = 1000;            ///< --max_samples: samples and plm_subdivisions.
  uint64_t max_sample_points = 256'000'000;  ///< --max_sample_points: estimated field samples.
  uint64_t max_picture_pixels = 64'000'000;  ///< --max_picture_pixels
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

/// Counts admitted jobs, uploads and their input bytes.
class Admission {
 public:
  Admission(size_t max_jobs, size_t max_bytes) : max_jobs_(max_jobs), max_bytes_(max_bytes) {}

  /// Holds a job's (or upload's) share until destroyed.
  class Ticket {
   public:
    Ticket() = default;
    Ticket(Ticket&& o) noexcept { *this = std::move(o); }
    Ticket& operator=(Ticket&& o) noexcept;
    ~Ticket() { release(); }
    void release();
    explicit operator bool() const { return owner_ != nullptr; }

   private:
    friend class Admission;
    Admission* owner_ = nullptr;
    size_t bytes_ = 0;
    bool job_ = false;
  };

  /// Admits a job holding `bytes` of input. Throws StatusError: UNAVAILABLE
  /// while draining, RESOURCE_EXHAUSTED if max_jobs jobs run or the bytes
  /// would exceed max_bytes.
  Ticket admit_job(size_t bytes);
  /// The same for an upload: only the byte budget applies.
  Ticket admit_upload(size_t bytes);

  /// From now on every admission fails with UNAVAILABLE.
  void start_draining();
  bool draining() const;

  size_t jobs() const;
  size_t uploads() const;
  size_t bytes() const;

 private:
  Ticket admit(size_t bytes, bool job);
  void release(const Ticket& t);
  const size_t max_jobs_, max_bytes_;
  mutable std::mutex mutex_;
  size_t jobs_ = 0, uploads_ = 0, bytes_ = 0;
  bool draining_ = false;
};

}  // namespace isoslice::server
