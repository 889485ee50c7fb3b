// Mesh readers and writers. The readers are our own, not OpenMesh's: OpenMesh
// reads coordinates as float and its OBJ reader drops faces that repeat a
// vertex (and its PolyMesh import drops non-manifold faces), while we must keep
// every face, in file order, with bit-exact double coordinates.
//
// Every reader parses the whole file from memory. Text formats use a small
// hand-rolled cursor with std::from_chars (no iostreams), which keeps a 1M-face
// OBJ/OFF well under a second. Counts in headers are never trusted for
// allocation: reservations are capped by what the remaining bytes could hold.
#include "core/mesh_io.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <sys/stat.h>

#include "core/errors.h"

namespace isoslice {
namespace {

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();
// Largest vertex count we accept: ids must fit in uint32 with kNone spare.
constexpr uint64_t kMaxVertices = std::numeric_limits<uint32_t>::max() - 1;

[[noreturn]] void fail(const std::string& name, size_t line, const std::string& what) {
  if (line != 0) throw InvalidInput(name + ":" + std::to_string(line) + ": " + what);
  throw InvalidInput(name + ": " + what);
}

std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return r;
}

/// Lower-case extension without the dot ("" if none).
std::string extension_of(std::string_view path) {
  size_t slash = path.find_last_of('/');
  size_t dot = path.find_last_of('.');
  if (dot == std::string_view::npos || (slash != std::string_view::npos && dot < slash)) return "";
  return lower(path.substr(dot + 1));
}

std::string quoted(std::string_view s) {
  // Keep hostile tokens short and printable in messages.
  std::string r = "'";
  for (char c : s.substr(0, 40)) r += (c >= 32 && c < 127) ? c : '?';
  if (s.size() > 40) r += "...";
  return r + "'";
}

/// Fan-triangulates `poly` (already validated: size >= 3) into `tris`.
void append_fan(std::vector<uint32_t>& tris, const std::vector<uint32_t>& poly) {
  for (size_t i = 1; i + 1 < poly.size(); ++i) {
    tris.push_back(poly[0]);
    tris.push_back(poly[i]);
    tris.push_back(poly[i + 1]);
  }
}

// ---------------------------------------------------------------------------
// Number parsing shared by the text formats.

bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
bool is_space(char c) { return is_blank(c) || c == '\n'; }

/// Parses a double from [p, end); returns the end of the number or nullptr.
/// Accepts a leading '+', "nan", "inf"; overflow gives +-inf, underflow 0.
const char* parse_double(const char* p, const char* end, double& out) {
  if (p < end && *p == '+') ++p;
  auto [q, ec] = std::from_chars(p, end, out);
  if (ec == std::errc()) return q;
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves `out` unset on over/underflow; strtod gives the
    // saturated value (inf or 0) so the caller can judge it.
    std::string tok(p, q);
    out = std::strtod(tok.c_str(), nullptr);
    return q;
  }
  return nullptr;
}

const char* parse_int(const char* p, const char* end, int64_t& out) {
  if (p < end && *p == '+' && p + 1 < end && *(p + 1) != '-') ++p;
  auto [q, ec] = std::from_chars(p, end, out);
  if (ec != std::errc()) return nullptr;
  return q;
}

/// A read position in a text file that knows its line number.
class TextCursor {
 public:
  /// `first_line`: the file line the data starts on (a PLY body follows its header).
  TextCursor(std::string_view data, const std::string& name, size_t first_line = 1)
      : p_(data.data()), end_(data.data() + data.size()), name_(name), line_(first_line) {}

  const std::string& name() const { return name_; }
  size_t line() const { return line_; }
  bool at_end() const { return p_ >= end_; }
  const char* pos() const { return p_; }
  const char* end() const { return end_; }
  size_t remaining() const { return static_cast<size_t>(end_ - p_); }

  [[noreturn]] void fail_here(const std::string& what) const { fail(name_, line_, what); }

  /// Skips spaces and tabs on the current line; a backslash before the line
  /// end continues the line (OBJ).
  void skip_blanks() {
    for (;;) {
      while (p_ < end_ && is_blank(*p_)) ++p_;
      if (p_ < end_ && *p_ == '\\') {
        const char* q = p_ + 1;
        while (q < end_ && (*q == '\r' || *q == ' ' || *q == '\t')) ++q;
        if (q < end_ && *q == '\n') {
          p_ = q + 1;
          ++line_;
          continue;
        }
      }
      return;
    }
  }

