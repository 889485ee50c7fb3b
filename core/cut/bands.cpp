// Stage 3 of the cut (core/cut/context.h): the band of each region, the
// blocks of faces merged into global vertex ids, and the band meshes with
// their attributes.
#include <cmath>
#include <type_traits>

#include "core/cut/context.h"

namespace isoslice::cut_detail {
namespace {

// Sine of a triangle's smallest angle (the one opposite its shortest side,
// never above 60 degrees, so the sine orders angles): 2 * area / (b * c)
// with b, c the two longer sides. One cross product instead of three atan2.
double triangle_min_angle_sine(Vec3 a, Vec3 b, Vec3 c) {
  const double ab = norm2(b - a), bc = norm2(c - b), ca = norm2(a - c);
  const double shortest = std::min({ab, bc, ca});
  if (!(shortest > 0)) return 0;
  const double longer_product = std::sqrt(ab * bc * ca / shortest);
  if (!(longer_product > 0)) return 0;
  return std::min(1.0, norm(cross(b - a, c - a)) / longer_product);
}

}  // namespace

// From the orientation of the pieces that bound each region, checked (or,
// where no piece bounds it, decided) by f at its probe point. Per block, so
// the probes stay small and are evaluated in parallel.
void decide_bands(const CutContext& cx, const Field& field, FaceBlock& blk) {
  const CutOptions& opts = cx.opts;
  auto band_of_value = [&](double f) { return cx.band_of_value(f); };
  std::vector<Vec3> pts;
  std::vector<uint32_t> faces, which;
  std::vector<double> vals;
  std::vector<Vec3> grads;
  for (uint32_t r = 0; r < blk.regions.size(); ++r) {
    Region& reg = blk.regions[r];
    if (reg.orient_band >= 0 && !reg.conflict) reg.band = reg.orient_band;
    if (reg.orient_band < 0 || reg.conflict || opts.check_with_field) {
      pts.push_back(reg.probe);
      faces.push_back(reg.face);
      which.push_back(r);
    }
  }
  vals.resize(pts.size());
  grads.resize(pts.size());
  field.evaluate(pts, faces, vals, grads);
  for (size_t i = 0; i < which.size(); ++i) {
    Region& reg = blk.regions[which[i]];
    if (!std::isfinite(vals[i])) continue;
    const int fb = band_of_value(vals[i]);
    if (reg.band < 0) reg.band = fb;
    else if (reg.band != fb) ++blk.stats.band_mismatches;
  }
}

void merge_blocks(CutContext& cx, std::vector<FaceBlock>& blocks, CutResult::Stats& stats) {
  const size_t nv = cx.nv;
  const uint32_t base_ng = cx.base_ng;
  std::vector<Vec3>& extra_pos = cx.extra_pos;
  std::vector<Recipe>& extra_recipe = cx.extra_recipe;
  // The blocks stay where they are (copying them into one array would cost
  // more than the rest of the cut for one isovalue): their new-vertex ids are
  // shifted in place to global ones, and only the new vertices, few, are
  // appended to the extra vertices.
  size_t num_new = 0;
  for (const FaceBlock& blk : blocks) {
    if (blk.error) std::rethrow_exception(blk.error);
    num_new += blk.new_pos.size();
  }
  extra_pos.reserve(extra_pos.size() + num_new);
  extra_recipe.reserve(extra_recipe.size() + num_new);
  for (FaceBlock& blk : blocks) {
    const uint32_t vertex_offset = uint32_t(nv + extra_pos.size()) - base_ng;
    if (vertex_offset != 0)
      for (OutTriangle& t : blk.tris)
        for (uint32_t& g : t.g)
          if (g >= base_ng) g += vertex_offset;
    extra_pos.insert(extra_pos.end(), blk.new_pos.begin(), blk.new_pos.end());
    extra_recipe.insert(extra_recipe.end(), blk.new_recipe.begin(), blk.new_recipe.end());
    std::vector<Vec3>().swap(blk.new_pos);
    std::vector<Recipe>().swap(blk.new_recipe);
    const CutResult::Stats& bs = blk.stats;
    stats.skipped_faces += bs.skipped_faces;
    stats.cut_faces += bs.cut_faces;
    stats.regions += bs.regions;
    stats.constraint_vertices += bs.constraint_vertices;
    stats.steiner_points += bs.steiner_points;
    stats.failed_faces += bs.failed_faces;
    stats.reference_frame_faces += bs.reference_frame_faces;
    stats.band_mismatches += bs.band_mismatches;
  }
}

void assemble_bands(const CutContext& cx, const std::vector<FaceBlock>& blocks, CutResult& out) {
  const TriangleMesh& mesh = cx.mesh;
  const size_t nv = cx.nv;
  const std::vector<double>& sorted = cx.sorted;
  const size_t num_bands = sorted.size() + 1;
  const std::vector<Vec3>& extra_pos = cx.extra_pos;
  const std::vector<Recipe>& extra_recipe = cx.extra_recipe;
  auto output_position = [&](uint32_t g) { return cx.output_position(g); };
  out.sorted_isovalues = sorted;
  out.bands.resize(num_bands);
  out.band_original_vertex.resize(num_bands);
  const size_t ng = nv + extra_pos.size();
  std::vector<uint32_t> local(ng, kNoFace);
  std::vector<std::vector<const OutTriangle*>> band_tris(num_bands);
  {
    std::vector<size_t> band_size(num_bands, 0);
    for (const FaceBlock& blk : blocks)
      for (const OutTriangle& t : blk.tris) {
        const int b = blk.regions[t.region].band;
        if (b >= 0) ++band_size[b];
        else ++out.stats.skipped_faces;
      }
    for (size_t b = 0; b < num_bands; ++b) band_tris[b].reserve(band_size[b]);
    for (const FaceBlock& blk : blocks)
      for (const OutTriangle& t : blk.tris)
        if (const int b = blk.regions[t.region].band; b >= 0) band_tris[b].push_back(&t);
  }
  double min_angle_sine = 1;
  for (size_t b = 0; b < num_bands; ++b) {
    TriangleMesh& m = out.bands[b];
    std::vector<uint32_t>& orig = out.band_original_vertex[b];
    // The band's vertices in increasing global id: mark, then one scan
    // (cheaper than sorting them).
    size_t num_used = 0;
    for (const OutTriangle* t : band_tris[b])
      for (uint32_t g : t->g)
        if (local[g] == kNoFace) local[g] = 0, ++num_used;
    std::vector<uint32_t> used;
    used.reserve(num_used);
    for (uint32_t g = 0; g < ng; ++g)
      if (local[g] != kNoFace) {
        local[g] = uint32_t(used.size());
        used.push_back(g);
      }
    orig.reserve(used.size());
    m.positions.reserve(3 * used.size());
    for (uint32_t g : used) {
      const Vec3 x = output_position(g);
      m.positions.insert(m.positions.end(), {x.x, x.y, x.z});
      orig.push_back(g < nv ? g : kNoFace);
    }
    auto interp = [&](const auto& src, int dim, auto& dst) {
      if (src.empty()) return;
      dst.reserve(dim * used.size());
      for (uint32_t g : used) {
        if (g < nv) {  // an input vertex keeps its attributes
          for (int d = 0; d < dim; ++d) dst.push_back(src[size_t(dim) * g + d]);
          continue;
        }
        const Recipe& r = extra_recipe[g - nv];
        for (int d = 0; d < dim; ++d) {
          double s = 0;
          for (int k = 0; k < 3; ++k)
            if (r.v[k] != kNoFace && r.w[k] != 0) s += r.w[k] * double(src[size_t(dim) * r.v[k] + d]);
          dst.push_back(static_cast<typename std::decay_t<decltype(dst)>::value_type>(s));
        }
      }
    };
    interp(mesh.normals, 3, m.normals);
    for (size_t j = 0; j < used.size() && !m.normals.empty(); ++j) {
      if (used[j] < nv) continue;
      double* n = &m.normals[3 * j];
      double l = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      if (l > 0) n[0] /= l, n[1] /= l, n[2] /= l;
    }
    interp(mesh.uvs, 2, m.uvs);
    interp(mesh.colors, 4, m.colors);
    m.triangles.reserve(3 * band_tris[b].size());
    for (const OutTriangle* t : band_tris[b]) {
      const auto& g = t->g;
      m.triangles.insert(m.triangles.end(), {local[g[0]], local[g[1]], local[g[2]]});
      min_angle_sine =
          std::min(min_angle_sine, triangle_min_angle_sine(output_position(g[0]), output_position(g[1]),
                                                      output_position(g[2])));
    }
    for (uint32_t g : used) local[g] = kNoFace;
    out.stats.faces_out += m.num_faces();
    out.stats.area_out += surface_area(m);
  }
  out.stats.min_angle_degrees =
      out.stats.faces_out ? std::asin(min_angle_sine) * 180 / M_PI : 0;
  out.stats.area_in = surface_area(mesh);
}

}  // namespace isoslice::cut_detail
