// One job, from its received input to its outputs: the same computation as
// the CLI's local mode (client/cli/main.cpp run_local, run_extract,
// run_slice), so that the CLI over the network writes identical files.
//
// Runs on a job-driver thread, never in a reactor: the triangle work goes
// through core's parallel_for on the process-wide pool, and outputs are
// handed to a JobSink that may block while the client is behind.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "core/field.h"
#include "core/mesh.h"
#include "isoslice/v1/isoslice.pb.h"
#include "proto/wire.h"

namespace isoslice {
class ThreadPool;
}

namespace isoslice::server {

/// A job's input as the reactor collected it.
struct JobRequest {
  v1::JobHeader header;
  std::string request_id;
  std::shared_ptr<const TriangleMesh> cached_mesh;  ///< If header.mesh_id named a cached mesh.
  std::unique_ptr<wire::MeshAssembler> mesh;         ///< Otherwise the streamed mesh.
  std::unique_ptr<wire::DataAssembler> data;         ///< The field's data arrays (may be empty).
  std::unique_ptr<Field> expression;                 ///< Expression fields, parsed at header time.
  uint64_t max_output_points = 0;                    ///< --max_output_points (0 = no cap).
};

/// Where a job's outputs go.
class JobSink {
 public:
  virtual ~JobSink() = default;
  /// Reports progress; never blocks (a backlog of progress is coalesced).
  virtual void progress(const char* phase, uint64_t done, uint64_t total) = 0;
  /// Queues one output message; blocks while the client is behind. Throws
  /// Cancelled if the call ended meanwhile.
  virtual void send(v1::JobOutput&& out) = 0;
};

/// Figures of a job for the log line and the metrics.
struct JobFigures {
  uint64_t faces = 0, vertices = 0;
  bool extracted = false;  ///< The extraction completed.
};

/// The expression field of a description, with errors worded like the
/// CLI's: a lone unknown word is most likely a misspelt built-in name.
/// Throws InvalidInput starting "field: ".
std::unique_ptr<Field> make_expression(const std::string& text);

/// Runs the job: validates and takes the mesh, builds the field, sends
/// JobAccepted, extracts (with Progress), cuts and draws if asked, then
/// streams polylines, pieces (shards), bands and the picture as asked, and
/// the JobSummary last. Each sent array is freed once it is out. Header
/// face_begin/face_end select a shard (IsolineOptions::face_begin/end).
/// `computing` counts job drivers doing compute (not waiting on the sink),
/// for the busy-workers metric. Throws InvalidInput for bad input, Cancelled
/// when `cancel` becomes true, and whatever core throws.
void run_job(JobRequest& req, ThreadPool& pool, const std::atomic<bool>& cancel, JobSink& sink,
             std::atomic<int64_t>& computing, JobFigures& figures);

}  // namespace isoslice::server
