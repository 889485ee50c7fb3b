// Writes the seed corpora of the fuzz targets but the expression's (whose
// seeds are plain text): fuzz_make_seeds DIR TEST_DATA writes DIR/core/,
// DIR/wire/, DIR/mesh_io/ and DIR/field_io/, some from the meshes and data
// files of TEST_DATA (tests/data). The seeds are small, generic
// cases: a tetrahedron, a triangle, a cube, an octahedron, a few fields.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <unistd.h>
#include <vector>

#include "core/mesh.h"
#include "core/mesh_io.h"
#include "proto/wire.h"
#include "tests/fuzz/core_input.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = isoslice::v1;
using isoslice::TriangleMesh;
using namespace isoslice::fuzz;

void write_file(const fs::path& path, const std::string& bytes) {
  fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(1);
  }
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

TriangleMesh make_mesh(std::vector<double> p, std::vector<uint32_t> t) {
  TriangleMesh m;
  m.positions = std::move(p);
  m.triangles = std::move(t);
  return m;
}

// Closed and consistently oriented (outward), except the triangle.
TriangleMesh tetrahedron() {
  return make_mesh({0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3});
}
TriangleMesh triangle() { return make_mesh({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 2}); }
TriangleMesh square() { return make_mesh({-1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0}, {0, 1, 2, 0, 2, 3}); }
TriangleMesh cube() {
  return make_mesh({-1, -1, -1, 1, -1, -1, 1, 1, -1, -1, 1, -1, -1, -1, 1, 1, -1, 1, 1, 1, 1, -1, 1, 1},
                   {0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                    1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6, 3, 0, 4, 3, 4, 7});
}
TriangleMesh octahedron() {
  return make_mesh({1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1},
                   {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5});
}

// ---- core ------------------------------------------------------------------

// Encodes CoreInput's layout (core_input.h).
struct CoreSeed {
  std::string b;
  void u8(int v) { b.push_back(static_cast<char>(static_cast<uint8_t>(v))); }
  // Bytes::number with exponent 0: v * 8192 rounded, |v| < 4.
  void number(double v) {
    const long m = std::lround(v * 8192);
    u8(0);
    u8(static_cast<int>(m & 0xff));
    u8(static_cast<int>((m >> 8) & 0xff));
  }
  void op(ExprOp o) { u8(o); }
  void constant(double v) {  // expression_constant's b < 200 range: (b - 100) / 16
    op(kConst);
    u8(static_cast<int>(std::lround(v * 16 + 100)));
  }
};

struct CoreCase {
  const char* name;
  TriangleMesh mesh;
  int flags;     // core_input.h flags byte
  int sampling;  // samples (power) or subdivisions - 1 (PLM)
  int tolerance_exponent;
  std::function<void(CoreSeed&)> field;  // expression nodes, or vertex values
  std::vector<double> isovalues;
};

std::string encode(const CoreCase& c) {
  CoreSeed s;
  const size_t nv = c.mesh.num_vertices(), nf = c.mesh.num_faces();
  s.u8(c.flags);
  s.u8(c.sampling);
  s.u8(static_cast<int>(nv - 3));
  s.u8(static_cast<int>(nf - 1));
  s.u8(static_cast<int>(c.isovalues.size() - 1));
  s.u8(c.tolerance_exponent - 1);
  for (double p : c.mesh.positions) s.number(p);
  for (uint32_t t : c.mesh.triangles) s.u8(static_cast<int>(t));
  c.field(s);
  for (double v : c.isovalues) s.number(v);
  // The seed must decode to what it says.
  const CoreInput back = CoreInput::decode(reinterpret_cast<const uint8_t*>(s.b.data()), s.b.size());
  if (back.mesh.num_vertices() != nv || back.mesh.num_faces() != nf || back.mesh.triangles != c.mesh.triangles ||
      back.isovalues.size() != c.isovalues.size()) {
    std::fprintf(stderr, "core seed %s does not decode back\n", c.name);
    std::exit(1);
  }
  std::printf("core/%s: %s\n", c.name, back.describe().c_str());
  return s.b;
}

