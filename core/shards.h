// Sharded extraction: a large mesh split into face ranges that run as
// separate jobs (on separate servers), merged into exactly the result of
// one unsharded run.
//
// Each face is processed on its own and crossings are canonical per edge (the
// same samples and the same root search on a shared edge in every shard), so
// a shard's pieces are the unsharded run's pieces of its faces. Merging
// takes the union of the shards' crossings in the unsharded numbering
// (per isovalue: vertices at c by vertex id, then edge crossings by edge id
// and t), concatenates the pieces in face order and chains them with the
// same chain_pieces the extraction uses.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/isolines.h"

namespace isoslice {

/// Joins the pieces [piece_begin, piece_end) of isovalue `iso` into
/// polylines through their shared crossings (extract_isolines' step 6) and
/// appends them to `out`. Deterministic: open polylines first, from crossings
/// in id order, then loops in piece order.
void chain_pieces(const std::vector<CurvePiece>& pieces, size_t piece_begin, size_t piece_end,
                  const std::vector<Crossing>& crossings, uint32_t iso, std::vector<Polyline>& out);

/// Splits [0, num_faces) into `shards` contiguous ranges of near-equal size
/// (pairs of begin, end; fewer if there are fewer faces than shards).
std::vector<std::pair<size_t, size_t>> shard_face_ranges(size_t num_faces, size_t shards);

/// Merges results of extract_isolines on the same mesh, field, isovalues and
/// options whose face ranges partition the faces, given in face order.
/// crossings, pieces and polylines are those of the unsharded run. Stats:
/// counts are summed, e_max and distance_bound are maxima, e_avg is weighted
/// by points, and each time is the slowest shard's. Throws InvalidInput if
/// the shards disagree (isovalues, mesh sizes, or a crossing two shards
/// placed differently). Needs of each shard: isovalues, crossings with
/// crossing_iso, pieces and stats; edges are copied from the first if present.
IsolineResult merge_isoline_shards(std::vector<IsolineResult> shards);

}  // namespace isoslice
