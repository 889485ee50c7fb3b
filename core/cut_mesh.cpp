// Cutting a mesh along its isolines; see core/cut_mesh.h. The stages are in
// core/cut/ (context.h).
#include "core/cut_mesh.h"

#include <algorithm>
#include <chrono>
#include <exception>
#include <vector>

#include "core/cut/context.h"
#include "core/parallel.h"

namespace isoslice {

using namespace cut_detail;

CutResult cut_mesh(const TriangleMesh& mesh, const IsolineResult& isolines, const Field& field,
                   const CutOptions& opts) {
  const auto t_start = std::chrono::steady_clock::now();
  validate_mesh(mesh);
  check_coordinate_range(mesh);
  CutResult out;
  out.stats.faces_in = mesh.num_faces();
  CutContext cx = prepare_cut(mesh, isolines, opts);

  // Every face on its own, in fixed blocks of faces written to their own
  // slots; the blocks are joined in face order, so vertex and region ids come
  // out as a serial run would give them, for any number of threads.
  const size_t nf = cx.nf;
  std::vector<FaceBlock> blocks((nf + kBlockFaces - 1) / kBlockFaces);
  ParallelOptions par;
  par.pool = opts.pool;
  par.max_threads = opts.threads;
  par.grain = 1;
  par.cancel = opts.cancel;
  parallel_for(blocks.size(), [&](size_t b0, size_t b1) {
    for (size_t b = b0; b < b1; ++b) {
      FaceBlock& blk = blocks[b];
      const size_t f_end = std::min(nf, (b + 1) * kBlockFaces);
      try {
        for (size_t f = b * kBlockFaces; f < f_end; ++f) cut_face(cx, f, blk);
        decide_bands(cx, field, blk);
      } catch (...) {
        blk.error = std::current_exception();
      }
    }
  }, par);

  merge_blocks(cx, blocks, out.stats);
  assemble_bands(cx, blocks, out);

  if (opts.seam_mesh) {
    SeamMesh joined = join_bands(out.bands);
    out.seam_mesh = std::move(joined.mesh);
    out.seam_face_band = std::move(joined.face_band);
  }
  out.stats.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return out;
}

SeamMesh join_bands(const std::vector<TriangleMesh>& bands) {
  SeamMesh out;
  TriangleMesh& s = out.mesh;
  auto all_have = [&](auto member) {
    return !bands.empty() &&
           std::all_of(bands.begin(), bands.end(), [&](const TriangleMesh& m) {
             return !(m.*member).empty() || m.num_vertices() == 0;
           });
  };
  const bool has_n = all_have(&TriangleMesh::normals), has_uv = all_have(&TriangleMesh::uvs),
             has_c = all_have(&TriangleMesh::colors);
  size_t nv = 0, nf = 0;
  for (const TriangleMesh& m : bands) nv += m.num_vertices(), nf += m.num_faces();
  s.positions.reserve(3 * nv);
  s.triangles.reserve(3 * nf);
  out.face_band.reserve(nf);
  for (size_t b = 0; b < bands.size(); ++b) {
    const TriangleMesh& m = bands[b];
    const uint32_t base = uint32_t(s.num_vertices());
    s.positions.insert(s.positions.end(), m.positions.begin(), m.positions.end());
    if (has_n) s.normals.insert(s.normals.end(), m.normals.begin(), m.normals.end());
    if (has_uv) s.uvs.insert(s.uvs.end(), m.uvs.begin(), m.uvs.end());
    if (has_c) s.colors.insert(s.colors.end(), m.colors.begin(), m.colors.end());
    for (uint32_t v : m.triangles) s.triangles.push_back(base + v);
    out.face_band.insert(out.face_band.end(), m.num_faces(), uint32_t(b));
  }
  return out;
}

}  // namespace isoslice