enum Flags { kHiddenOff = 0, kHiddenAuto = 1, kHiddenFull = 2, kNormalize = 4, kCut = 8, kTolerance = 16,
             kPlm = 32, kVertexValues = 64, kLinear = 128 };

void core_seeds(const fs::path& dir) {
  auto values = [](std::vector<double> v) { return [v](CoreSeed& s) { for (double x : v) s.number(x); }; };
  const std::vector<CoreCase> cases = {
      {"tetrahedron-plane", tetrahedron(), kHiddenAuto | kCut, 4, 1,
       [](CoreSeed& s) { s.op(kAdd), s.op(kX), s.op(kY); }, {0.3}},
      {"tetrahedron-sphere-full", tetrahedron(), kHiddenFull | kCut, 6, 1,
       [](CoreSeed& s) { s.op(kRadius); }, {0.2, 0.5}},
      {"triangle-circle", triangle(), kHiddenAuto, 10, 1,
       [](CoreSeed& s) { s.op(kSqrt), s.op(kRadius); }, {0.4}},
      {"triangle-sin", triangle(), kHiddenAuto | kCut | kTolerance, 8, 3,
       [](CoreSeed& s) { s.op(kSin), s.op(kMul), s.constant(5), s.op(kX); }, {0, 0.5}},
      {"square-quotient", square(), kHiddenFull, 3, 1,
       [](CoreSeed& s) { s.op(kDiv), s.op(kY), s.op(kAdd), s.op(kIntPow), s.op(kX), s.u8(2), s.constant(0.5); },
       {0.25, -0.5}},
      {"cube-sphere", cube(), kHiddenAuto | kCut, 5, 1, [](CoreSeed& s) { s.op(kRadius); }, {1.5, 2.5}},
      {"cube-cos-normalized", cube(), kHiddenFull | kNormalize, 4, 1,
       [](CoreSeed& s) { s.op(kCos), s.op(kMul), s.constant(2), s.op(kZ); }, {0.1}},
      {"cube-pow-plm", cube(), kPlm | kCut, 3, 1,
       [](CoreSeed& s) { s.op(kPow), s.op(kAbs), s.op(kX), s.constant(1.5); }, {0.5}},
      {"octahedron-saddle", octahedron(), kHiddenAuto | kCut | kTolerance, 6, 2,
       [](CoreSeed& s) { s.op(kSub), s.op(kMul), s.op(kX), s.op(kX), s.op(kMul), s.op(kY), s.op(kY); },
       {0.1, -0.1, 0.3}},
      {"octahedron-values", octahedron(), kHiddenAuto | kVertexValues | kCut, 6, 1,
       values({1, -1, 0.5, -0.5, 0.25, -0.75}), {0.1}},
      {"square-values-normalized", square(), kHiddenFull | kVertexValues | kNormalize, 8, 1,
       values({0, 1, 2, 1}), {0.5, 1.5}},
      {"triangle-values-linear-plm", triangle(), kPlm | kVertexValues | kLinear, 4, 1,
       values({-1, 1, 0.5}), {0}},
      {"tetrahedron-values-off", tetrahedron(), kHiddenOff | kVertexValues | kCut, 2, 1,
       values({0, 1, 2, 3}), {1.5}},
  };
  for (const CoreCase& c : cases) write_file(dir / "core" / (std::string(c.name) + ".bin"), encode(c));
}

// ---- wire ------------------------------------------------------------------