  /// True at the end of the line content (newline, comment or end of data),
  /// after skipping blanks.
  bool at_eol() {
    skip_blanks();
    return p_ >= end_ || *p_ == '\n' || *p_ == '#';
  }

  /// Moves past the next newline.
  void next_line() {
    const void* nl = p_ < end_ ? std::memchr(p_, '\n', static_cast<size_t>(end_ - p_)) : nullptr;
    if (nl == nullptr) {
      p_ = end_;
    } else {
      p_ = static_cast<const char*>(nl) + 1;
      ++line_;
    }
  }

  /// Skips whitespace, newlines and '#' comments up to the next token.
  void skip_space_and_comments() {
    for (;;) {
      while (p_ < end_ && is_blank(*p_)) ++p_;
      if (p_ >= end_) return;
      if (*p_ == '\n') {
        ++p_;
        ++line_;
      } else if (*p_ == '#') {
        next_line();
      } else {
        return;
      }
    }
  }

  /// The run of non-space characters at the cursor (on the current line).
  std::string_view token() {
    skip_blanks();
    const char* b = p_;
    while (p_ < end_ && !is_space(*p_)) ++p_;
    return {b, static_cast<size_t>(p_ - b)};
  }

  /// Like token() but first skips newlines and comments.
  std::string_view next_token() {
    skip_space_and_comments();
    return token();
  }

  /// Parses a number on the current line; false (cursor unmoved) if the next
  /// thing on the line is not a number.
  bool number_on_line(double& out) {
    if (at_eol()) return false;
    const char* q = parse_double(p_, end_, out);
    if (q == nullptr || !boundary(q)) return false;
    p_ = q;
    return true;
  }

  bool integer_on_line(int64_t& out) {
    if (at_eol()) return false;
    const char* q = parse_int(p_, end_, out);
    if (q == nullptr || !boundary(q)) return false;
    p_ = q;
    return true;
  }

  /// A number anywhere ahead (newlines and comments allowed before it).
  /// `what` names the value for the error message.
  double number(const char* what) {
    skip_space_and_comments();
    double v;
    if (at_end()) fail_here(std::string("truncated: unexpected end of file, expected ") + what);
    if (!number_on_line(v)) fail_here(std::string("expected ") + what + ", found " + quoted(peek_token()));
    return v;
  }

  int64_t integer(const char* what) {
    skip_space_and_comments();
    int64_t v;
    if (at_end()) fail_here(std::string("truncated: unexpected end of file, expected ") + what);
    if (!integer_on_line(v)) fail_here(std::string("expected ") + what + ", found " + quoted(peek_token()));
    return v;
  }

  std::string_view peek_token() {
    const char* save = p_;
    size_t save_line = line_;
    std::string_view t = token();
    p_ = save;
    line_ = save_line;
    return t;
  }

  /// Moves the cursor (used by the OBJ corner parser).
  void set_pos(const char* p) { p_ = p; }

 private:
  bool boundary(const char* q) const { return q >= end_ || is_space(*q) || *q == '#'; }

  const char* p_;
  const char* end_;
  const std::string& name_;
  size_t line_ = 1;
};

void check_vertex_count(const std::string& name, uint64_t n) {
  if (n > kMaxVertices)
    fail(name, 0, "too many vertices (" + std::to_string(n) + ", at most " +
                      std::to_string(kMaxVertices) + ")");
}

void check_finite(const TextCursor& in, size_t vertex, const double* xyz) {
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(xyz[k]))
      in.fail_here("vertex " + std::to_string(vertex) + " has a non-finite coordinate");
}

// ---------------------------------------------------------------------------
// OBJ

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

// ---------------------------------------------------------------------------
// OFF (Geomview): [ST][C][N]OFF, then "V F E", vertex lines
// "x y z [nx ny nz] [r g b [a]] [s t]", face lines "n i0 ... [colour]".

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

// ---------------------------------------------------------------------------
// PLY

enum class PlyType { i8, u8, i16, u16, i32, u32, f32, f64 };

