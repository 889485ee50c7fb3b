// Unsigned distance to a point cloud (the paper's Figure 12), with a CGAL
// k-d tree for nearest-neighbour queries, and readers for .xyz and PLY points.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/field.h"

namespace isoslice {

struct PointCloudDistanceOptions {
  /// Name used in description() and error messages, e.g. the file name.
  std::string name;
  /// Points per k-d tree leaf (>= 1); affects speed only.
  int bucket_size = 10;
};

/// d(p) = min_i |p - x_i| over the cloud's points x_i.
/// Gradient: (p - q) / |p - q|, q the nearest point. At p == q (the query is
/// a cloud point) the distance is 0 and has no gradient: the gradient is
/// reported as zero there. Equidistant nearest points: the tree's choice
/// (the value is the same; the gradient is the one of that point, so it jumps
/// across the Voronoi faces of the cloud, where d has a kink).
/// Thread-safe: the k-d tree is built in the constructor.
class PointCloudDistanceField : public Field {
 public:
  /// Builds the k-d tree. Throws InvalidInput if `points` is empty, if a
  /// point has a NaN or infinite coordinate (the message names the point,
  /// counting from 0), or if the options are out of range. Messages name
  /// opts.name (or "point cloud"). Duplicate points are allowed.
  explicit PointCloudDistanceField(std::vector<Vec3> points, PointCloudDistanceOptions opts = {});
  ~PointCloudDistanceField() override;
  PointCloudDistanceField(PointCloudDistanceField&&) noexcept;
  PointCloudDistanceField& operator=(PointCloudDistanceField&&) noexcept;

  /// Value and gradient at each point; `faces` is ignored (may be empty).
  /// Throws InvalidInput if the span sizes disagree. Non-finite query points
  /// give NaN values and gradients.
  void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> gradients) const override;

  /// [max(0, d(centre) - r), d(centre) + r], r = half the box diagonal (plus
  /// a few ulps): the distance is 1-Lipschitz.
  std::optional<Interval> range(const Box3& box) const override;

  /// "distance to point cloud <name> (<N> points)".
  std::string description() const override;

  /// The nearest cloud point to p (ties: the tree's choice); NaN for a
  /// non-finite p.
  Vec3 nearest(Vec3 p) const;
  size_t num_points() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Parses point-cloud file content. `format` is an extension ("xyz", ".PLY";
/// case-insensitive); `name` is used in messages.
///  - xyz: one point per line, "x y z" separated by blanks, tabs or commas;
///    further columns (normals, colours) are ignored; blank lines and lines
///    starting with '#' or '//' are skipped, and so is text after a '#'.
///  - ply: the vertex element's x, y, z (ascii, binary little or big endian,
///    any numeric type); faces, if any, are ignored (parse_mesh's reader).
///  - obj, off: the vertices of the mesh; faces are ignored.
/// Throws InvalidInput for a malformed line ("name:LINE: expected x y z ..."),
/// a non-finite coordinate ("name: point N (line L) has a non-finite
/// coordinate"), an unsupported format, or no points at all.
std::vector<Vec3> parse_point_cloud(std::string_view data, std::string_view format,
                                    const std::string& name);

/// Reads a point cloud file by extension (.xyz, .ply, .obj, .off). Throws
/// IoError if it cannot be opened or read, otherwise as parse_point_cloud;
/// every message names the file.
std::vector<Vec3> read_point_cloud(const std::string& path);

/// read_point_cloud + the field; opts.name defaults to the path.
std::unique_ptr<PointCloudDistanceField> load_point_cloud_distance_field(
    const std::string& path, PointCloudDistanceOptions opts = {});

}  // namespace isoslice
