// Another C++ service calling isoslice: slice a mesh along a function's
// isolines on a remote server and use the polylines.
//
//   isoslice-client-example [HOST:PORT[,HOST:PORT...]]   (default 127.0.0.1:50051)
//
// The mesh here is a generated sphere; a real caller passes its own
// TriangleMesh. Prints the polylines per isovalue and the wire traffic.
#include <cstdio>

#include "client/client.h"
#include "core/shapes.h"

int main(int argc, char** argv) {
  isoslice::ClientOptions opts;
  if (argc > 1) opts.target = argv[1];
  opts.deadline_seconds = 30;
  isoslice::Client client(opts);

  isoslice::TriangleMesh mesh = isoslice::make_icosphere(4);  // 5120 faces, radius 1
  isoslice::JobRequest job;
  job.mesh = &mesh;
  job.mesh_name = "icosphere(4)";
  job.field.expression = "x*x + y - z";  // or a built-in name such as "torus"
  job.isovalues = {-0.5, 0, 0.5};

  absl::StatusOr<isoslice::JobResult> result = client.run(job);
  if (!result.ok()) {
    std::fprintf(stderr, "isoslice job failed: %s\n", result.status().ToString().c_str());
    return 1;
  }
  for (size_t k = 0; k < result->isovalues.size(); ++k) {
    size_t lines = 0, points = 0;
    for (const isoslice::Polyline& p : result->polylines)
      if (p.iso == k) ++lines, points += p.points.size();
    std::printf("c = %g: %zu polylines, %zu points\n", result->isovalues[k], lines, points);
  }
  std::printf("E_max %.3g; %llu bytes sent, %llu received; request %s\n", result->e_max,
              static_cast<unsigned long long>(result->wire.bytes_sent),
              static_cast<unsigned long long>(result->wire.bytes_received),
              result->request_id.c_str());
  return 0;
}
