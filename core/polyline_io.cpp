#include "core/polyline_io.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>
#include <string_view>
#include <system_error>
#include <type_traits>

#include "core/errors.h"

namespace isoslice {
namespace {

// Shortest text that reads back as the same double.
void append_double(std::string& out, double v) {
  char buf[64];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  ISOSLICE_ASSERT(ec == std::errc(), "to_chars failed");
  out.append(buf, end);
}

void append_uint(std::string& out, uint64_t v) {
  char buf[32];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  ISOSLICE_ASSERT(ec == std::errc(), "to_chars failed");
  out.append(buf, end);
}

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw IoError("cannot open '" + path + "' for writing");
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) throw IoError("cannot write '" + path + "'");
}

// ---- OBJ reading ----------------------------------------------------------

std::string_view trim(std::string_view s) {
  const char* ws = " \t\r\f\v";
  size_t b = s.find_first_not_of(ws);
  if (b == std::string_view::npos) return {};
  return s.substr(b, s.find_last_not_of(ws) - b + 1);
}

// Splits off the next whitespace-separated token of `s`.
std::string_view next_token(std::string_view& s) {
  s = trim(s);
  size_t e = s.find_first_of(" \t");
  std::string_view tok = s.substr(0, e);
  s = e == std::string_view::npos ? std::string_view{} : s.substr(e);
  return tok;
}

[[noreturn]] void parse_error(size_t line, const std::string& what) {
  throw InvalidInput("polyline OBJ line " + std::to_string(line) + ": " + what);
}

double parse_double(std::string_view tok, size_t line) {
  double v = 0;
  auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  if (tok.empty() || ec != std::errc() || p != tok.data() + tok.size())
    parse_error(line, "bad number '" + std::string(tok) + "'");
  return v;
}

template <class Int>
bool parse_int(std::string_view tok, Int& v) {
  auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  return !tok.empty() && ec == std::errc() && p == tok.data() + tok.size();
}

// Group names iso_<k> set the isovalue index of the lines that follow.
bool parse_iso_group(std::string_view name, uint32_t& k) {
  constexpr std::string_view prefix = "iso_";
  return name.substr(0, prefix.size()) == prefix && parse_int(name.substr(prefix.size()), k);
}

// ---- JSON writing ---------------------------------------------------------