// A call's messages in wire_fuzz's record format.
struct WireSeed {
  std::string b;
  void record(const google::protobuf::Message& m, bool upload, bool last = false) {
    const std::string bytes = m.SerializeAsString();
    b.push_back(static_cast<char>((upload ? 1 : 0) | (last ? 2 : 0)));
    b.push_back(static_cast<char>(bytes.size() & 0xff));
    b.push_back(static_cast<char>(bytes.size() >> 8));
    b += bytes;
  }
  void mesh(const TriangleMesh& m, bool upload, size_t elements = isoslice::wire::kChunkElements, bool f32 = false) {
    isoslice::wire::for_each_mesh_chunk(
        m,
        [&](v1::MeshChunk&& c) {
          if (upload) {
            v1::UploadInput in;
            *in.mutable_mesh() = std::move(c);
            record(in, true);
          } else {
            v1::JobInput in;
            *in.mutable_mesh() = std::move(c);
            record(in, false);
          }
        },
        elements, f32);
  }
  void data(const isoslice::FieldSpec& spec) {
    isoslice::wire::for_each_data_chunk(spec, [&](v1::DataChunk&& c) {
      v1::JobInput in;
      *in.mutable_data() = std::move(c);
      record(in, false);
    });
  }
};

v1::JobInput job_header(const TriangleMesh& m, std::vector<double> isovalues) {
  v1::JobInput in;
  v1::JobHeader* h = in.mutable_header();
  *h->mutable_mesh() = isoslice::wire::mesh_info(m);
  for (double c : isovalues) h->add_isovalues(c);
  h->mutable_options()->set_samples(4);
  h->mutable_outputs()->set_polylines(true);
  h->set_mesh_name("seed");
  return in;
}

// A job with the field of `spec` (its description and data chunks).
std::string data_job(const TriangleMesh& m, const isoslice::FieldSpec& spec, std::vector<double> isovalues,
                     const std::function<void(v1::JobHeader&)>& edit = {}) {
  WireSeed s;
  v1::JobInput h = job_header(m, isovalues);
  *h.mutable_header()->mutable_field() = isoslice::wire::field_description(spec);
  if (edit) edit(*h.mutable_header());
  s.record(h, false);
  s.mesh(m, false);
  s.data(spec);
  return s.b;
}

