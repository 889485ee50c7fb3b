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
#include <cctype>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>

#include <sys/stat.h>

#include "core/errors.h"
#include "core/mesh_io/formats.h"

namespace isoslice {

using mesh_io_detail::emit_obj;
using mesh_io_detail::emit_off;
using mesh_io_detail::emit_ply;
using mesh_io_detail::emit_stl;
using mesh_io_detail::extension_of;
using mesh_io_detail::is_space;
using mesh_io_detail::lower;
using mesh_io_detail::OutBuffer;
using mesh_io_detail::parse_obj;
using mesh_io_detail::parse_off;
using mesh_io_detail::parse_ply;
using mesh_io_detail::parse_stl;
using mesh_io_detail::quoted;

namespace {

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
