// PLY reader (ASCII and binary, either byte order) and writer.
#include <cstdint>
#include <bit>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/mesh_io/formats.h"

namespace isoslice::mesh_io_detail {
namespace {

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

}  // namespace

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

}  // namespace isoslice::mesh_io_detail