bool ply_type_from(std::string_view s, PlyType& t) {
  static const std::pair<const char*, PlyType> kTypes[] = {
      {"char", PlyType::i8},    {"int8", PlyType::i8},     {"uchar", PlyType::u8},
      {"uint8", PlyType::u8},   {"short", PlyType::i16},   {"int16", PlyType::i16},
      {"ushort", PlyType::u16}, {"uint16", PlyType::u16},  {"int", PlyType::i32},
      {"int32", PlyType::i32},  {"uint", PlyType::u32},    {"uint32", PlyType::u32},
      {"float", PlyType::f32},  {"float32", PlyType::f32}, {"double", PlyType::f64},
      {"float64", PlyType::f64}};
  for (auto& [n, ty] : kTypes)
    if (s == n) {
      t = ty;
      return true;
    }
  return false;
}

size_t ply_size(PlyType t) {
  switch (t) {
    case PlyType::i8: case PlyType::u8: return 1;
    case PlyType::i16: case PlyType::u16: return 2;
    case PlyType::i32: case PlyType::u32: case PlyType::f32: return 4;
    case PlyType::f64: return 8;
  }
  return 1;
}

bool ply_is_float(PlyType t) { return t == PlyType::f32 || t == PlyType::f64; }

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::f32;
  bool is_list = false;
  PlyType count_type = PlyType::u8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> props;
  size_t line = 0;
};

/// Reads PLY values from ascii tokens or binary bytes of either endianness.
class PlyInput {
 public:
  PlyInput(std::string_view data, const std::string& name, bool ascii, bool big_endian, size_t first_line)
      : text_(data, name, first_line), ascii_(ascii), swap_(big_endian != (std::endian::native == std::endian::big)),
        p_(data.data()), end_(data.data() + data.size()), name_(name) {}

  bool ascii() const { return ascii_; }
  size_t line() const { return ascii_ ? text_.line() : 0; }
  size_t remaining() const { return ascii_ ? text_.remaining() : static_cast<size_t>(end_ - p_); }

  double real(PlyType t, const char* what) {
    if (ascii_) return text_.number(what);
    return binary(t, what);
  }

  int64_t integer(PlyType t, const char* what) {
    if (ascii_) {
      if (ply_is_float(t)) return static_cast<int64_t>(text_.number(what));
      return text_.integer(what);
    }
    double v = binary(t, what);
    return static_cast<int64_t>(v);  // integer types convert exactly
  }

  void skip(PlyType t, const char* what) {
    if (ascii_) {
      (void)text_.number(what);
    } else {
      if (static_cast<size_t>(end_ - p_) < ply_size(t)) truncated(what);
      p_ += ply_size(t);
    }
  }

 private:
  [[noreturn]] void truncated(const char* what) const {
    fail(name_, 0, std::string("truncated: unexpected end of file reading ") + what);
  }

  template <typename T>
  T load() {
    T v;
    unsigned char b[sizeof(T)];
    std::memcpy(b, p_, sizeof(T));
    if (swap_) std::reverse(b, b + sizeof(T));
    std::memcpy(&v, b, sizeof(T));
    p_ += sizeof(T);
    return v;
  }

  double binary(PlyType t, const char* what) {
    if (static_cast<size_t>(end_ - p_) < ply_size(t)) truncated(what);
    switch (t) {
      case PlyType::i8: return load<int8_t>();
      case PlyType::u8: return load<uint8_t>();
      case PlyType::i16: return load<int16_t>();
      case PlyType::u16: return load<uint16_t>();
      case PlyType::i32: return load<int32_t>();
      case PlyType::u32: return load<uint32_t>();
      case PlyType::f32: return load<float>();
      case PlyType::f64: return load<double>();
    }
    return 0;
  }

  TextCursor text_;
  bool ascii_;
  bool swap_;
  const char* p_;
  const char* end_;
  const std::string& name_;
};

// Where a vertex property goes.
enum Slot : int { kIgnore = -1, kX, kY, kZ, kNx, kNy, kNz, kU, kV, kR, kG, kB, kA, kNumSlots };

int vertex_slot(std::string_view n) {
  static const std::pair<const char*, int> kNames[] = {
      {"x", kX},          {"y", kY},          {"z", kZ},
      {"nx", kNx},        {"ny", kNy},        {"nz", kNz},
      {"s", kU},          {"t", kV},          {"u", kU},
      {"v", kV},          {"texture_u", kU},  {"texture_v", kV},
      {"texture_s", kU},  {"texture_t", kV},  {"red", kR},
      {"green", kG},      {"blue", kB},       {"alpha", kA},
      {"diffuse_red", kR}, {"diffuse_green", kG}, {"diffuse_blue", kB}};
  for (auto& [s, k] : kNames)
    if (n == s) return k;
  return kIgnore;
}

