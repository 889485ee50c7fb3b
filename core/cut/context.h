// The cut's stages and the state they share (private to core/cut_mesh.cpp
// and core/cut/). A cut runs in four stages:
//  1. inputs.cpp: the distinct isovalues, a vertex id for every crossing and
//     the pieces of each face (prepare_cut);
//  2. face.cpp: each crossed face triangulated along its pieces, into
//     regions (cut_face, CGAL's constrained Delaunay triangulation);
//  3. bands.cpp: each region's band (decide_bands), the blocks of faces
//     merged into global vertex ids (merge_blocks) and the band meshes
//     assembled with their attributes (assemble_bands).
// Vertex ids: [0, nv) the input vertices, then one per edge crossing, then the
// points the cut creates; extra_pos / extra_recipe hold the latter two at
// id - nv.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <unordered_map>
#include <vector>

#include "core/cut_mesh.h"

namespace isoslice::cut_detail {

/// How a global vertex's attributes derive from input vertices.
struct Recipe {
  std::array<uint32_t, 3> v{kNoFace, kNoFace, kNoFace};
  std::array<double, 3> w{0, 0, 0};
};

struct OutTriangle {
  std::array<uint32_t, 3> g;
  uint32_t region;  // global region index
};

/// A set of output triangles that share one band.
struct Region {
  uint32_t face;  // input face, context for the field
  Vec3 probe;     // point where the field checks the band
  int orient_band = -1;
  bool conflict = false;
  int band = -1;  // decided: orientation, else the field at the probe
};

/// The output of one fixed block of faces, written to its own slot so that
/// the blocks join in face order for any number of threads.
struct FaceBlock {
  std::vector<OutTriangle> tris;  // regions block-local; new vertices base_ng + block-local
  std::vector<Region> regions;    // with their band, decided in the block
  std::vector<Vec3> new_pos;
  std::vector<Recipe> new_recipe;
  CutResult::Stats stats;         // the counters only
  std::exception_ptr error;       // the block's first failure, rethrown in block order
};

inline constexpr size_t kBlockFaces = 256;

inline uint64_t edge_key(uint32_t a, uint32_t b) {
  if (a > b) std::swap(a, b);
  return (uint64_t(a) << 32) | b;
}

/// What every stage reads (prepare_cut fills it; merge_blocks appends the
/// new vertices).
struct CutContext {
  CutContext(const TriangleMesh& m, const IsolineResult& i, const CutOptions& o)
      : mesh(m), isolines(i), opts(o) {}
  const TriangleMesh& mesh;
  const IsolineResult& isolines;
  const CutOptions& opts;
  size_t nv = 0, nf = 0;
  std::vector<double> sorted;  // distinct sorted isovalues
  std::vector<int> iso_rank;   // per isovalue: its rank, or -1 for a repeated one
  std::vector<Vec3> extra_pos;
  std::vector<Recipe> extra_recipe;
  std::vector<uint32_t> crossing_gid;  // per crossing: its output vertex
  std::unordered_map<uint64_t, std::vector<uint32_t>> edge_crossings;
  std::vector<uint8_t> near_crossing;  // vertices of edges with crossings
  std::vector<uint32_t> piece_offsets, face_pieces;  // pieces per face (CSR)
  uint32_t base_ng = 0;  // first id of the points the cut creates

  Vec3 output_position(uint32_t g) const { return g < nv ? mesh.vertex(g) : extra_pos[g - nv]; }
  int band_of_value(double f) const {
    return int(std::lower_bound(sorted.begin(), sorted.end(), f) - sorted.begin());
  }
};

CutContext prepare_cut(const TriangleMesh& mesh, const IsolineResult& isolines, const CutOptions& opts);
void cut_face(const CutContext& cx, size_t f, FaceBlock& blk);
void decide_bands(const CutContext& cx, const Field& field, FaceBlock& blk);
void merge_blocks(CutContext& cx, std::vector<FaceBlock>& blocks, CutResult::Stats& stats);
void assemble_bands(const CutContext& cx, const std::vector<FaceBlock>& blocks, CutResult& out);

}  // namespace isoslice::cut_detail
