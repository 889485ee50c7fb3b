// The piecewise-linear baseline (PLM): values sampled on a K-subdivided
// triangle grid, linearly interpolated, contoured by marching triangles.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "core/vec.h"

namespace isoslice {

/// Number of grid nodes strictly inside a face subdivided K times per edge.
inline size_t plm_interior_node_count(int k) {
  return k < 3 ? 0 : static_cast<size_t>(k - 1) * static_cast<size_t>(k - 2) / 2;
}

/// Positions of the interior grid nodes of the triangle (c0, c1, c2), in the
/// order plm_face_chains expects: node (a, b) = c0 + a/K (c1-c0) + b/K (c2-c0)
/// for b = 1.., a = 1.., a + b <= K - 1, a varying fastest.
void plm_interior_nodes(int k, const Vec3 corners[3], std::vector<Vec3>& out);

/// A marching-triangles chain in one face, oriented with f > c on its left.
struct PlmChain {
  /// Boundary sub-edges it enters and leaves by: sub-edge j joins boundary
  /// nodes j and j+1 (mod 3K) in counter-clockwise order from corner 0.
  uint32_t entry = 0, exit = 0;
  bool closed = false;
  std::vector<Vec3> interior;  ///< Crossings on interior sub-edges, in order.
};

/// Contours f - c = 0 on the face's K-grid. `boundary` holds f - c at the
/// 3K boundary nodes in counter-clockwise order from corner 0, `interior` at
/// the interior nodes (plm_interior_nodes order). Values within
/// `zero_tolerance` count as positive, so every sign change is strict.
std::vector<PlmChain> plm_face_chains(int k, std::span<const double> boundary,
                                      std::span<const double> interior, const Vec3 corners[3],
                                      double zero_tolerance);

}  // namespace isoslice