// Length of the valid UTF-8 sequence starting at s[i], or 0 if invalid.
size_t utf8_sequence_length(std::string_view s, size_t i) {
  auto byte = [&](size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = byte(i);
  if (c < 0x80) return 1;
  const size_t n = (c & 0xE0) == 0xC0 ? 2 : (c & 0xF0) == 0xE0 ? 3 : (c & 0xF8) == 0xF0 ? 4 : 0;
  if (n == 0 || i + n > s.size()) return 0;
  uint32_t cp = c & (0x7Fu >> n);
  for (size_t k = 1; k < n; ++k) {
    if ((byte(i + k) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (byte(i + k) & 0x3F);
  }
  // Reject overlong forms, surrogates and values beyond U+10FFFF.
  static constexpr uint32_t min_cp[5] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < min_cp[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return n;
}

// The two-character escape of c, or nullptr.
const char* short_escape(unsigned char c) {
  switch (c) {
    case '"':
      return "\\\"";
    case '\\':
      return "\\\\";
    case '\n':
      return "\\n";
    case '\r':
      return "\\r";
    case '\t':
      return "\\t";
    case '\b':
      return "\\b";
    case '\f':
      return "\\f";
    default:
      return nullptr;
  }
}

void append_json_string(std::string& out, std::string_view s) {
  out += '"';
  for (size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    size_t n = 1;
    if (const char* e = short_escape(c)) {
      out += e;
    } else if (c < 0x20 || c == 0x7F) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else if ((n = utf8_sequence_length(s, i)) == 0) {
      out += "\\ufffd";  // A stray byte of invalid UTF-8 would make the JSON invalid.
      n = 1;
    } else {
      out.append(s.substr(i, n));
    }
    i += n;
  }
  out += '"';
}

// A minimal pretty-printing JSON writer: objects one member per line, arrays
// of scalars on one line. The caller keeps keys and values balanced.
class JsonWriter {
 public:
  std::string take() {
    out_ += '\n';
    return std::move(out_);
  }

  void begin_object() { open('{'); }
  void end_object() { close('}'); }
  void begin_array() { open('['); }
  void end_array() { close(']'); }

  JsonWriter& key(std::string_view k) {
    separate();
    newline();
    append_json_string(out_, k);
    out_ += ": ";
    after_key_ = true;
    return *this;
  }

  void value(std::string_view s) {
    scalar();
    append_json_string(out_, s);
  }
  void value(const char* s) { value(std::string_view(s)); }
  void value(const std::string& s) { value(std::string_view(s)); }
  void value(bool b) {
    scalar();
    out_ += b ? "true" : "false";
  }
  void value(double v) {
    scalar();
    if (std::isfinite(v)) {
      append_double(out_, v);
    } else {
      out_ += "null";  // JSON has no NaN or infinity.
    }
  }
  template <class Int>
  requires std::is_integral_v<Int>
  void value(Int v) {
    scalar();
    if constexpr (std::is_signed_v<Int>) {
      if (v < 0) {
        out_ += '-';
        append_uint(out_, static_cast<uint64_t>(-(static_cast<int64_t>(v))));
        return;
      }
    }
    append_uint(out_, static_cast<uint64_t>(v));
  }

 private:
  struct Level {
    bool object;
    bool empty = true;
    bool multiline = false;  // An array holding objects: one element per line.
  };

  void open(char c) {
    if (c == '{' && !after_key_ && !levels_.empty() && !levels_.back().object) {
      separate();
      levels_.back().multiline = true;
      newline();
    } else {
      scalar();
    }
    out_ += c;
    levels_.push_back({c == '{'});
  }
  void close(char c) {
    Level level = levels_.back();
    levels_.pop_back();
    if ((level.object && !level.empty) || level.multiline) newline();
    out_ += c;
  }
  // Before a value: a comma inside arrays (object members get theirs in key()).
  void scalar() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (!levels_.empty()) {
      separate();
      if (!levels_.back().object && out_.back() == ',') out_ += ' ';
    }
  }
  void separate() {
    if (levels_.empty()) return;
    if (!levels_.back().empty) out_ += ',';
    levels_.back().empty = false;
  }
  void newline() {
    out_ += '\n';
    out_.append(2 * levels_.size(), ' ');
  }

  std::string out_;
  std::vector<Level> levels_;
  bool after_key_ = false;
};

}  // namespace

const char* method_name(IsolineMethod method) {
  switch (method) {
    case IsolineMethod::power:
      return "power";
    case IsolineMethod::plm:
      return "plm";
  }
  return "unknown";
}

std::string polylines_obj_string(const IsolineResult& r) {
  const size_t num_iso = r.isovalues.size();
  // Bucket polylines by isovalue, keeping their order within each.
  std::vector<std::vector<const Polyline*>> by_iso(num_iso);
  size_t total_points = 0;
  for (const Polyline& p : r.polylines) {
    if (p.iso >= num_iso)
      throw InvalidInput("polyline has isovalue index " + std::to_string(p.iso) + " of " +
                         std::to_string(num_iso));
    by_iso[p.iso].push_back(&p);
    total_points += p.points.size();
  }

  std::string out;
  out.reserve(64 + total_points * 60);
  out += "# isoslice polylines: ";
  append_uint(out, num_iso);
  out += " isovalues, ";
  append_uint(out, r.polylines.size());
  out += " polylines, ";
  append_uint(out, total_points);
  out += " points\n";

  size_t next_index = 1;  // OBJ indices are 1-based and global.
  for (size_t k = 0; k < num_iso; ++k) {
    out += "o iso_";
    append_uint(out, k);
    out += "\n# isovalue ";
    append_uint(out, k);
    out += " = ";
    append_double(out, r.isovalues[k]);
    out += '\n';
    for (const Polyline* p : by_iso[k]) {
      for (const Vec3& v : p->points) {
        out += "v ";
        append_double(out, v.x);
        out += ' ';
        append_double(out, v.y);
        out += ' ';
        append_double(out, v.z);
        out += '\n';
      }
    }
    for (const Polyline* p : by_iso[k]) {
      if (p->points.empty()) continue;  // Nothing to reference; an empty `l` is invalid OBJ.
      const size_t first = next_index;
      out += 'l';
      for (size_t i = 0; i < p->points.size(); ++i) {
        out += ' ';
        append_uint(out, next_index++);
      }
      if (p->closed) {
        out += ' ';
        append_uint(out, first);
      }
      out += '\n';
    }
  }
  return out;
}

void write_polylines_obj(const IsolineResult& r, const std::string& path) {
  write_file(path, polylines_obj_string(r));
}

PolylineFile parse_polylines_obj(const std::string& text) {
  PolylineFile file;
  std::vector<Vec3> vertices;
  uint32_t iso = 0;
  size_t line_no = 0;
  auto note_iso = [&](uint32_t k) {
    // A hostile "o iso_4000000000" must not allocate gigabytes.
    constexpr uint32_t kMaxIsovalues = 1u << 20;
    if (k >= kMaxIsovalues)
      parse_error(line_no, "isovalue index " + std::to_string(k) + " too large");
    if (k >= file.isovalues.size())
      file.isovalues.resize(size_t{k} + 1, std::numeric_limits<double>::quiet_NaN());
  };

  std::string_view rest = text;
  while (!rest.empty()) {
    size_t nl = rest.find('\n');
    std::string_view line = rest.substr(0, nl);
    rest = nl == std::string_view::npos ? std::string_view{} : rest.substr(nl + 1);
    ++line_no;

    std::string_view s = trim(line);
    if (s.empty()) continue;
    if (s[0] == '#') {
      // "# isovalue <k> = <c>"
      std::string_view c = s.substr(1);
      if (next_token(c) != "isovalue") continue;
      uint32_t k = 0;
      if (!parse_int(next_token(c), k) || next_token(c) != "=") continue;
      double value = parse_double(next_token(c), line_no);
      note_iso(k);
      file.isovalues[k] = value;
      continue;
    }
    std::string_view kw = next_token(s);
    if (kw == "v") {
      Vec3 p;
      p.x = parse_double(next_token(s), line_no);
      p.y = parse_double(next_token(s), line_no);
      p.z = parse_double(next_token(s), line_no);
      vertices.push_back(p);  // A fourth (w) coordinate, if any, is ignored.
    } else if (kw == "o" || kw == "g") {
      uint32_t k = 0;
      if (parse_iso_group(trim(s), k)) {
        iso = k;
        note_iso(k);
      }
    } else if (kw == "l") {
      std::vector<size_t> idx;
      for (std::string_view tok = next_token(s); !tok.empty(); tok = next_token(s)) {
        tok = tok.substr(0, tok.find('/'));  // "v/vt": the vertex part.
        int64_t i = 0;
        if (!parse_int(tok, i) || i == 0)
          parse_error(line_no, "bad index '" + std::string(tok) + "'");
        // Negative indices count back from the last vertex read so far.
        int64_t n = static_cast<int64_t>(vertices.size());
        int64_t zero_based = i > 0 ? i - 1 : n + i;
        if (zero_based < 0 || zero_based >= n)
          parse_error(line_no, "index " + std::to_string(i) + " out of range (" +
                                   std::to_string(n) + " vertices so far)");
        idx.push_back(static_cast<size_t>(zero_based));
      }
      if (idx.empty()) parse_error(line_no, "'l' without indices");
      Polyline p;
      p.iso = iso;
      if (idx.size() >= 2 && idx.front() == idx.back()) {
        p.closed = true;
        idx.pop_back();
      }
      p.points.reserve(idx.size());
      for (size_t i : idx) p.points.push_back(vertices[i]);
      file.polylines.push_back(std::move(p));
    }
  }
  return file;
}

PolylineFile read_polylines_obj(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw IoError("cannot read '" + path + "'");
  return parse_polylines_obj(ss.str());
}

std::string stats_json(const IsolineResult& r, const StatsInfo& info) {
  const IsolineStats& st = r.stats;
  JsonWriter w;
  w.begin_object();
  w.key("mesh").value(info.mesh);
  w.key("field").value(info.field);
  w.key("field_description").value(info.field_description);
  w.key("method").value(method_name(info.method));
  // Each method has its own sampling parameter; the other one is unused.
  if (info.method == IsolineMethod::plm)
    w.key("plm_subdivisions").value(info.plm_subdivisions);
  else
    w.key("samples").value(info.samples);
  w.key("tolerance").value(info.tolerance);
  w.key("normalized").value(info.normalized);

  w.key("isovalues").begin_array();
  for (double c : r.isovalues) w.value(c);
  w.end_array();

  w.key("faces").value(st.faces);
  w.key("vertices").value(st.vertices);
  w.key("edges").value(st.edges);
  w.key("crossed_faces").value(st.crossed_faces);
  w.key("polylines").value(st.polylines);
  w.key("closed_polylines").value(st.closed_polylines);
  w.key("points").value(st.points);
  w.key("degenerate_faces").value(st.degenerate_faces);
  w.key("faces_at_isovalue").value(st.faces_at_isovalue);
  w.key("crossings").value(st.crossings);
  w.key("singular_points").value(st.singular_points);
  w.key("hidden_components").value(st.hidden_components);
  w.key("unresolved_regions").value(st.unresolved_regions);
  w.key("unconverged_points").value(st.unconverged_points);
  w.key("nan_points").value(st.nan_points);
  w.key("nan_faces_total").value(st.nan_faces.size());
  w.key("nan_faces_truncated").value(st.nan_faces.size() > kStatsMaxNanFaces);
  w.key("nan_faces").begin_array();
  for (size_t i = 0; i < st.nan_faces.size() && i < kStatsMaxNanFaces; ++i)
    w.value(st.nan_faces[i]);
  w.end_array();
  w.key("field_evaluations").value(st.field_evaluations);
  w.key("threads").value(st.threads);

  w.key("seconds").begin_object();
  w.key("topology").value(st.seconds.topology);
  w.key("sampling").value(st.seconds.sampling);
  w.key("crossings").value(st.seconds.crossings);
  w.key("power_diagram").value(st.seconds.power_diagram);
  w.key("refinement").value(st.seconds.refinement);
  w.key("chaining").value(st.seconds.chaining);
  w.key("total").value(st.seconds.total);
  w.key("triangulation_cpu").value(st.seconds.triangulation_cpu);
  w.end_object();

  w.key("e_avg").value(st.e_avg);
  w.key("e_max").value(st.e_max);
  w.key("distance_bound").value(st.distance_bound);

  // Counted from the polylines themselves, so they hold for any result.
  struct IsoCounts {
    size_t polylines = 0, closed = 0, points = 0;
  };
  std::vector<IsoCounts> per_iso(r.isovalues.size());
  for (const Polyline& p : r.polylines) {
    if (p.iso >= per_iso.size()) continue;
    per_iso[p.iso].polylines++;
    per_iso[p.iso].closed += p.closed;
    per_iso[p.iso].points += p.points.size();
  }
  w.key("per_isovalue").begin_array();
  for (size_t k = 0; k < per_iso.size(); ++k) {
    w.begin_object();
    w.key("iso").value(k);
    w.key("value").value(r.isovalues[k]);
    w.key("polylines").value(per_iso[k].polylines);
    w.key("closed_polylines").value(per_iso[k].closed);
    w.key("points").value(per_iso[k].points);
    w.end_object();
  }
  w.end_array();
  w.end_object();
  return w.take();
}

void write_stats_json(const IsolineResult& r, const StatsInfo& info, const std::string& path) {
  write_file(path, stats_json(r, info));
}

std::string cut_stats_json(const CutResult& cut, double extraction_seconds) {
  const CutResult::Stats& cs = cut.stats;
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "{\n  \"faces_in\": %zu,\n  \"faces_out\": %zu,\n  \"cut_faces\": %zu,\n"
                "  \"skipped_faces\": %zu,\n  \"failed_faces\": %zu,\n  \"bands\": %zu,\n"
                "  \"min_angle_degrees\": %.17g,\n  \"area_in\": %.17g,\n  \"area_out\": %.17g,\n"
                "  \"seconds\": %.17g,\n  \"extraction_seconds\": %.17g\n}\n",
                cs.faces_in, cs.faces_out, cs.cut_faces, cs.skipped_faces, cs.failed_faces,
                cut.bands.size(), cs.min_angle_degrees, cs.area_in, cs.area_out, cs.seconds,
                extraction_seconds);
  return buf;
}

}  // namespace isoslice
