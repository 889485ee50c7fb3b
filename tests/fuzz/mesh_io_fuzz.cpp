// libFuzzer target for the mesh readers (core/mesh_io.h parse_mesh): OFF,
// OBJ, PLY (ascii, binary little and big endian) and STL (ascii and binary).
// The first byte picks the format (0: off, 1: obj, 2: ply, 3: stl, modulo 4),
// the rest is the file. A malformed file must be rejected with InvalidInput;
// any other exception, a crash or a sanitizer report is a finding. A mesh
// that parses must be valid (validate_mesh), and writing it with write_mesh
// (STL: as PLY, whose doubles keep every bit) and reading it back must give
// bit-identical positions, faces, normals and UVs, as mesh_io.h promises.
#include <cstdint>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "core/errors.h"
#include "core/mesh.h"
#include "core/mesh_io.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using isoslice::fuzz::same_array;
using isoslice::TriangleMesh;
using isoslice::fuzz::fail;

constexpr const char* kTarget = "mesh_io_fuzz";


void check_round_trip(const TriangleMesh& mesh, const char* format) {
  const std::string ext = std::string(format) == "stl" ? "ply" : format;
  const std::string path = (isoslice::fuzz::scratch_dir() / ("round-trip." + ext)).string();
  isoslice::write_mesh(mesh, path);
  TriangleMesh back;
  try {
    back = isoslice::read_mesh(path);
  } catch (const isoslice::InvalidInput& e) {
    fail(kTarget, "%s: write_mesh's own %s output does not read back: %s", format, ext.c_str(), e.what());
  }
  if (!same_array(mesh.positions, back.positions))
    fail(kTarget, "%s: positions differ after a %s round trip", format, ext.c_str());
  if (!same_array(mesh.triangles, back.triangles))
    fail(kTarget, "%s: faces differ after a %s round trip (%zu -> %zu)", format, ext.c_str(),
         mesh.num_faces(), back.num_faces());
  if (!same_array(mesh.normals, back.normals))
    fail(kTarget, "%s: normals differ after a %s round trip", format, ext.c_str());
  if (!same_array(mesh.uvs, back.uvs))
    fail(kTarget, "%s: uvs differ after a %s round trip", format, ext.c_str());
  if (mesh.colors.empty() != back.colors.empty())
    fail(kTarget, "%s: colours %s in a %s round trip", format, mesh.colors.empty() ? "appeared" : "lost",
         ext.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  static const char* const kFormats[] = {"off", "obj", "ply", "stl"};
  const char* format = kFormats[data[0] % 4];
  const std::string_view file(reinterpret_cast<const char*>(data + 1), size - 1);
  TriangleMesh mesh;
  try {
    mesh = isoslice::parse_mesh(file, format, std::string("fuzz.") + format);
  } catch (const isoslice::InvalidInput&) {
    return 0;  // rejected cleanly; anything else escapes and is a finding
  }
  try {
    isoslice::validate_mesh(mesh);
  } catch (const isoslice::InvalidInput& e) {
    fail(kTarget, "parse_mesh returned an invalid mesh: %s", e.what());
  }
  check_round_trip(mesh, format);
  return 0;
}