void wire_seeds(const fs::path& dir) {
  using Kind = isoslice::FieldSpec::Kind;
  auto out = [&](const char* name, const std::string& b) { write_file(dir / "wire" / (std::string(name) + ".bin"), b); };
  const TriangleMesh tet = tetrahedron(), oct = octahedron(), sq = square();

  isoslice::FieldSpec expr;
  expr.expression = "x + y";
  out("expression-tetrahedron", data_job(tet, expr, {0.3}));
  out("expression-cut-full", data_job(oct, expr, {0.1, 0.4}, [](v1::JobHeader& h) {
        h.mutable_outputs()->set_cut(true);
        h.mutable_options()->set_hidden_search(v1::ExtractOptions::HIDDEN_SEARCH_FULL);
      }));
  out("expression-plm-normalize", data_job(tet, expr, {0.2}, [](v1::JobHeader& h) {
        h.set_normalize(true);
        h.mutable_options()->set_method(v1::PLM);
        h.mutable_options()->set_plm_subdivisions(3);
        h.mutable_options()->set_tolerance(0.01);
      }));

  isoslice::FieldSpec vv;
  vv.kind = Kind::vertex_values;
  vv.vertex_values = std::vector<double>{1, -1, 0.5, -0.5, 0.25, -0.75};
  out("vertex-values", data_job(oct, vv, {0.1}));
  vv.vertex_gradients = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  vv.linear = true;
  out("vertex-values-gradients-shard", data_job(oct, vv, {0.0}, [](v1::JobHeader& h) {
        h.set_face_begin(2);
        h.set_face_end(6);
        h.mutable_outputs()->set_pieces(true);
      }));

  isoslice::FieldSpec grid;
  grid.kind = Kind::grid;
  isoslice::Grid3 g;
  g.origin = {-1, -1, -1};
  g.spacing = {2, 2, 2};
  g.dims = {2, 2, 2};
  g.values = {0, 1, 1, 2, 1, 2, 2, 3};
  grid.grid = g;
  out("grid", data_job(oct, grid, {1.5}));

  isoslice::FieldSpec sdf;
  sdf.kind = Kind::mesh_distance;
  sdf.reference_mesh = tet;
  out("mesh-distance", data_job(oct, sdf, {0.1}, [](v1::JobHeader& h) { h.mutable_outputs()->set_cut(true); }));

  isoslice::FieldSpec udf;
  udf.kind = Kind::point_cloud_distance;
  udf.points = std::vector<isoslice::Vec3>{{0, 0, 0}, {0.5, 0.5, 0.5}};
  out("point-cloud", data_job(sq, udf, {0.7}));

  isoslice::FieldSpec geo;
  geo.kind = Kind::geodesic;
  geo.geodesic_sources = std::vector<isoslice::GeodesicSource>{isoslice::GeodesicSource::at_vertex(0),
                                                               isoslice::GeodesicSource::on_face(3, {0.2, 0.3, 0.5})};
  out("geodesic", data_job(oct, geo, {1.0}));

  {
    // An upload with every attribute (f32 values, small chunks), then a job
    // on the cached mesh by "#0", normalized.
    TriangleMesh m = tet;
    m.normals = {0, 0, -1, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    m.uvs = {0, 0, 1, 0, 0, 1, 0.5, 0.5};
    m.colors = {1, 0, 0, 1, 0, 1, 0, 1, 0, 0, 1, 1, 1, 1, 1, 1};
    WireSeed s;
    v1::UploadInput up;
    *up.mutable_header()->mutable_mesh() = isoslice::wire::mesh_info(m);
    up.mutable_header()->set_name("seed");
    s.record(up, true);
    s.mesh(m, true, 5, true);
    v1::JobInput h = job_header(m, {0.25});
    h.mutable_header()->clear_mesh();
    h.mutable_header()->set_mesh_id("#0");
    h.mutable_header()->set_normalize(true);
    h.mutable_header()->mutable_field()->mutable_expression()->set_expression("sphere");
    s.record(h, false);
    out("upload-then-cached-job", s.b);
  }
  {
    // Two jobs on one input: the second header arrives alone and fails.
    WireSeed s;
    s.b = data_job(tet, expr, {0.3});
    s.b[0] |= 2;
    v1::JobInput h = job_header(tet, {0.5});
    h.mutable_header()->mutable_field()->mutable_expression()->set_expression("torus");
    s.record(h, false, true);
    out("two-jobs", s.b);
  }
}

// ---- mesh_io and field_io --------------------------------------------------

void file_seeds(const fs::path& dir, const fs::path& test_data) {
  // mesh_io: the first byte picks the format (0 off, 1 obj, 2 ply, 3 stl).
  auto mesh_seed = [&](const std::string& name, int format, const std::string& file) {
    write_file(dir / "mesh_io" / name, std::string(1, static_cast<char>(format)) + file);
  };
  const fs::path tmp = fs::temp_directory_path() / ("isoslice-seeds-" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  TriangleMesh attrs = tetrahedron();
  attrs.normals = {0, 0, -1, 1, 0, 0, 0, 1, 0, 0, 0, 1};
  attrs.uvs = {0, 0, 1, 0, 0, 1, 0.5, 0.5};
  attrs.colors = {1, 0, 0, 1, 0, 1, 0, 1, 0, 0, 1, 1, 1, 1, 1, 0.5};
  for (const char* ext : {"off", "obj", "ply", "stl"}) {
    const fs::path p = tmp / (std::string("m.") + ext);
    isoslice::write_mesh(attrs, p.string());
    const int format = std::string(ext) == "off" ? 0 : std::string(ext) == "obj" ? 1 : std::string(ext) == "ply" ? 2 : 3;
    mesh_seed(std::string("written-attributes.") + ext, format, read_file(p));
  }
  for (const auto& e : fs::directory_iterator(test_data)) {
    const std::string ext = e.path().extension().string();
    const int format = ext == ".off" ? 0 : ext == ".obj" ? 1 : ext == ".ply" ? 2 : ext == ".stl" ? 3 : -1;
    if (format >= 0) mesh_seed("data-" + e.path().filename().string(), format, read_file(e.path()));
  }
  fs::remove_all(tmp);

  // field_io grids: selector 3 (.grid), 4 (.nrrd), 5 (.nhdr); then the
  // header's length (2 bytes) and the header; the rest is d.raw.
  auto grid_seed = [&](const std::string& name, int selector, const std::string& header, const std::string& raw) {
    std::string b(1, static_cast<char>(selector));
    b.push_back(static_cast<char>(header.size() & 0xff));
    b.push_back(static_cast<char>(header.size() >> 8));
    write_file(dir / "field_io" / name, b + header + raw);
  };
  std::string raw;
  for (int i = 0; i < 8; ++i) {
    const float v = static_cast<float>(i % 3) - 0.5f;
    char bytes[4];
    std::memcpy(bytes, &v, 4);
    raw.append(bytes, 4);
  }
  grid_seed("grid-header", 3, "# seed\ndims 2 2 2\norigin -1 -1 -1\nspacing 2 2 2\ndata d.raw\n", raw);
  grid_seed("grid-trilinear-nan-outside", 3 | (3 << 3), "dims 2 2 2\nspacing 0.5 1 2\ndata d.raw\n", raw);
  const std::string nrrd =
      "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nendian: little\n"
      "space origin: (-1,-1,-1)\nspace directions: (2,0,0) (0,2,0) (0,0,2)\n";
  grid_seed("nrrd-attached", 4, nrrd + "\n" + raw, "");
  grid_seed("nrrd-detached", 5, nrrd + "data file: d.raw\n\n", raw);
  grid_seed("nrrd-byte-skip-spacings", 4,
            "NRRD0005\n# c\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nendian: little\n"
            "spacings: 1 1 1\nbyte skip: 4\ndata file: d.raw\n\n",
            "skip" + raw);
  std::string ramp = read_file(test_data / "grid_ramp.grid");
  ramp.replace(ramp.find("grid_ramp.raw"), 13, "d.raw");  // the target's data file
  grid_seed("data-grid_ramp.grid", 3, ramp, read_file(test_data / "grid_ramp.raw"));
  grid_seed("data-grid_ramp.nrrd", 4, read_file(test_data / "grid_ramp.nrrd"), "");

  // field_io text readers: selector 0 vertex values (then the expected
  // count), 1 geodesic sources (bit 3: heat), 2 point clouds (bits 3-4: xyz,
  // ply, obj, off).
  auto text_seed = [&](const std::string& name, std::string prefix, const std::string& text) {
    write_file(dir / "field_io" / name, prefix + text);
  };
  text_seed("vertex-values", std::string("\0\4", 2), "1.5\n# comment\n-2e-3\n\n+4\n0.1 # last\n");
  text_seed("vertex-values-data", std::string("\0\4", 2), read_file(test_data / "vertex_values_square.txt"));
  text_seed("geodesic-ids", "\1", "0, 3 5\n");
  text_seed("geodesic-lines", "\1", "# sources\nv 1\nf 2 0.25 0.25 0.5\n");
  text_seed("geodesic-heat", "\x09", "v 0\nv 4\n");
  text_seed("points-xyz", "\2", "# x y z\n0 0 0\n1,2,3\n0.5\t0.5 0.5 1 0 0 // normal\n");
  text_seed("points-ply", "\x0a",
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
            "property float z\nend_header\n0 0 0\n1 1 1\n");
  text_seed("points-obj", "\x12", "v 0 0 0\nv 1 0 0\nv 0 2 0\n");
  text_seed("points-off", "\x1a", "OFF\n2 0 0\n0 0 0\n3 2 1\n");
  for (const char* name : {"udf_square.xyz", "udf_short_line.xyz", "udf_nan.xyz"})
    text_seed(std::string("data-") + name, "\2", read_file(test_data / name));
  text_seed("data-udf_inf.ply", "\x0a", read_file(test_data / "udf_inf.ply"));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: fuzz_make_seeds CORPUS_DIR TEST_DATA_DIR\n");
    return 2;
  }
  const fs::path dir = argv[1];
  core_seeds(dir);
  wire_seeds(dir);
  file_seeds(dir, argv[2]);
  return 0;
}