double color_scale(PlyType t) {
  switch (t) {
    case PlyType::f32: case PlyType::f64: return 1.0;
    case PlyType::u16: case PlyType::i16: return 1.0 / 65535.0;
    default: return 1.0 / 255.0;
  }
}

TriangleMesh parse_ply(std::string_view data, const std::string& name) {
  // Header: text lines up to "end_header".
  TextCursor hdr(data, name);
  if (hdr.token() != "ply" || !hdr.at_eol()) fail(name, 1, "not a PLY file (no 'ply' magic line)");
  hdr.next_line();
  std::string format;
  std::vector<PlyElement> elements;
  bool ended = false;
  while (!hdr.at_end()) {
    size_t line = hdr.line();
    std::string_view key = hdr.token();
    if (key == "format") {
      format = std::string(hdr.token());
      std::string_view version = hdr.token();
      if (version != "1.0") fail(name, line, "unsupported PLY version " + quoted(version));
    } else if (key == "element") {
      PlyElement e;
      e.name = std::string(hdr.token());
      e.line = line;
      int64_t c;
      if (!hdr.integer_on_line(c) || c < 0) fail(name, line, "bad element count for " + quoted(e.name));
      e.count = static_cast<uint64_t>(c);
      elements.push_back(std::move(e));
    } else if (key == "property") {
      if (elements.empty()) fail(name, line, "property before any element");
      PlyProperty p;
      std::string_view t = hdr.token();
      if (t == "list") {
        p.is_list = true;
        std::string_view ct = hdr.token();
        if (!ply_type_from(ct, p.count_type) || ply_is_float(p.count_type))
          fail(name, line, "bad list count type " + quoted(ct));
        t = hdr.token();
      }
      if (!ply_type_from(t, p.type)) fail(name, line, "unknown property type " + quoted(t));
      p.name = std::string(hdr.token());
      if (p.name.empty()) fail(name, line, "property without a name");
      elements.back().props.push_back(std::move(p));
    } else if (key == "end_header") {
      hdr.next_line();
      ended = true;
      break;
    } else if (key == "comment" || key == "obj_info" || key.empty()) {
      // nothing
    } else {
      fail(name, line, "unexpected PLY header line " + quoted(key));
    }
    hdr.next_line();
  }
  if (!ended) fail(name, 0, "truncated: PLY header has no end_header");
  bool ascii = format == "ascii";
  bool big = format == "binary_big_endian";
  if (!ascii && !big && format != "binary_little_endian")
    fail(name, 0, "unknown PLY format " + quoted(format));

  size_t header_bytes = static_cast<size_t>(hdr.pos() - data.data());
  std::string_view body = data.substr(header_bytes);
  // Ascii body lines are counted as file lines, from the one after the header.
  PlyInput in(body, name, ascii, big, hdr.line());
  auto where = [&]() -> size_t { return in.line(); };

  TriangleMesh mesh;
  bool seen_vertex = false;
  uint64_t nv = 0;
  std::vector<uint32_t> poly;
  for (const PlyElement& e : elements) {
    // Smallest possible record: hostile counts must not drive allocations.
    size_t min_record = 0;
    for (const PlyProperty& p : e.props) min_record += ascii ? 2 : ply_size(p.is_list ? p.count_type : p.type);
    uint64_t cap = min_record == 0 ? e.count : in.remaining() / min_record;
    if (!ascii && e.count > cap)
      fail(name, 0, "truncated: element '" + e.name + "' declares " + std::to_string(e.count) +
                        " records, the file has room for at most " + std::to_string(cap));
    size_t reserve = static_cast<size_t>(std::min<uint64_t>(e.count, cap));

    if (e.name == "vertex" && !seen_vertex) {
      seen_vertex = true;
      nv = e.count;
      check_vertex_count(name, nv);
      std::vector<int> slots;
      bool have[kNumSlots] = {};
      for (const PlyProperty& p : e.props) {
        int s = p.is_list ? kIgnore : vertex_slot(p.name);
        if (s != kIgnore && have[s]) s = kIgnore;  // e.g. both "s" and "u": keep the first
        if (s != kIgnore) have[s] = true;
        slots.push_back(s);
      }
      if (!have[kX] || !have[kY] || !have[kZ]) fail(name, e.line, "vertex element lacks x, y or z");
      bool normals = have[kNx] && have[kNy] && have[kNz];
      bool uvs = have[kU] && have[kV];
      bool colors = have[kR] && have[kG] && have[kB];
      mesh.positions.reserve(3 * reserve);
      if (normals) mesh.normals.reserve(3 * reserve);
      if (uvs) mesh.uvs.reserve(2 * reserve);
      if (colors) mesh.colors.reserve(4 * reserve);
      for (uint64_t v = 0; v < e.count; ++v) {
        double val[kNumSlots] = {};
        val[kA] = 1.0;
        for (size_t k = 0; k < e.props.size(); ++k) {
          const PlyProperty& p = e.props[k];
          if (p.is_list) {
            int64_t n = in.integer(p.count_type, "list count");
            if (n < 0) fail(name, where(), "negative list length in vertex " + std::to_string(v));
            for (int64_t i = 0; i < n; ++i) in.skip(p.type, "list item");
          } else if (slots[k] == kIgnore) {
            in.skip(p.type, "vertex property");
          } else {
            double x = in.real(p.type, "vertex property");
            if (slots[k] >= kR) x *= color_scale(p.type);
            val[slots[k]] = x;
          }
        }
        if (!std::isfinite(val[kX]) || !std::isfinite(val[kY]) || !std::isfinite(val[kZ]))
          fail(name, where(), "vertex " + std::to_string(v) + " has a non-finite coordinate");
        mesh.positions.insert(mesh.positions.end(), val + kX, val + kZ + 1);
        if (normals) mesh.normals.insert(mesh.normals.end(), val + kNx, val + kNz + 1);
        if (uvs) mesh.uvs.insert(mesh.uvs.end(), val + kU, val + kV + 1);
        if (colors)
          for (int s = kR; s <= kA; ++s) mesh.colors.push_back(static_cast<float>(val[s]));
      }
    } else if (e.name == "face") {
      int list = -1;
      for (size_t k = 0; k < e.props.size(); ++k)
        if (e.props[k].is_list && (e.props[k].name == "vertex_indices" || e.props[k].name == "vertex_index")) {
          list = static_cast<int>(k);
          break;
        }
      if (list < 0) fail(name, e.line, "face element lacks a vertex_indices list");
      mesh.triangles.reserve(mesh.triangles.size() + 3 * reserve);
      for (uint64_t f = 0; f < e.count; ++f) {
        for (size_t k = 0; k < e.props.size(); ++k) {
          const PlyProperty& p = e.props[k];
          if (!p.is_list) {
            in.skip(p.type, "face property");
            continue;
          }
          int64_t n = in.integer(p.count_type, "face vertex count");
          if (static_cast<int>(k) != list) {
            if (n < 0) fail(name, where(), "negative list length in face " + std::to_string(f));
            for (int64_t i = 0; i < n; ++i) in.skip(p.type, "list item");
            continue;
          }
          if (n < 3)
            fail(name, where(), "face " + std::to_string(f) + " has " + std::to_string(n) +
                                    " vertices (at least 3 needed)");
          poly.clear();
          for (int64_t i = 0; i < n; ++i) {
            int64_t idx = in.integer(p.type, "vertex index");
            if (!seen_vertex) fail(name, where(), "face element before the vertex element");
            if (idx < 0 || static_cast<uint64_t>(idx) >= nv)
              fail(name, where(), "face " + std::to_string(f) + " references vertex " +
                                      std::to_string(idx) + " of " + std::to_string(nv));
            poly.push_back(static_cast<uint32_t>(idx));
          }
          append_fan(mesh.triangles, poly);
        }
      }
    } else {
      // Other elements (edges, materials, ...) are skipped record by record;
      // one without properties has nothing to skip (a count of 4e12 such
      // records spun here for hours).
      if (e.props.empty()) continue;
      for (uint64_t r = 0; r < e.count; ++r)
        for (const PlyProperty& p : e.props) {
          if (p.is_list) {
            int64_t n = in.integer(p.count_type, "list count");
            if (n < 0) fail(name, where(), "negative list length in element '" + e.name + "'");
            for (int64_t i = 0; i < n; ++i) in.skip(p.type, "list item");
          } else {
            in.skip(p.type, "property");
          }
        }
    }
  }
  if (!seen_vertex) fail(name, 0, "PLY file has no vertex element");
  return mesh;
}

