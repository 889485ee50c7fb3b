// Private to core/mesh_io.cpp and core/mesh_io/: the parsing and writing
// helpers the formats share, and each format's reader and writer (one .cpp per
// format). Everything here is inline: the number parsers and the cursor run
// once per token, and a call per token would slow the readers down.
#pragma once

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "core/errors.h"
#include "core/mesh.h"
#include "core/mesh_io.h"

namespace isoslice::mesh_io_detail {

// Largest vertex count we accept: ids must fit in uint32 with kNone spare.
inline constexpr uint64_t kMaxVertices = std::numeric_limits<uint32_t>::max() - 1;

[[noreturn]] inline void fail(const std::string& name, size_t line, const std::string& what) {
  if (line != 0) throw InvalidInput(name + ":" + std::to_string(line) + ": " + what);
  throw InvalidInput(name + ": " + what);
}

inline std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return r;
}

/// Lower-case extension without the dot ("" if none).
inline std::string extension_of(std::string_view path) {
  size_t slash = path.find_last_of('/');
  size_t dot = path.find_last_of('.');
  if (dot == std::string_view::npos || (slash != std::string_view::npos && dot < slash)) return "";
  return lower(path.substr(dot + 1));
}

inline std::string quoted(std::string_view s) {
  // Keep hostile tokens short and printable in messages.
  std::string r = "'";
  for (char c : s.substr(0, 40)) r += (c >= 32 && c < 127) ? c : '?';
  if (s.size() > 40) r += "...";
  return r + "'";
}

/// Fan-triangulates `poly` (already validated: size >= 3) into `tris`.
inline void append_fan(std::vector<uint32_t>& tris, const std::vector<uint32_t>& poly) {
  for (size_t i = 1; i + 1 < poly.size(); ++i) {
    tris.push_back(poly[0]);
    tris.push_back(poly[i]);
    tris.push_back(poly[i + 1]);
  }
}

// ---------------------------------------------------------------------------
// Number parsing shared by the text formats.

inline bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
inline bool is_space(char c) { return is_blank(c) || c == '\n'; }

/// Parses a double from [p, end); returns the end of the number or nullptr.
/// Accepts a leading '+', "nan", "inf"; overflow gives +-inf, underflow 0.
inline const char* parse_double(const char* p, const char* end, double& out) {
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

inline const char* parse_int(const char* p, const char* end, int64_t& out) {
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

inline void check_vertex_count(const std::string& name, uint64_t n) {
  if (n > kMaxVertices)
    fail(name, 0, "too many vertices (" + std::to_string(n) + ", at most " +
                      std::to_string(kMaxVertices) + ")");
}

inline void check_finite(const TextCursor& in, size_t vertex, const double* xyz) {
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(xyz[k]))
      in.fail_here("vertex " + std::to_string(vertex) + " has a non-finite coordinate");
}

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

// Each format's reader (the whole file in memory; `name` for messages) and
// writer. Readers do not validate_mesh; parse_mesh does.
TriangleMesh parse_obj(std::string_view data, const std::string& name);
TriangleMesh parse_off(std::string_view data, const std::string& name);
TriangleMesh parse_ply(std::string_view data, const std::string& name);
TriangleMesh parse_stl(std::string_view data, const std::string& name);
void emit_obj(const TriangleMesh& m, const MeshWriteOptions& opts, OutBuffer& out);
void emit_off(const TriangleMesh& m, OutBuffer& out);
void emit_ply(const TriangleMesh& m, const MeshWriteOptions& opts, OutBuffer& out);
void emit_stl(const TriangleMesh& m, OutBuffer& out);

}  // namespace isoslice::mesh_io_detail
