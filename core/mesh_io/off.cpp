// OFF (Geomview): [ST][C][N]OFF, then "V F E", vertex lines
// "x y z [nx ny nz] [r g b [a]] [s t]", face lines "n i0 ... [colour]".
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/mesh_io/formats.h"

namespace isoslice::mesh_io_detail {

TriangleMesh parse_off(std::string_view data, const std::string& name) {
  TextCursor in(data, name);
  bool has_st = false, has_c = false, has_n = false;
  in.skip_space_and_comments();
  if (in.at_end()) fail(name, 0, "no OFF header");
  {
    std::string_view key = in.peek_token();
    double dummy;
    // The keyword is optional in Geomview's spec: a file may start with counts.
    const char* key_end = key.data() + key.size();
    if (parse_double(key.data(), key_end, dummy) != key_end) {
      key = in.token();
      std::string_view k = key;
      if (k.substr(0, 2) == "ST") has_st = true, k.remove_prefix(2);
      if (k.substr(0, 1) == "C") has_c = true, k.remove_prefix(1);
      if (k.substr(0, 1) == "N") has_n = true, k.remove_prefix(1);
      if (k.substr(0, 1) == "4" || k.substr(0, 1) == "n")
        in.fail_here("unsupported OFF variant " + quoted(key) + " (only 3D OFF is read)");
      if (k != "OFF") in.fail_here("expected an OFF header, found " + quoted(key));
      if (!in.at_eol() && in.peek_token() == "BINARY") in.fail_here("binary OFF is not supported");
    }
  }
  int64_t nv = in.integer("vertex count");
  int64_t nf = in.integer("face count");
  if (nv < 0 || nf < 0) in.fail_here("negative vertex or face count");
  check_vertex_count(name, static_cast<uint64_t>(nv));
  in.next_line();  // the edge count, if any, is unused

  TriangleMesh mesh;
  // A vertex line takes at least 6 bytes, a face line at least 8.
  mesh.positions.reserve(3 * std::min<size_t>(static_cast<size_t>(nv), in.remaining() / 6));
  mesh.triangles.reserve(3 * std::min<size_t>(static_cast<size_t>(nf), in.remaining() / 8));
  if (has_n) mesh.normals.reserve(mesh.positions.capacity());
  if (has_c) mesh.colors.reserve(mesh.positions.capacity() / 3 * 4);
  if (has_st) mesh.uvs.reserve(mesh.positions.capacity() / 3 * 2);

  const int base = 3 + (has_n ? 3 : 0) + (has_st ? 2 : 0);
  for (int64_t v = 0; v < nv; ++v) {
    in.skip_space_and_comments();
    if (in.at_end())
      fail(name, 0, "truncated: header declares " + std::to_string(nv) + " vertices, file has " +
                        std::to_string(v));
    double vals[16];
    int n = 0;
    double x;
    while (n < 16 && in.number_on_line(x)) vals[n++] = x;
    if (!in.at_eol()) in.fail_here("vertex " + std::to_string(v) + ": bad number " + quoted(in.peek_token()));
    if (n < base)
      in.fail_here("vertex " + std::to_string(v) + " has " + std::to_string(n) + " values (expected " +
                   std::to_string(base) + (has_c ? " plus a colour" : "") + ")");
    check_finite(in, static_cast<size_t>(v), vals);
    mesh.positions.insert(mesh.positions.end(), vals, vals + 3);
    int at = 3;
    if (has_n) {
      mesh.normals.insert(mesh.normals.end(), vals + 3, vals + 6);
      at = 6;
    }
    if (has_c) {
      int nc = n - base;
      if (nc != 3 && nc != 4)
        in.fail_here("vertex " + std::to_string(v) + ": expected an RGB or RGBA colour, found " +
                     std::to_string(nc) + " values");
      float c[4] = {1, 1, 1, 1};
      bool bytes = false;  // colours are either in [0,1] or integers in [0,255]
      for (int k = 0; k < nc; ++k) bytes |= vals[at + k] > 1.0;
      for (int k = 0; k < nc; ++k)
        c[k] = static_cast<float>(bytes ? vals[at + k] / 255.0 : vals[at + k]);
      if (bytes && nc == 3) c[3] = 1.0f;
      mesh.colors.insert(mesh.colors.end(), c, c + 4);
      at += nc;
    }
    if (has_st) mesh.uvs.insert(mesh.uvs.end(), vals + at, vals + at + 2);
    in.next_line();
  }

  std::vector<uint32_t> poly;
  for (int64_t f = 0; f < nf; ++f) {
    in.skip_space_and_comments();
    if (in.at_end())
      fail(name, 0, "truncated: header declares " + std::to_string(nf) + " faces, file has " +
                        std::to_string(f));
    int64_t n;
    if (!in.integer_on_line(n))
      in.fail_here("face " + std::to_string(f) + ": expected a vertex count, found " + quoted(in.peek_token()));
    if (n < 3)
      in.fail_here("face " + std::to_string(f) + " has " + std::to_string(n) +
                   " vertices (at least 3 needed)");
    poly.clear();
    for (int64_t k = 0; k < n; ++k) {
      int64_t idx;
      if (!in.integer_on_line(idx)) {
        if (in.at_eol())
          in.fail_here("face " + std::to_string(f) + " declares " + std::to_string(n) +
                       " vertices but lists " + std::to_string(k));
        in.fail_here("face " + std::to_string(f) + ": bad vertex index " + quoted(in.peek_token()));
      }
      if (idx < 0 || idx >= nv)
        in.fail_here("face " + std::to_string(f) + " references vertex " + std::to_string(idx) +
                     " of " + std::to_string(nv));
      poly.push_back(static_cast<uint32_t>(idx));
    }
    append_fan(mesh.triangles, poly);
    in.next_line();  // optional face colour
  }
  return mesh;
}

void emit_off(const TriangleMesh& m, OutBuffer& out) {
  const size_t nv = m.num_vertices();
  const bool n = !m.normals.empty(), t = !m.uvs.empty(), c = !m.colors.empty();
  out.put(t ? "ST" : ""), out.put(c ? "C" : ""), out.put(n ? "N" : ""), out.put("OFF\n");
  out.num(uint64_t{nv}), out.put(' '), out.num(uint64_t{m.num_faces()}), out.put(" 0\n");
  for (size_t v = 0; v < nv; ++v) {
    for (int k = 0; k < 3; ++k) out.put(k ? " " : ""), out.num(m.positions[3 * v + k]);
    if (n)
      for (int k = 0; k < 3; ++k) out.put(' '), out.num(m.normals[3 * v + k]);
    if (c)  // as floats in [0,1]; the reader only rescales values above 1
      for (int k = 0; k < 4; ++k) out.put(' '), out.num(std::clamp(m.colors[4 * v + k], 0.0f, 1.0f));
    if (t)
      for (int k = 0; k < 2; ++k) out.put(' '), out.num(m.uvs[2 * v + k]);
    out.put('\n');
  }
  for (size_t f = 0; f < m.num_faces(); ++f) {
    out.put('3');
    for (int k = 0; k < 3; ++k) out.put(' '), out.num(uint64_t{m.corner(f, k)});
    out.put('\n');
  }
}

}  // namespace isoslice::mesh_io_detail