// ---------------------------------------------------------------------------
// STL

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

// ---------------------------------------------------------------------------
// Writing

/// Collects output in memory and writes it in one go.
class OutBuffer {
 public:
  void put(std::string_view s) { buf_.append(s); }
  void put(char c) { buf_.push_back(c); }
  void num(double v) {
    char tmp[32];
    auto r = std::to_chars(tmp, tmp + sizeof tmp, v);  // shortest round-trip form
    buf_.append(tmp, r.ptr);
  }
  void num(float v) {
    char tmp[32];
    auto r = std::to_chars(tmp, tmp + sizeof tmp, v);
    buf_.append(tmp, r.ptr);
  }
  void num(uint64_t v) {
    char tmp[24];
    auto r = std::to_chars(tmp, tmp + sizeof tmp, v);
    buf_.append(tmp, r.ptr);
  }
  template <typename T>
  void raw_le(T v) {
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if constexpr (std::endian::native == std::endian::big) std::reverse(b, b + sizeof(T));
    buf_.append(reinterpret_cast<const char*>(b), sizeof(T));
  }
  const std::string& str() const { return buf_; }

 private:
  std::string buf_;
};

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

void emit_ply(const TriangleMesh& m, const MeshWriteOptions& opts, OutBuffer& out) {
  const size_t nv = m.num_vertices();
  const bool n = !m.normals.empty(), t = !m.uvs.empty(), c = !m.colors.empty();
  const bool wide = nv > static_cast<size_t>(std::numeric_limits<int32_t>::max());
  out.put("ply\nformat binary_little_endian 1.0\ncomment isoslice\nelement vertex ");
  out.num(uint64_t{nv});
  out.put("\nproperty double x\nproperty double y\nproperty double z\n");
  if (n) out.put("property double nx\nproperty double ny\nproperty double nz\n");
  if (t) out.put("property double s\nproperty double t\n");
  if (c) out.put("property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n");
  out.put("element face ");
  out.num(uint64_t{m.num_faces()});
  // "int" is what most tools expect; "uint" only when ids need it.
  out.put(wide ? "\nproperty list uchar uint vertex_indices\n" : "\nproperty list uchar int vertex_indices\n");
  const bool labelled = !opts.face_labels.empty();
  if (labelled) out.put("property int "), out.put(opts.face_label_name), out.put('\n');
  out.put("end_header\n");
  for (size_t v = 0; v < nv; ++v) {
    for (int k = 0; k < 3; ++k) out.raw_le(m.positions[3 * v + k]);
    if (n)
      for (int k = 0; k < 3; ++k) out.raw_le(m.normals[3 * v + k]);
    if (t)
      for (int k = 0; k < 2; ++k) out.raw_le(m.uvs[2 * v + k]);
    if (c)
      for (int k = 0; k < 4; ++k)
        out.raw_le(static_cast<uint8_t>(std::lround(std::clamp(m.colors[4 * v + k], 0.0f, 1.0f) * 255.0f)));
  }
  for (size_t f = 0; f < m.num_faces(); ++f) {
    out.raw_le(uint8_t{3});
    for (int k = 0; k < 3; ++k) out.raw_le(m.corner(f, k));
    if (labelled) out.raw_le(static_cast<int32_t>(opts.face_labels[f]));
  }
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

std::string read_whole_file(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) throw IoError("cannot open " + path + ": " + std::strerror(errno));
  std::string data;
  struct stat st;
  if (::fstat(fileno(f), &st) == 0) {
    if (S_ISDIR(st.st_mode)) {
      std::fclose(f);
      throw IoError("cannot read " + path + ": " + std::strerror(EISDIR));
    }
    if (S_ISREG(st.st_mode) && st.st_size > 0) data.reserve(static_cast<size_t>(st.st_size));
  }
  // Read until EOF rather than trusting the size (pipes, growing files).
  char chunk[1 << 16];
  for (;;) {
    size_t got = std::fread(chunk, 1, sizeof chunk, f);
    data.append(chunk, got);
    if (got < sizeof chunk) break;
  }
  bool bad = std::ferror(f) != 0;
  int err = errno;
  std::fclose(f);
  if (bad) throw IoError("cannot read " + path + ": " + std::strerror(err));
  return data;
}

