// STL reader (ASCII and binary) and writer.
#include <cstdint>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "core/mesh_io/formats.h"

namespace isoslice::mesh_io_detail {
namespace {

/// STL stores three corners per facet with no sharing. We merge corners whose
/// positions are exactly equal (bitwise after mapping -0 to +0), numbering the
/// vertices in order of first appearance, so that neighbouring facets share
/// edges. Nearly-equal positions are not merged.
TriangleMesh merge_stl_corners(const std::vector<double>& corners) {
  struct Key {
    double x, y, z;
    bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
  };
  struct Hash {
    size_t operator()(const Key& k) const {
      uint64_t h = 0x9e3779b97f4a7c15ull;
      for (double d : {k.x, k.y, k.z}) {
        h ^= std::bit_cast<uint64_t>(d) + 0x9e3779b97f4a7c15ull + (h << 6) + (h >> 2);
        h *= 0xff51afd7ed558ccdull;
      }
      return static_cast<size_t>(h ^ (h >> 32));
    }
  };
  TriangleMesh mesh;
  const size_t n = corners.size() / 3;
  std::unordered_map<Key, uint32_t, Hash> ids;
  ids.reserve(n / 2 + 1);
  mesh.triangles.reserve(n);
  for (size_t c = 0; c < n; ++c) {
    // +0.0 turns -0.0 into +0.0 so both land on one vertex.
    Key k{corners[3 * c] + 0.0, corners[3 * c + 1] + 0.0, corners[3 * c + 2] + 0.0};
    auto [it, inserted] = ids.try_emplace(k, static_cast<uint32_t>(mesh.num_vertices()));
    if (inserted) mesh.positions.insert(mesh.positions.end(), {k.x, k.y, k.z});
    mesh.triangles.push_back(it->second);
  }
  return mesh;
}

void check_stl_corner(const std::string& name, size_t line, size_t facet, const double* p) {
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(p[k]))
      fail(name, line, "facet " + std::to_string(facet) + " has a vertex with a non-finite coordinate");
}

TriangleMesh parse_stl_ascii(std::string_view data, const std::string& name) {
  TextCursor in(data, name);
  std::vector<double> corners;
  corners.reserve(std::min<size_t>(data.size() / 20 * 3, 9u << 20));
  std::vector<double> poly;
  size_t facet = 0;
  bool in_loop = false;
  for (;;) {
    std::string_view tok = in.next_token();
    if (tok.empty()) break;
    if (tok == "solid" || tok == "endsolid") {
      in.next_line();  // the solid's name
    } else if (tok == "facet") {
      if (in.next_token() != "normal") in.fail_here("expected 'normal' after 'facet'");
      for (int k = 0; k < 3; ++k) (void)in.number("facet normal");  // recomputed from winding
    } else if (tok == "outer") {
      if (in.next_token() != "loop") in.fail_here("expected 'loop' after 'outer'");
      in_loop = true;
      poly.clear();
    } else if (tok == "vertex") {
      if (!in_loop) in.fail_here("'vertex' outside 'outer loop'");
      double p[3];
      for (double& c : p) c = in.number("vertex coordinate");
      check_stl_corner(name, in.line(), facet, p);
      poly.insert(poly.end(), p, p + 3);
    } else if (tok == "endloop") {
      size_t n = poly.size() / 3;
      if (n < 3)
        in.fail_here("facet " + std::to_string(facet) + " has " + std::to_string(n) +
                     " vertices (at least 3 needed)");
      for (size_t i = 1; i + 1 < n; ++i)
        for (size_t c : {size_t{0}, i, i + 1}) corners.insert(corners.end(), &poly[3 * c], &poly[3 * c] + 3);
      in_loop = false;
      ++facet;
    } else if (tok == "endfacet") {
      // nothing
    } else {
      in.fail_here("unexpected " + quoted(tok) + " in ASCII STL");
    }
  }
  if (in_loop) fail(name, 0, "truncated: file ends inside facet " + std::to_string(facet));
  return merge_stl_corners(corners);
}

TriangleMesh parse_stl_binary(std::string_view data, const std::string& name) {
  if (data.size() < 84) fail(name, 0, "truncated: binary STL shorter than its 84-byte header");
  uint32_t n;
  std::memcpy(&n, data.data() + 80, 4);
  if constexpr (std::endian::native == std::endian::big) n = __builtin_bswap32(n);
  uint64_t room = (data.size() - 84) / 50;
  if (n > room)
    fail(name, 0, "truncated: header declares " + std::to_string(n) + " triangles, file has room for " +
                      std::to_string(room));
  std::vector<double> corners;
  corners.reserve(9 * size_t{n});
  const char* p = data.data() + 84;
  for (uint32_t t = 0; t < n; ++t, p += 50) {
    for (int c = 0; c < 3; ++c) {
      double xyz[3];
      for (int k = 0; k < 3; ++k) {
        unsigned char b[4];
        std::memcpy(b, p + 12 + 12 * c + 4 * k, 4);
        if constexpr (std::endian::native == std::endian::big) std::reverse(b, b + 4);
        float f;
        std::memcpy(&f, b, 4);
        xyz[k] = f;
      }
      check_stl_corner(name, 0, t, xyz);
      corners.insert(corners.end(), xyz, xyz + 3);
    }
  }
  return merge_stl_corners(corners);
}

}  // namespace

TriangleMesh parse_stl(std::string_view data, const std::string& name) {
  // Binary files may also start with "solid", so the size check decides first.
  if (data.size() >= 84) {
    uint32_t n;
    std::memcpy(&n, data.data() + 80, 4);
    if constexpr (std::endian::native == std::endian::big) n = __builtin_bswap32(n);
    if (84 + 50 * uint64_t{n} == data.size()) return parse_stl_binary(data, name);
  }
  size_t i = 0;
  while (i < data.size() && is_space(data[i])) ++i;
  if (data.substr(i, 5) == "solid") return parse_stl_ascii(data, name);
  return parse_stl_binary(data, name);
}

void emit_stl(const TriangleMesh& m, OutBuffer& out) {
  std::string header = "isoslice binary STL";
  header.resize(80, ' ');
  out.put(header);
  if (m.num_faces() > std::numeric_limits<uint32_t>::max()) throw InvalidInput("too many faces for STL");
  out.raw_le(static_cast<uint32_t>(m.num_faces()));
  for (size_t f = 0; f < m.num_faces(); ++f) {
    Vec3 a = face_area_vector(m, f);
    double len = norm(a);
    Vec3 nrm = len > 0 ? (1.0 / len) * a : Vec3{};
    for (double d : {nrm.x, nrm.y, nrm.z}) out.raw_le(static_cast<float>(d));
    for (int k = 0; k < 3; ++k)
      for (int j = 0; j < 3; ++j) out.raw_le(static_cast<float>(m.positions[3 * size_t{m.corner(f, k)} + j]));
    out.raw_le(uint16_t{0});
  }
}

}  // namespace isoslice::mesh_io_detail
