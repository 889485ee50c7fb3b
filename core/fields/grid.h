// A regular 3D grid of samples (a volume) as a field: tricubic Catmull–Rom
// or trilinear interpolation with analytic gradients.
//
// Grid: sample (i, j, k) sits at origin + (i*dx, j*dy, k*dz), 0 <= i < nx,
// 0 <= j < ny, 0 <= k < nz, stored x fastest: values[i + nx*(j + ny*k)].
// Every dim must be >= 2 (a cell needs two samples per axis); the spacing
// must be > 0 and finite per axis.
//
// Tricubic interpolation is the tensor product of 1D Catmull–Rom splines:
// it interpolates the samples, is C1, and reproduces every polynomial of
// degree <= 2 in each variable (so any quadratic) exactly. Catmull–Rom was
// chosen over the cubic B-spline because the isoline should pass through the
// data; its price is a bounded overshoot between samples (range() accounts
// for it). The stencil needs one sample beyond each end of an axis; those are
// extrapolated quadratically (f[-1] = 3 f[0] - 3 f[1] + f[2]), linearly on an
// axis of 2 samples, so quadratics are reproduced up to the grid boundary.
// Trilinear interpolation is C0 and reproduces trilinear functions.
//
// Points outside the grid box [origin, origin + (dims - 1) * spacing]
// (GridOptions::outside):
//  - clamp (default): the value of the nearest point of the box; gradient
//    components along clamped axes are 0 (the derivative of the clamped field).
//  - nan: value and gradient NaN, so the core skips the faces they touch.
// A point with a NaN coordinate gets NaN. No read ever leaves the array.
//
// File formats (read_grid picks by extension):
//  - ".nrrd" / ".nhdr": NRRD with `encoding: raw`, `type: float` (or double,
//    converted to float), `dimension: 3`, `sizes`, `endian: little` (needed
//    for multi-byte types), optional `space origin: (x,y,z)` and either
//    `space directions: (dx,0,0) (0,dy,0) (0,0,dz)` (axis-aligned only) or
//    `spacings: dx dy dz`; data attached after the blank line or in
//    `data file:` (relative to the header), optional `byte skip:` >= 0.
//  - anything else: the isoslice grid header, a text file of lines
//        # comment
//        dims NX NY NZ
//        origin X Y Z            (optional, default 0 0 0)
//        spacing DX DY DZ
//        data FILE.raw           (path relative to the header's directory)
//    keys in any order, each once; FILE holds NX*NY*NZ raw little-endian
//    float32 values, x fastest, nothing else.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/field.h"
#include "core/vec.h"

namespace isoslice {

/// Samples on a regular grid, x fastest.
struct Grid3 {
  Vec3 origin;                        ///< Position of sample (0, 0, 0).
  Vec3 spacing{1, 1, 1};              ///< Distance between samples per axis (> 0).
  std::array<size_t, 3> dims{0, 0, 0};  ///< nx, ny, nz (each >= 2).
  std::vector<float> values;          ///< nx*ny*nz samples, values[i + nx*(j + ny*k)].

  /// Position of sample (i, j, k).
  Vec3 position(size_t i, size_t j, size_t k) const {
    return {origin.x + i * spacing.x, origin.y + j * spacing.y, origin.z + k * spacing.z};
  }
  /// The grid box: origin to the last sample.
  Box3 box() const {
    return {origin, position(dims[0] - 1, dims[1] - 1, dims[2] - 1)};
  }
};

/// Throws InvalidInput unless the grid is usable: every dim >= 2 ("grid: dims
/// 0 x 4 x 4, each must be >= 2"), product not overflowing, spacing > 0 and
/// finite, origin finite, values.size() == nx*ny*nz, every value finite
/// ("grid: value 17 (i=1, j=2, k=0) is NaN").
void validate_grid(const Grid3& grid);

struct GridOptions {
  enum class Interpolation {
    tricubic,   ///< Catmull–Rom, C1, interpolating, exact for quadratics.
    trilinear,  ///< C0, exact for trilinear functions.
  };
  enum class Outside {
    clamp,  ///< Value of the nearest point of the grid box.
    nan,    ///< NaN: the core skips the faces touching such points.
  };
  Interpolation interpolation = Interpolation::tricubic;
  Outside outside = Outside::clamp;
  std::string name;  ///< Optional name for description(), e.g. the file.
};

/// A field interpolating a Grid3 (moved in and owned). Thread-safe for
/// concurrent const calls.
class GridField : public Field {
 public:
  /// Throws InvalidInput as validate_grid.
  explicit GridField(Grid3 grid, const GridOptions& opts = {});

  /// Value and gradient at each point; `faces` is ignored (may be empty).
  /// Throws InvalidInput if the span sizes disagree.
  void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> gradients) const override;
  /// Conservative bound over the box. Trilinear: min/max of the samples of
  /// the cells the box meets (exact hull). Tricubic: the min/max m, M of the
  /// samples in the stencils of those cells, widened by 0.477 (M - m), the
  /// largest overshoot of the tensor Catmull–Rom weights (their negative
  /// parts sum to at most ((5/4)^3 - 1) / 2 per point). The box is clamped
  /// to the grid box under Outside::clamp; under Outside::nan only its part
  /// inside the grid counts, and nullopt is returned if there is none (f is
  /// NaN on all of it). nullopt for a box with NaN or inverted bounds.
  std::optional<Interval> range(const Box3& box) const override;
  /// "grid NXxNYxNZ (tricubic, clamp)" or with the name.
  std::string description() const override;

  const Grid3& grid() const { return grid_; }
  const GridOptions& options() const { return opts_; }

 private:
  Grid3 grid_;
  GridOptions opts_;
  float min_ = 0, max_ = 0;  // over all samples
};

/// Reads a grid from an isoslice grid header or a NRRD file (see the file
/// comment) and validates it. Throws IoError if a file cannot be opened or
/// read (including a missing data file), InvalidInput for a malformed header
/// (with its line number), unsupported NRRD fields, a data size mismatch
/// ("grid data 'v.raw': expected 256 bytes (4 x 4 x 4 float32), got 252") or
/// invalid contents (validate_grid).
Grid3 read_grid(const std::string& path);

/// Writes `header_path` (isoslice grid header) and the raw float32 data next
/// to it as `data_name` (relative to the header's directory; default: the
/// header's file name with ".raw"). Throws InvalidInput as validate_grid,
/// IoError if a file cannot be written.
void write_grid(const std::string& header_path, const Grid3& grid,
                const std::string& data_name = "");

}  // namespace isoslice
