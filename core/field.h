// The interface every scalar field implements: batched value and gradient.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>

#include "core/vec.h"

namespace isoslice {

/// Face id meaning "no face context known" for a query point.
inline constexpr uint32_t kNoFace = std::numeric_limits<uint32_t>::max();

/// A closed interval [lo, hi]; used for conservative range bounds.
struct Interval {
  double lo = 0, hi = 0;
  bool contains(double v) const { return lo <= v && v <= hi; }
};

/// A scalar function on (or around) the surface. Implementations must be
/// thread-safe for concurrent calls of the const methods: the core evaluates
/// disjoint batches from several pool threads at once.
class Field {
 public:
  virtual ~Field() = default;

  /// Evaluates f and its 3D gradient at points.size() points.
  /// `faces[i]` is a face the point lies on, or kNoFace; surface-defined
  /// fields (per-vertex samples, geodesics) use it as context, fields defined
  /// in space ignore it. `faces` is either empty (no context for any point) or
  /// of the same size as `points`. `values` and `gradients` have the same size
  /// as `points`. A value may be NaN where f is undefined (log of a negative
  /// number); the core counts such points and skips the triangles they touch.
  /// The gradient need not be tangential: the core projects it into each face.
  virtual void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                        std::span<double> values, std::span<Vec3> gradients) const = 0;

  /// A conservative bound of f over the box, if the field can give one
  /// (interval arithmetic). The core uses it to find isoline components that
  /// edge samples cannot see. nullopt means "no bound available".
  virtual std::optional<Interval> range(const Box3& box) const {
    (void)box;
    return std::nullopt;
  }

  /// A short human-readable description for logs and stats.
  virtual std::string description() const = 0;
};

}  // namespace isoslice
