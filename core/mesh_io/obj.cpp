// OBJ reader and writer.
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "core/mesh_io/formats.h"

namespace isoslice::mesh_io_detail {
namespace {

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();

/// Parses one OBJ face corner "v", "v/vt", "v//vn" or "v/vt/vn"; a missing
/// part is 0. Returns false if the text is not a corner.
bool parse_obj_corner(const char*& p, const char* end, int64_t& v, int64_t& vt, int64_t& vn) {
  vt = vn = 0;
  const char* q = parse_int(p, end, v);
  if (q == nullptr) return false;
  if (q < end && *q == '/') {
    ++q;
    if (q < end && *q != '/') {
      q = parse_int(q, end, vt);
      if (q == nullptr) return false;
    }
    if (q < end && *q == '/') {
      ++q;
      q = parse_int(q, end, vn);
      if (q == nullptr) return false;
    }
  }
  if (q < end && !is_space(*q) && *q != '#') return false;
  p = q;
  return true;
}

}  // namespace

TriangleMesh parse_obj(std::string_view data, const std::string& name) {
  TextCursor in(data, name);
  TriangleMesh mesh;
  std::vector<double> vn_list, vt_list;         // as listed in the file
  std::vector<uint32_t> vn_of_vertex, vt_of_vertex;  // first reference per vertex
  bool any_color = false;
  size_t num_faces = 0;
  std::vector<uint32_t> poly;
  mesh.positions.reserve(std::min<size_t>(data.size() / 6 * 3, 3u << 20));
  mesh.triangles.reserve(std::min<size_t>(data.size() / 6 * 3, 6u << 20));

  // Resolves a 1-based or negative (relative) OBJ index against `count`.
  auto resolve = [&](int64_t idx, size_t count, const char* what) -> uint32_t {
    int64_t r = idx > 0 ? idx - 1 : static_cast<int64_t>(count) + idx;
    if (idx == 0 || r < 0 || static_cast<uint64_t>(r) >= count)
      in.fail_here("face " + std::to_string(num_faces) + " references " + what + " " +
                   std::to_string(idx) + " of " + std::to_string(count));
    return static_cast<uint32_t>(r);
  };

  while (!in.at_end()) {
    if (in.at_eol()) {
      in.next_line();
      continue;
    }
    std::string_view key = in.token();
    if (key == "v") {
      size_t vi = mesh.num_vertices();
      double vals[8];
      int n = 0;
      double x;
      while (in.number_on_line(x)) {
        if (n == 8) in.fail_here("vertex " + std::to_string(vi) + " has more than 7 values");
        vals[n++] = x;
      }
      if (!in.at_eol())
        in.fail_here("vertex " + std::to_string(vi) + ": bad number " + quoted(in.peek_token()));
      if (n < 3)
        in.fail_here("vertex " + std::to_string(vi) + " has " + std::to_string(n) +
                     " coordinates (expected 3)");
      check_finite(in, vi, vals);
      check_vertex_count(name, vi + 1);
      mesh.positions.insert(mesh.positions.end(), vals, vals + 3);
      // "v x y z r g b [a]" is the common vertex-colour extension; a 4th
      // value alone is the rational weight w, which we ignore.
      if (n >= 6) {
        if (!any_color) {
          any_color = true;
          mesh.colors.assign(4 * vi, 1.0f);
        }
        for (int k = 3; k < 6; ++k) mesh.colors.push_back(static_cast<float>(vals[k]));
        mesh.colors.push_back(n >= 7 ? static_cast<float>(vals[6]) : 1.0f);
      } else if (any_color) {
        mesh.colors.insert(mesh.colors.end(), 4, 1.0f);
      }
    } else if (key == "vn") {
      double nv[3];
      for (double& c : nv)
        if (!in.number_on_line(c)) in.fail_here("normal needs 3 numbers");
      vn_list.insert(vn_list.end(), nv, nv + 3);
    } else if (key == "vt") {
      double t[3] = {0, 0, 0};
      if (!in.number_on_line(t[0])) in.fail_here("texture coordinate needs a number");
      if (in.number_on_line(t[1])) (void)in.number_on_line(t[2]);
      vt_list.push_back(t[0]);
      vt_list.push_back(t[1]);
    } else if (key == "f") {
      poly.clear();
      while (!in.at_eol()) {
        const char* p = in.pos();
        int64_t v, vt, vn;
        if (!parse_obj_corner(p, in.end(), v, vt, vn))
          in.fail_here("face " + std::to_string(num_faces) + ": bad vertex reference " +
                       quoted(in.peek_token()));
        in.set_pos(p);
        uint32_t vid = resolve(v, mesh.num_vertices(), "vertex");
        if (vt != 0) {
          uint32_t t = resolve(vt, vt_list.size() / 2, "texture coordinate");
          if (vt_of_vertex.size() <= vid) vt_of_vertex.resize(mesh.num_vertices(), kNone);
          if (vt_of_vertex[vid] == kNone) vt_of_vertex[vid] = t;
        }
        if (vn != 0) {
          uint32_t t = resolve(vn, vn_list.size() / 3, "normal");
          if (vn_of_vertex.size() <= vid) vn_of_vertex.resize(mesh.num_vertices(), kNone);
          if (vn_of_vertex[vid] == kNone) vn_of_vertex[vid] = t;
        }
        poly.push_back(vid);
      }
      if (poly.size() < 3)
        in.fail_here("face " + std::to_string(num_faces) + " has " + std::to_string(poly.size()) +
                     " vertices (at least 3 needed)");
      append_fan(mesh.triangles, poly);
      ++num_faces;
    }
    // Everything else (o, g, s, usemtl, mtllib, l, p, curves...) carries
    // nothing we keep.
    in.next_line();
  }

  const size_t nv = mesh.num_vertices();
  // OBJ indexes normals and UVs per face corner; our mesh has them per vertex.
  // We keep vertex ids as in the file and take each vertex's first referenced
  // normal/UV (a UV seam therefore keeps one side's UVs). Without corner
  // references, a list exactly as long as the vertex list is taken in order.
  if (!vn_of_vertex.empty()) {
    mesh.normals.assign(3 * nv, 0.0);
    for (size_t v = 0; v < vn_of_vertex.size(); ++v)
      if (vn_of_vertex[v] != kNone)
        std::copy_n(&vn_list[3 * size_t{vn_of_vertex[v]}], 3, &mesh.normals[3 * v]);
  } else if (nv > 0 && vn_list.size() == 3 * nv) {
    mesh.normals = std::move(vn_list);
  }
  if (!vt_of_vertex.empty()) {
    mesh.uvs.assign(2 * nv, 0.0);
    for (size_t v = 0; v < vt_of_vertex.size(); ++v)
      if (vt_of_vertex[v] != kNone)
        std::copy_n(&vt_list[2 * size_t{vt_of_vertex[v]}], 2, &mesh.uvs[2 * v]);
  } else if (nv > 0 && vt_list.size() == 2 * nv) {
    mesh.uvs = std::move(vt_list);
  }
  return mesh;
}

void emit_obj(const TriangleMesh& m, const MeshWriteOptions& opts, OutBuffer& out) {
  const size_t nv = m.num_vertices();
  const bool n = !m.normals.empty(), t = !m.uvs.empty(), c = !m.colors.empty();
  out.put("# isoslice\n");
  for (size_t v = 0; v < nv; ++v) {
    out.put("v");
    for (int k = 0; k < 3; ++k) out.put(' '), out.num(m.positions[3 * v + k]);
    if (c)  // common extension "v x y z r g b a"
      for (int k = 0; k < 4; ++k) out.put(' '), out.num(m.colors[4 * v + k]);
    out.put('\n');
  }
  if (t)
    for (size_t v = 0; v < nv; ++v) {
      out.put("vt "), out.num(m.uvs[2 * v]), out.put(' '), out.num(m.uvs[2 * v + 1]), out.put('\n');
    }
  if (n)
    for (size_t v = 0; v < nv; ++v) {
      out.put("vn");
      for (int k = 0; k < 3; ++k) out.put(' '), out.num(m.normals[3 * v + k]);
      out.put('\n');
    }
  // Attributes are per vertex, so a corner's v, vt and vn indices coincide.
  const std::span<const uint32_t> labels = opts.face_labels;
  for (size_t f = 0; f < m.num_faces(); ++f) {
    if (!labels.empty() && (f == 0 || labels[f] != labels[f - 1])) {
      out.put("g "), out.put(opts.face_label_name), out.put('_'), out.num(uint64_t{labels[f]});
      out.put('\n');
    }
    out.put('f');
    for (int k = 0; k < 3; ++k) {
      uint64_t i = uint64_t{m.corner(f, k)} + 1;
      out.put(' '), out.num(i);
      if (t && n) out.put('/'), out.num(i), out.put('/'), out.num(i);
      else if (t) out.put('/'), out.num(i);
      else if (n) out.put("//"), out.num(i);
    }
    out.put('\n');
  }
}

}  // namespace isoslice::mesh_io_detail