void write_bytes(const std::string& s, const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) throw IoError("cannot open " + path + " for writing: " + std::strerror(errno));
  size_t put = std::fwrite(s.data(), 1, s.size(), f);
  int err = errno;
  bool closed = std::fclose(f) == 0;
  if (!closed && put == s.size()) err = errno;
  if (put != s.size() || !closed) throw IoError("cannot write " + path + ": " + std::strerror(err));
}

}  // namespace

const char* supported_mesh_extensions() { return ".obj, .off, .ply, .stl"; }

TriangleMesh parse_mesh(std::string_view data, std::string_view format, const std::string& name) {
  std::string ext = lower(format);
  if (!ext.empty() && ext[0] == '.') ext.erase(0, 1);
  if (ext != "obj" && ext != "off" && ext != "ply" && ext != "stl")
    throw InvalidInput(name + ": unsupported mesh format '" + std::string(format) +
                       "' (supported: " + supported_mesh_extensions() + ")");
  bool blank = std::all_of(data.begin(), data.end(), [](char c) { return is_space(c); });
  if (blank) throw InvalidInput(name + ": empty file");
  TriangleMesh mesh;
  if (ext == "obj") mesh = parse_obj(data, name);
  else if (ext == "off") mesh = parse_off(data, name);
  else if (ext == "ply") mesh = parse_ply(data, name);
  else mesh = parse_stl(data, name);
  try {
    validate_mesh(mesh);
  } catch (const InvalidInput& e) {
    throw InvalidInput(name + ": " + e.what());
  }
  return mesh;
}

