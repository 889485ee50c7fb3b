// The per-triangle power diagram step (paper Sections 3.2-3.3): weighted
// sites in a triangle's local 2D frame, and the chains of power-diagram
// edges that separate positive from negative sites.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <utility>
#include <vector>

#include "core/vec.h"

namespace isoslice {

/// A weighted site. `boundary_index` is the site's position in the
/// counter-clockwise order of the triangle's boundary sites (0, 1, ...), or
/// kInteriorSite for a site inside the triangle.
struct PowerSite {
  static constexpr uint32_t kInteriorSite = 0xffffffffu;
  Vec2 position;
  double weight = 0;     ///< Squared radius: the estimated squared distance to the isoline.
  int8_t sign = 0;       ///< +1 or -1 (sites at the isovalue are left out by the caller).
  uint32_t boundary_index = kInteriorSite;
};

/// A maximal chain of power-diagram edges between positive and negative
/// sites, oriented with the positive sites on its left.
struct PowerChain {
  /// For an open chain: the hull edges it enters and leaves by, each as the
  /// pair (first, second) of boundary indices in counter-clockwise order.
  /// Entry hull edges go from a positive to a negative site, exits the other
  /// way. Unused for closed chains.
  uint32_t entry_first = 0, entry_second = 0;
  uint32_t exit_first = 0, exit_second = 0;
  bool closed = false;
  /// Power-diagram vertices along the chain, in order (may lie outside the
  /// triangle; the caller clips): PowerChains::points[point_begin, point_end).
  uint32_t point_begin = 0, point_end = 0;
};

struct PowerChains {
  bool ok = false;  ///< False if the sites span less than 2 dimensions or the walk failed;
                    ///< the caller then pairs crossings without the diagram.
  std::vector<PowerChain> chains;
  std::vector<Vec2> points;  ///< The chains' points, chain after chain.
  std::span<const Vec2> chain_points(const PowerChain& ch) const {
    return std::span<const Vec2>(points).subspan(ch.point_begin, ch.point_end - ch.point_begin);
  }
  size_t hidden_sites = 0;  ///< Sites whose power cell is empty.
  /// Time spent in CGAL building the regular triangulation (site insertion
  /// and its release), for the extraction's stats.
  double triangulation_seconds = 0;
  /// Every hull edge of the triangulation as (first, second) boundary indices
  /// in counter-clockwise order, sorted by first; a hull edge skips the hidden
  /// sites between. Open chains come in the same order of their entry edges.
  std::vector<std::pair<uint32_t, uint32_t>> hull_edges;
  /// Interior edges of the triangulation joining two sites of the same sign,
  /// as site indices (lower first), sorted. The diagram asserts that the region of that sign is
  /// connected along them; sampling f on them tests that claim.
  std::vector<std::pair<uint32_t, uint32_t>> same_sign_chords;
};

struct PowerChainOptions {
  bool same_sign_chords = true;  ///< Fill PowerChains::same_sign_chords (skip: saves an edge pass).
};

/// Builds the 2D power diagram of the sites (CGAL Regular_triangulation_2,
/// exact predicates; its faces are then copied into flat arrays for the
/// walk) and returns its positive/negative chains.
/// Boundary sites must be in convex position along the triangle's boundary,
/// given in counter-clockwise order of boundary_index, before any interior
/// site (the insertion order relies on it; the result does not).
/// Memory power_bisector_chains reuses from call to call (one per thread).
class PowerWorkspace {
 public:
  PowerWorkspace();
  ~PowerWorkspace();
  PowerWorkspace(const PowerWorkspace&) = delete;
  PowerWorkspace& operator=(const PowerWorkspace&) = delete;
  struct Scratch;

 private:
  friend void power_bisector_chains(std::span<const PowerSite>, const PowerChainOptions&,
                                    PowerWorkspace&, PowerChains&);
  std::unique_ptr<Scratch> scratch_;
};

/// Overwrites `out` (keeping its capacity).
void power_bisector_chains(std::span<const PowerSite> sites, const PowerChainOptions& opts,
                           PowerWorkspace& ws, PowerChains& out);

}  // namespace isoslice