TriangleMesh read_mesh(const std::string& path) {
  std::string ext = extension_of(path);
  if (ext != "obj" && ext != "off" && ext != "ply" && ext != "stl")
    throw InvalidInput(path + ": unsupported mesh file extension" +
                       (ext.empty() ? std::string() : " '." + ext + "'") +
                       " (supported: " + supported_mesh_extensions() + ")");
  std::string data = read_whole_file(path);
  return parse_mesh(data, ext, path);
}

void write_mesh(const TriangleMesh& mesh, const std::string& path) {
  write_mesh(mesh, path, MeshWriteOptions{});
}

void write_mesh(const TriangleMesh& mesh, const std::string& path, const MeshWriteOptions& opts) {
  if (!opts.face_labels.empty() && opts.face_labels.size() != mesh.num_faces())
    throw InvalidInput("cannot write " + path + ": " + std::to_string(opts.face_labels.size()) +
                       " face labels for " + std::to_string(mesh.num_faces()) + " faces");
  const std::string& name = opts.face_label_name;
  bool plain = !name.empty() && !std::isdigit(static_cast<unsigned char>(name[0])) &&
               std::all_of(name.begin(), name.end(), [](char ch) {
                 return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_';
               });
  if (!plain) throw InvalidInput("cannot write " + path + ": face label name " + quoted(name) +
                                 " is not a plain identifier");
  for (uint32_t l : opts.face_labels)
    if (l > static_cast<uint32_t>(std::numeric_limits<int32_t>::max()))
      throw InvalidInput("cannot write " + path + ": face label " + std::to_string(l) + " too large");
  std::string ext = extension_of(path);
  if (ext != "obj" && ext != "off" && ext != "ply" && ext != "stl")
    throw IoError("cannot write " + path + ": unsupported mesh file extension (supported: .obj, .off, "
                  ".ply, .stl)");
  validate_mesh(mesh);
  OutBuffer out;
  if (ext == "obj") emit_obj(mesh, opts, out);
  else if (ext == "off") emit_off(mesh, out);
  else if (ext == "ply") emit_ply(mesh, opts, out);
  else emit_stl(mesh, out);
  write_bytes(out.str(), path);
}

void write_face_labels(std::span<const uint32_t> labels, const std::string& path) {
  OutBuffer out;
  for (uint32_t l : labels) out.num(uint64_t{l}), out.put('\n');
  write_bytes(out.str(), path);
}

}  // namespace isoslice
