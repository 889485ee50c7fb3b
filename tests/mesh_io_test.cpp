// Tests for core/mesh_io (readers/writers) and core/shapes.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "core/errors.h"
#include "core/mesh.h"
#include "core/mesh_io.h"
#include "core/shapes.h"

namespace isoslice {
namespace {

namespace fs = std::filesystem;

std::string data_path(const std::string& name) { return std::string(ISOSLICE_TEST_DATA) + "/" + name; }

/// A per-test scratch directory (ctest runs tests as parallel processes).
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("isoslice_mesh_io_" + std::to_string(::getpid()) + "_" + info->test_suite_name() + "_" +
            info->name());
    fs::create_directories(dir_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }

 private:
  fs::path dir_;
};

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// Runs `fn`, expects exception type E whose message contains every needle.
template <typename E>
void expect_error(const std::function<void()>& fn, const std::vector<std::string>& needles) {
  try {
    fn();
    ADD_FAILURE() << "no exception thrown";
  } catch (const E& e) {
    std::string what = e.what();
    for (const std::string& n : needles)
      EXPECT_NE(what.find(n), std::string::npos) << "message '" << what << "' lacks '" << n << "'";
  } catch (const std::exception& e) {
    ADD_FAILURE() << "wrong exception type: " << e.what();
  }
}

void expect_read_error(const std::string& path, const std::vector<std::string>& needles) {
  expect_error<InvalidInput>([&] { (void)read_mesh(path); }, needles);
}

void expect_parse_error(const std::string& text, const std::string& ext,
                        const std::vector<std::string>& needles) {
  expect_error<InvalidInput>([&] { (void)parse_mesh(text, ext, "mem." + ext); }, needles);
}

std::vector<uint32_t> tris(std::initializer_list<uint32_t> l) { return l; }

// Little/big-endian byte builders for hand-made binary files.
struct Bytes {
  std::string s;
  bool big = false;
  template <typename T>
  Bytes& put(T v) {
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    bool swap = big != (std::endian::native == std::endian::big);
    if (swap) std::reverse(b, b + sizeof(T));
    s.append(reinterpret_cast<char*>(b), sizeof(T));
    return *this;
  }
};

struct EdgeStats {
  size_t edges = 0;
  size_t boundary = 0;       // undirected edges in one face
  size_t non_manifold = 0;   // undirected edges in three or more faces
  size_t repeated_directed = 0;  // directed edges used twice: inconsistent orientation
};

EdgeStats edge_stats(const TriangleMesh& m) {
  std::map<std::pair<uint32_t, uint32_t>, int> undirected, directed;
  for (size_t f = 0; f < m.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) {
      uint32_t a = m.corner(f, k), b = m.corner(f, (k + 1) % 3);
      ++directed[{a, b}];
      ++undirected[{std::min(a, b), std::max(a, b)}];
    }
  EdgeStats s;
  s.edges = undirected.size();
  for (auto& [e, n] : undirected) {
    if (n == 1) ++s.boundary;
    if (n > 2) ++s.non_manifold;
  }
  for (auto& [e, n] : directed)
    if (n > 1) ++s.repeated_directed;
  return s;
}

long euler_characteristic(const TriangleMesh& m) {
  std::set<uint32_t> used(m.triangles.begin(), m.triangles.end());
  return static_cast<long>(used.size()) - static_cast<long>(edge_stats(m).edges) +
         static_cast<long>(m.num_faces());
}

void expect_closed_manifold(const TriangleMesh& m) {
  EdgeStats s = edge_stats(m);
  EXPECT_EQ(s.boundary, 0u);
  EXPECT_EQ(s.non_manifold, 0u);
  EXPECT_EQ(s.repeated_directed, 0u) << "inconsistent orientation";
}

Vec3 face_normal(const TriangleMesh& m, size_t f) { return face_area_vector(m, f); }
Vec3 face_centroid(const TriangleMesh& m, size_t f) {
  return (1.0 / 3) * (m.vertex(m.corner(f, 0)) + m.vertex(m.corner(f, 1)) + m.vertex(m.corner(f, 2)));
}

/// A small mesh whose values stress exact round trips: non-terminating
/// binary fractions, huge, tiny, subnormal and negative numbers.
TriangleMesh tricky_mesh(bool normals, bool uvs, bool colors) {
  TriangleMesh m;
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(-1, 1);
  const double special[] = {0.1, 1.0 / 3, -2.0 / 7, 1e300, -1e-300, 4.9e-324, 123456789.123456789, 0.0,
                            std::nextafter(1.0, 2.0)};
  for (double s : special) m.positions.push_back(s);
  while (m.positions.size() < 3 * 12) m.positions.push_back(u(rng) * std::pow(10.0, u(rng) * 20));
  const size_t nv = m.num_vertices();
  m.triangles = {0, 1, 2, 2, 1, 3, 4, 5, 6, 6, 7, 8, 9, 10, 11, 0, 1, 2, 0, 2, 11};
  if (normals)
    for (size_t i = 0; i < 3 * nv; ++i) m.normals.push_back(u(rng));
  if (uvs)
    for (size_t i = 0; i < 2 * nv; ++i) m.uvs.push_back(u(rng) * 3);
  if (colors)  // multiples of 1/255 survive PLY's uchar colours exactly
    for (size_t i = 0; i < 4 * nv; ++i) m.colors.push_back(static_cast<float>((i * 37) % 256) / 255.0f);
  return m;
}

void expect_bit_equal(const std::vector<double>& a, const std::vector<double>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (size_t i = 0; i < a.size(); ++i)
    EXPECT_EQ(std::bit_cast<uint64_t>(a[i]), std::bit_cast<uint64_t>(b[i]))
        << what << "[" << i << "]: " << a[i] << " vs " << b[i];
}

// ---------------------------------------------------------------------------
// Topology is never touched: every face survives, in file order.

TEST(MeshIo, NonManifoldEdgeKeepsEveryFace) {
  TriangleMesh m = read_mesh(data_path("nonmanifold_edge.off"));
  EXPECT_EQ(m.num_vertices(), 6u);
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 1, 0, 3, 0, 1, 4, 1, 0, 5}));
  EXPECT_EQ(edge_stats(m).non_manifold, 1u);
}

TEST(MeshIo, TwoFansSharingOneVertexKeepEveryFace) {
  TriangleMesh m = read_mesh(data_path("nonmanifold_fan.obj"));
  EXPECT_EQ(m.num_vertices(), 7u);
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 2, 3, 0, 4, 5, 0, 5, 6}));
}

TEST(MeshIo, DuplicateAndReversedFacesAreKept) {
  TriangleMesh m = read_mesh(data_path("duplicate_faces.obj"));
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 1, 2, 2, 1, 0}));
}

TEST(MeshIo, DegenerateFacesAreKept) {
  TriangleMesh m = read_mesh(data_path("degenerate_face.off"));
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 0, 1, 0, 1, 3}));
}

TEST(MeshIo, NonManifoldFacesSurviveEveryFormatRoundTrip) {
  TempDir tmp;
  TriangleMesh m = read_mesh(data_path("nonmanifold_edge.off"));
  for (const char* ext : {".obj", ".off", ".ply"}) {
    std::string p = tmp.path(std::string("m") + ext);
    write_mesh(m, p);
    TriangleMesh r = read_mesh(p);
    EXPECT_EQ(r.triangles, m.triangles) << ext;
    expect_bit_equal(r.positions, m.positions, ext);
  }
}

TEST(MeshIo, QuadsAndPentagonAreFanTriangulatedFromFirstCorner) {
  TriangleMesh m = read_mesh(data_path("quads.obj"));
  EXPECT_EQ(m.triangles, tris({0, 1, 4, 0, 4, 3, 1, 2, 5, 1, 5, 4, 2, 6, 5, 2, 5, 4, 2, 4, 1}));
}

TEST(MeshIo, OffPentagonIsFanTriangulated) {
  TriangleMesh m = read_mesh(data_path("pentagon.off"));
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 2, 3, 0, 3, 4}));
}

TEST(MeshIo, PlyPolygonsAreFanTriangulated) {
  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
      "property double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
  TriangleMesh m = parse_mesh(ply, "ply", "quad.ply");
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 2, 3}));
}

TEST(MeshIo, NegativeObjIndicesAreRelativeToLatestVertex) {
  TriangleMesh m = read_mesh(data_path("negative_indices.obj"));
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 1, 3, 2}));
}

TEST(MeshIo, ObjCornerReferencesBecomePerVertexAttributes) {
  TriangleMesh m = read_mesh(data_path("attributes.obj"));
  ASSERT_EQ(m.num_vertices(), 3u);
  EXPECT_EQ(m.uvs, (std::vector<double>{0, 0, 1, 0, 0, 1}));
  EXPECT_EQ(m.normals, (std::vector<double>{0, 0, 1, 0, 0, 1, 0, 0, 1}));
  EXPECT_EQ(m.colors, (std::vector<float>{1, 0, 0, 1, 0, 1, 0, 1, 0, 0, 1, 1}));
}

TEST(MeshIo, ObjSlashSyntaxVariantsAllParse) {
  std::string obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1/1 2/1 3/1\n"
                    "f 3/1/1 2/1/1 1/1/1 # comment\n";
  TriangleMesh m = parse_mesh(obj, "obj", "slashes.obj");
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 1, 2, 2, 1, 0}));
  EXPECT_EQ(m.normals.size(), 9u);
  EXPECT_EQ(m.uvs.size(), 6u);
}

TEST(MeshIo, AsciiPlyReadsNormalsUvsColorsAndSkipsOtherProperties) {
  TriangleMesh m = read_mesh(data_path("colors_normals.ply"));
  ASSERT_EQ(m.num_vertices(), 3u);
  EXPECT_EQ(m.triangles, tris({0, 1, 2}));
  EXPECT_EQ(m.normals, (std::vector<double>{0, 0, 1, 0, 0, 1, 0, 0, 1}));
  EXPECT_EQ(m.uvs, (std::vector<double>{0, 0, 1, 0, 0, 1}));
  EXPECT_EQ(m.colors, (std::vector<float>{1, 0, 0, 1, 0, 1, 0, 1, 0, 0, 1, 1}));
}

TEST(MeshIo, BinaryBigEndianPlyIsRead) {
  for (bool big : {false, true}) {
    Bytes b;
    b.big = big;
    b.s = std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
          " 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty double z\n"
          "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
          "element face 2\nproperty list uchar int vertex_indices\nend_header\n";
    const float xy[4][2] = {{0, 0}, {1.5f, 0}, {0, -2.25f}, {1, 1}};
    for (int v = 0; v < 4; ++v)
      b.put(xy[v][0]).put(xy[v][1]).put(0.1 * v).put<uint8_t>(255).put<uint8_t>(0).put<uint8_t>(51).put<uint8_t>(255);
    b.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
    b.put<uint8_t>(4).put<int32_t>(0).put<int32_t>(1).put<int32_t>(3).put<int32_t>(2);
    TriangleMesh m = parse_mesh(b.s, "ply", big ? "be.ply" : "le.ply");
    ASSERT_EQ(m.num_vertices(), 4u) << big;
    EXPECT_EQ(m.vertex(1).x, 1.5);
    EXPECT_EQ(m.vertex(2).y, -2.25);
    EXPECT_EQ(m.vertex(3).z, 0.1 * 3);
    EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 1, 3, 0, 3, 2}));
    ASSERT_EQ(m.colors.size(), 16u);
    EXPECT_FLOAT_EQ(m.colors[2], 0.2f);
  }
}

TEST(MeshIo, AsciiStlMergesExactlyEqualCornersIntoSharedVertices) {
  TriangleMesh m = read_mesh(data_path("cube_ascii.stl"));
  EXPECT_EQ(m.num_vertices(), 8u);
  EXPECT_EQ(m.num_faces(), 12u);
  expect_closed_manifold(m);
  EXPECT_EQ(euler_characteristic(m), 2);
  // Vertices are numbered by first appearance.
  EXPECT_EQ(m.vertex(0), (Vec3{0, 0, 0}));
  EXPECT_EQ(m.vertex(1), (Vec3{0, 1, 0}));
}

TEST(MeshIo, StlMergesNegativeAndPositiveZero) {
  std::string stl = "solid z\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
                    "endloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex -0 0 0\nvertex 0 -1 0\n"
                    "vertex 1 0 -0\nendloop\nendfacet\nendsolid z\n";
  TriangleMesh m = parse_mesh(stl, "stl", "zeros.stl");
  EXPECT_EQ(m.num_vertices(), 4u);
  EXPECT_EQ(m.triangles, tris({0, 1, 2, 0, 3, 1}));
}

TEST(MeshIo, BinaryStlRoundTripSharesVerticesAgain) {
  TempDir tmp;
  TriangleMesh s = make_icosphere(2);
  write_mesh(s, tmp.path("s.stl"));
  TriangleMesh r = read_mesh(tmp.path("s.stl"));
  EXPECT_EQ(r.num_vertices(), s.num_vertices());
  EXPECT_EQ(r.num_faces(), s.num_faces());
  expect_closed_manifold(r);
  // STL stores floats; icosphere vertices are distinct even at float precision.
  for (size_t f = 0; f < s.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) {
      Vec3 a = s.vertex(s.corner(f, k)), b = r.vertex(r.corner(f, k));
      EXPECT_EQ(b.x, static_cast<double>(static_cast<float>(a.x)));
      EXPECT_EQ(b.z, static_cast<double>(static_cast<float>(a.z)));
    }
}

TEST(MeshIo, BinaryStlStartingWithSolidIsReadAsBinary) {
  Bytes b;
  std::string header = "solid but actually binary";
  header.resize(80, ' ');
  b.s = header;
  b.put<uint32_t>(1);
  for (float v : {0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) b.put(v);
  b.put<uint16_t>(0);
  TriangleMesh m = parse_mesh(b.s, "stl", "solid.stl");
  EXPECT_EQ(m.num_faces(), 1u);
  EXPECT_EQ(m.vertex(2), (Vec3{0, 1, 0}));
}

// ---------------------------------------------------------------------------
// Round trips.

class RoundTrip : public ::testing::TestWithParam<std::tuple<std::string, int>> {};

TEST_P(RoundTrip, PositionsAttributesAndFacesSurviveExactly) {
  auto [ext, mask] = GetParam();
  TempDir tmp;
  TriangleMesh m = tricky_mesh(mask & 1, mask & 2, mask & 4);
  std::string p = tmp.path("m" + ext);
  write_mesh(m, p);
  TriangleMesh r = read_mesh(p);
  expect_bit_equal(r.positions, m.positions, "positions");
  EXPECT_EQ(r.triangles, m.triangles);
  expect_bit_equal(r.normals, m.normals, "normals");
  expect_bit_equal(r.uvs, m.uvs, "uvs");
  EXPECT_EQ(r.colors, m.colors);
}

INSTANTIATE_TEST_SUITE_P(Formats, RoundTrip,
                         ::testing::Combine(::testing::Values(".obj", ".off", ".ply"), ::testing::Range(0, 8)),
                         [](const auto& info) {
                           return std::get<0>(info.param).substr(1) + "_attr" +
                                  std::to_string(std::get<1>(info.param));
                         });

TEST(MeshIo, PlyColorsAreQuantizedToBytes) {
  TempDir tmp;
  TriangleMesh m = tricky_mesh(false, false, true);
  m.colors[0] = 0.3f;
  write_mesh(m, tmp.path("c.ply"));
  TriangleMesh r = read_mesh(tmp.path("c.ply"));
  EXPECT_NEAR(r.colors[0], 0.3f, 0.5f / 255);
}

TEST(MeshIo, ExtensionIsCaseInsensitive) {
  TempDir tmp;
  write_file(tmp.path("UPPER.OBJ"), read_file(data_path("quads.obj")));
  EXPECT_EQ(read_mesh(tmp.path("UPPER.OBJ")).num_faces(), 7u);
  write_mesh(make_grid(0, 0, 1, 1, 2, 2), tmp.path("G.Ply"));
  EXPECT_EQ(read_mesh(tmp.path("G.Ply")).num_faces(), 8u);
}

TEST(MeshIo, WrittenObjUsesOneBasedSlashSyntax) {
  TempDir tmp;
  TriangleMesh m = tricky_mesh(true, true, false);
  write_mesh(m, tmp.path("a.obj"));
  EXPECT_NE(read_file(tmp.path("a.obj")).find("\nf 1/1/1 2/2/2 3/3/3\n"), std::string::npos);
  m.uvs.clear();
  write_mesh(m, tmp.path("b.obj"));
  EXPECT_NE(read_file(tmp.path("b.obj")).find("\nf 1//1 2//2 3//3\n"), std::string::npos);
}

TEST(MeshIo, FaceLabelsBecomePlyPropertyAndObjGroupsAndReadBackUnchanged) {
  TempDir tmp;
  TriangleMesh m = make_grid(0, 0, 1, 1, 2, 2);  // 8 faces
  std::vector<uint32_t> labels = {0, 0, 0, 2, 2, 5, 5, 5};
  MeshWriteOptions opts;
  opts.face_labels = labels;
  opts.face_label_name = "band";
  write_mesh(m, tmp.path("l.ply"), opts);
  std::string ply = read_file(tmp.path("l.ply"));
  size_t header_end = ply.find("end_header\n");
  ASSERT_NE(header_end, std::string::npos);
  EXPECT_NE(ply.find("element face 8\nproperty list uchar int vertex_indices\nproperty int band\n"),
            std::string::npos);
  // Binary body: vertices (3 doubles each), then per face 1 + 3*4 + 4 bytes.
  const size_t body = header_end + 11 + m.num_vertices() * 24;
  ASSERT_EQ(ply.size(), body + 8 * 17);
  for (size_t f = 0; f < 8; ++f) {
    int32_t label;
    std::memcpy(&label, ply.data() + body + f * 17 + 13, 4);
    EXPECT_EQ(label, static_cast<int32_t>(labels[f])) << "face " << f;
  }
  TriangleMesh back = read_mesh(tmp.path("l.ply"));
  EXPECT_EQ(back.positions, m.positions);
  EXPECT_EQ(back.triangles, m.triangles);

  write_mesh(m, tmp.path("l.obj"), opts);
  std::string obj = read_file(tmp.path("l.obj"));
  std::vector<std::string> groups;
  for (size_t at = obj.find("\ng "); at != std::string::npos; at = obj.find("\ng ", at + 1))
    groups.push_back(obj.substr(at + 1, obj.find('\n', at + 1) - at - 1));
  EXPECT_EQ(groups, (std::vector<std::string>{"g band_0", "g band_2", "g band_5"}));
  back = read_mesh(tmp.path("l.obj"));
  EXPECT_EQ(back.triangles, m.triangles);

  write_face_labels(labels, tmp.path("l.txt"));
  EXPECT_EQ(read_file(tmp.path("l.txt")), "0\n0\n0\n2\n2\n5\n5\n5\n");
}

TEST(MeshIoErrors, FaceLabelsMustMatchTheFacesAndHaveAPlainName) {
  TempDir tmp;
  TriangleMesh m = make_grid(0, 0, 1, 1, 2, 2);
  std::vector<uint32_t> labels(7, 1);
  MeshWriteOptions opts;
  opts.face_labels = labels;
  EXPECT_THROW(write_mesh(m, tmp.path("a.ply"), opts), InvalidInput);
  labels.push_back(1);
  opts.face_labels = labels;
  opts.face_label_name = "band id";
  EXPECT_THROW(write_mesh(m, tmp.path("a.ply"), opts), InvalidInput);
}

TEST(MeshIo, OffVariantsAndCommentsAreRead) {
  // Counts on the header line, comments, blank lines, integer colours, face colours.
  std::string off = "COFF 3 1 0\n# comment\n\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n"
                    "3 0 1 2 1 0 0\n";
  TriangleMesh m = parse_mesh(off, "off", "c.off");
  EXPECT_EQ(m.triangles, tris({0, 1, 2}));
  EXPECT_EQ(m.colors, (std::vector<float>{1, 0, 0, 1, 0, 1, 0, 1, 0, 0, 1, 1}));
  // A header-less OFF (the keyword is optional).
  EXPECT_EQ(parse_mesh("3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "off", "h.off").num_faces(), 1u);
  // CRLF line endings.
  EXPECT_EQ(parse_mesh("OFF\r\n3 1 0\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n3 0 1 2\r\n", "off", "crlf.off").num_faces(), 1u);
}

// ---------------------------------------------------------------------------
// Errors.

TEST(MeshIoErrors, MissingFileThrowsIoErrorWithReason) {
  expect_error<IoError>([] { (void)read_mesh("/nonexistent/dir/mesh.obj"); },
                        {"cannot open /nonexistent/dir/mesh.obj", "No such file"});
}

TEST(MeshIoErrors, DirectoryThrowsIoError) {
  TempDir tmp;
  fs::create_directories(tmp.path("d.obj"));
  expect_error<IoError>([&] { (void)read_mesh(tmp.path("d.obj")); }, {"d.obj"});
}

TEST(MeshIoErrors, UnknownExtensionListsSupportedFormats) {
  expect_read_error("mesh.xyz", {"mesh.xyz", ".xyz", ".obj", ".off", ".ply", ".stl"});
  expect_read_error("mesh", {"mesh", ".obj"});
}

TEST(MeshIoErrors, EmptyFileIsInvalid) {
  expect_read_error(data_path("empty.off"), {"empty.off", "empty"});
  expect_parse_error("  \n\n", "obj", {"empty"});
  expect_parse_error("", "stl", {"empty"});
  expect_parse_error("", "ply", {"empty"});
}

TEST(MeshIoErrors, FaceWithTwoVerticesNamesFileLineAndFace) {
  expect_read_error(data_path("face_two_vertices.off"), {"face_two_vertices.off:6:", "face 0", "2 vertices"});
  expect_parse_error("v 0 0 0\nv 1 0 0\nf 1 2\n", "obj", {"mem.obj:3:", "face 0", "2 vertices"});
  expect_parse_error("v 0 0 0\nf\n", "obj", {":2:", "0 vertices"});
  expect_parse_error(
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n2 0 1\n",
      "ply", {"mem.ply:14:", "face 1", "2 vertices"});
  expect_parse_error("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\n",
                     "stl", {"facet 0", "2 vertices"});
}

TEST(MeshIoErrors, AsciiPlyValueErrorsNameTheFileLine) {
  // Lines count from the top of the file, header included.
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  expect_parse_error(header + "0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", "ply",
                     {"mem.ply:11:", "expected vertex property", "'x'"});
  expect_parse_error(header + "0 0 0\n1 0 0\n0 1\n", "ply", {"mem.ply:13:", "truncated"});
}

TEST(MeshIoErrors, IndexOutOfRangeNamesFaceAndVertex) {
  expect_read_error(data_path("index_out_of_range.obj"),
                    {"index_out_of_range.obj:4:", "face 0 references vertex 99 of 3"});
  expect_parse_error("OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 3\n", "off",
                     {"mem.off:7:", "face 1 references vertex 3 of 3"});
  expect_parse_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n", "off", {"face 0 references vertex -1 of 3"});
  expect_parse_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "obj", {"face 0 references vertex 0 of 3"});
  expect_parse_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n", "obj", {"face 0 references vertex -4 of 3"});
  expect_parse_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/2 2/1 3/1\n", "obj",
                     {"face 0 references texture coordinate 2 of 1"});
  Bytes b;
  b.s = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar uint vertex_indices\nend_header\n";
  for (int i = 0; i < 9; ++i) b.put(0.0f);
  b.put<uint8_t>(3).put<uint32_t>(0).put<uint32_t>(1).put<uint32_t>(2);
  b.put<uint8_t>(3).put<uint32_t>(0).put<uint32_t>(99).put<uint32_t>(2);
  expect_parse_error(b.s, "ply", {"mem.ply: face 1 references vertex 99 of 3"});
}

TEST(MeshIoErrors, NonFiniteCoordinateNamesVertex) {
  expect_read_error(data_path("nan_vertex.off"), {"nan_vertex.off:4:", "vertex 1", "non-finite"});
  expect_parse_error("v 0 0 0\nv 1 inf 0\n", "obj", {"mem.obj:2:", "vertex 1", "non-finite"});
  expect_parse_error("OFF\n1 0 0\n1e999 0 0\n", "off", {"vertex 0", "non-finite"});
  expect_parse_error(
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
      "end_header\n0 0 0\n0 -nan 0\n",
      "ply", {"mem.ply:9:", "vertex 1", "non-finite"});
  expect_parse_error("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 nan\nvertex 0 1 0\n"
                     "endloop\nendfacet\n",
                     "stl", {"facet 0", "non-finite"});
}

TEST(MeshIoErrors, TruncatedFilesAreInvalid) {
  expect_read_error(data_path("truncated.off"), {"truncated.off", "truncated", "50 vertices"});
  expect_parse_error("OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "off", {"truncated", "2 faces"});
  expect_parse_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1", "off", {"declares 3 vertices but lists 2"});
  expect_parse_error("OFF\n", "off", {"truncated", "vertex count"});
  expect_parse_error("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n", "ply", {"end_header"});
  expect_parse_error("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                     "property float z\nend_header\n1 2 3\n4 5\n",
                     "ply", {"truncated"});
  Bytes b;
  b.s = "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  b.put(0.f).put(0.f).put(0.f).put<uint8_t>(3).put<int32_t>(0);
  expect_parse_error(b.s, "ply", {"truncated"});
  expect_parse_error("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n", "stl", {"truncated"});
  std::string stl(84, '\0');
  stl[80] = 2;  // two triangles declared, none present
  expect_parse_error(stl, "stl", {"truncated", "2 triangles"});
  expect_parse_error(std::string(40, 'x'), "stl", {"truncated"});
}

TEST(MeshIoErrors, HugeHeaderCountsFailFastWithoutAllocating) {
  expect_parse_error("OFF\n4000000000 4000000000 0\n0 0 0\n", "off", {"truncated"});
  expect_parse_error("OFF\n99999999999 1 0\n", "off", {"too many vertices"});
  expect_parse_error("ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty double x\n"
                     "property double y\nproperty double z\nend_header\n",
                     "ply", {"truncated", "4000000000"});
  expect_parse_error("ply\nformat ascii 1.0\nelement vertex 4000000000\nproperty double x\n"
                     "property double y\nproperty double z\nend_header\n1 2 3\n",
                     "ply", {"truncated"});
  std::string stl(84, '\0');
  stl[80] = stl[81] = stl[82] = stl[83] = '\xff';
  expect_parse_error(stl, "stl", {"truncated", "4294967295 triangles"});
}

TEST(MeshIoErrors, MalformedTokensAreInvalid) {
  expect_parse_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "obj", {"mem.obj:4:", "bad vertex reference", "'x'"});
  expect_parse_error("v 0 zero 0\n", "obj", {"mem.obj:1:", "vertex 0", "'zero'"});
  expect_parse_error("v 0 0\n", "obj", {"vertex 0 has 2 coordinates"});
  expect_parse_error("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2.5\n", "off", {"bad vertex index"});
  expect_parse_error("OFF BINARY\n", "off", {"binary OFF"});
  expect_parse_error("4OFF\n", "off", {"unsupported OFF variant"});
  expect_parse_error("NOFF\n1 0 0\n0 0 0\n", "off", {"vertex 0 has 3 values (expected 6)"});
  expect_parse_error("not a ply\n", "ply", {"not a PLY file"});
  expect_parse_error("ply\nformat xml 1.0\nend_header\n", "ply", {"unknown PLY format"});
  expect_parse_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n", "ply",
                     {"mem.ply:4:", "unknown property type"});
  expect_parse_error("solid x\nfacet normal 0 0 1\nouter loop\nvortex 0 0 0\n", "stl", {"'vortex'"});
}

TEST(MeshIoErrors, WriteToUnwritablePathThrowsIoError) {
  expect_error<IoError>([] { write_mesh(make_grid(0, 0, 1, 1, 1, 1), "/nonexistent/dir/out.obj"); },
                        {"/nonexistent/dir/out.obj"});
  expect_error<IoError>([] { write_mesh(make_grid(0, 0, 1, 1, 1, 1), "/tmp/out.xyz"); }, {".obj"});
}

TEST(MeshIoErrors, EveryTruncationOfValidFilesFailsCleanly) {
  // Cut valid files at every byte: each prefix either parses or throws
  // InvalidInput; nothing crashes or throws anything else.
  TempDir tmp;
  TriangleMesh m = tricky_mesh(true, true, true);
  m.positions.resize(3 * 5);
  m.normals.resize(3 * 5);
  m.uvs.resize(2 * 5);
  m.colors.resize(4 * 5);
  m.triangles = {0, 1, 2, 2, 3, 4};
  for (const char* ext : {"obj", "off", "ply", "stl"}) {
    write_mesh(m, tmp.path(std::string("m.") + ext));
    std::string full = read_file(tmp.path(std::string("m.") + ext));
    for (size_t n = 0; n < full.size(); ++n) {
      try {
        TriangleMesh r = parse_mesh(std::string_view(full).substr(0, n), ext, "cut");
        validate_mesh(r);
      } catch (const InvalidInput&) {
      } catch (const std::exception& e) {
        ADD_FAILURE() << ext << " cut at " << n << ": " << e.what();
      }
    }
  }
}

TEST(MeshIoErrors, RandomByteFlipsFailCleanly) {
  TempDir tmp;
  TriangleMesh m = make_icosphere(1);
  std::mt19937 rng(7);
  for (const char* ext : {"obj", "off", "ply", "stl"}) {
    write_mesh(m, tmp.path(std::string("m.") + ext));
    const std::string full = read_file(tmp.path(std::string("m.") + ext));
    for (int trial = 0; trial < 300; ++trial) {
      std::string s = full;
      for (int k = 0; k < 4; ++k) s[rng() % s.size()] = static_cast<char>(rng());
      try {
        validate_mesh(parse_mesh(s, ext, "flip"));
      } catch (const InvalidInput&) {
      } catch (const std::exception& e) {
        ADD_FAILURE() << ext << ": " << e.what();
      }
    }
  }
}

// ---------------------------------------------------------------------------
// Shapes.

TEST(Shapes, IcosphereHasTwentyTimesFourToTheSFaces) {
  for (int s = 0; s <= 4; ++s) {
    TriangleMesh m = make_icosphere(s);
    size_t p = size_t{1} << (2 * s);
    EXPECT_EQ(m.num_faces(), 20 * p) << s;
    EXPECT_EQ(m.num_vertices(), 10 * p + 2) << s;  // shared midpoints: no duplicates
    validate_mesh(m);
  }
}

TEST(Shapes, IcosphereIsClosedOutwardManifoldWithEulerCharacteristicTwo) {
  for (int s = 0; s <= 3; ++s) {
    TriangleMesh m = make_icosphere(s, 2.5);
    expect_closed_manifold(m);
    EXPECT_EQ(euler_characteristic(m), 2) << s;
    for (size_t f = 0; f < m.num_faces(); ++f) EXPECT_GT(dot(face_normal(m, f), face_centroid(m, f)), 0);
  }
}

TEST(Shapes, IcosphereVerticesLieOnTheSphere) {
  const double r = 3.7;
  TriangleMesh m = make_icosphere(4, r);
  for (size_t v = 0; v < m.num_vertices(); ++v) EXPECT_NEAR(norm(m.vertex(v)), r, 1e-14 * r);
}

TEST(Shapes, IcosphereAreaApproachesSphereArea) {
  const double r = 2;
  const double exact = 4 * std::numbers::pi * r * r;
  double prev_err = 1;
  for (int s = 1; s <= 5; ++s) {
    double err = std::abs(surface_area(make_icosphere(s, r)) - exact) / exact;
    EXPECT_LT(err, prev_err);
    prev_err = err;
  }
  EXPECT_LT(prev_err, 2e-3);
}

TEST(Shapes, TorusIsClosedOutwardManifoldWithEulerCharacteristicZero) {
  const double R = 2, r = 0.5;
  TriangleMesh m = make_torus(R, r, 48, 24);
  EXPECT_EQ(m.num_faces(), 2u * 48 * 24);
  EXPECT_EQ(m.num_vertices(), 48u * 24);
  expect_closed_manifold(m);
  EXPECT_EQ(euler_characteristic(m), 0);
  for (size_t f = 0; f < m.num_faces(); ++f) {
    Vec3 c = face_centroid(m, f);
    double rho = std::hypot(c.x, c.y);
    Vec3 core = {R * c.x / rho, R * c.y / rho, 0};  // nearest point of the tube's core circle
    EXPECT_GT(dot(face_normal(m, f), c - core), 0);
  }
  double exact = 4 * std::numbers::pi * std::numbers::pi * R * r;
  EXPECT_NEAR(surface_area(make_torus(R, r, 128, 64)), exact, 2e-3 * exact);
}

TEST(Shapes, GridIsAnUpwardDiskWithTwoTrianglesPerCell) {
  TriangleMesh m = make_grid(-1, 2, 3, 5, 4, 3);
  EXPECT_EQ(m.num_faces(), 2u * 4 * 3);
  EXPECT_EQ(m.num_vertices(), 5u * 4);
  EdgeStats s = edge_stats(m);
  EXPECT_EQ(s.boundary, 2u * (4 + 3));
  EXPECT_EQ(s.non_manifold, 0u);
  EXPECT_EQ(s.repeated_directed, 0u);
  EXPECT_EQ(euler_characteristic(m), 1);
  for (size_t f = 0; f < m.num_faces(); ++f) EXPECT_GT(face_normal(m, f).z, 0);
  EXPECT_NEAR(surface_area(m), 4.0 * 3.0, 1e-12);
  Box3 b = bounding_box(m);
  EXPECT_EQ(b.lo, (Vec3{-1, 2, 0}));
  EXPECT_EQ(b.hi, (Vec3{3, 5, 0}));
  // A reversed range keeps the normal at +z.
  TriangleMesh rev = make_grid(1, 0, 0, 1, 2, 2);
  for (size_t f = 0; f < rev.num_faces(); ++f) EXPECT_GT(face_normal(rev, f).z, 0);
}

TEST(Shapes, OpenConeIsAnOutwardDiskWithEulerCharacteristicOne) {
  for (double h : {2.0, -1.5}) {
    TriangleMesh m = make_open_cone(h, 32, 5);
    EXPECT_EQ(m.num_vertices(), 1u + 32 * 5);
    EXPECT_EQ(m.num_faces(), 32u * (2 * 5 - 1));
    EdgeStats s = edge_stats(m);
    EXPECT_EQ(s.boundary, 32u);  // the rim
    EXPECT_EQ(s.non_manifold, 0u);
    EXPECT_EQ(s.repeated_directed, 0u);
    EXPECT_EQ(euler_characteristic(m), 1);
    for (size_t f = 0; f < m.num_faces(); ++f) {
      Vec3 c = face_centroid(m, f);
      EXPECT_GT(dot(face_normal(m, f), Vec3{c.x, c.y, 0}), 0) << "h " << h << " face " << f;
    }
    double exact = std::numbers::pi * std::sqrt(1 + h * h);  // lateral area, unit base radius
    EXPECT_NEAR(surface_area(make_open_cone(h, 256, 8)), exact, 1e-3 * exact);
  }
}

TEST(Shapes, BadParametersAreInvalidInput) {
  EXPECT_THROW(make_icosphere(-1), InvalidInput);
  EXPECT_THROW(make_icosphere(2, 0), InvalidInput);
  EXPECT_THROW(make_torus(1, 2, 8, 8), InvalidInput);
  EXPECT_THROW(make_torus(2, 1, 2, 8), InvalidInput);
  EXPECT_THROW(make_grid(0, 0, 1, 1, 0, 1), InvalidInput);
  EXPECT_THROW(make_open_cone(1, 2, 1), InvalidInput);
}

TEST(Shapes, ShapesSurviveWriteAndReadUnchanged) {
  TempDir tmp;
  for (const TriangleMesh& m : {make_icosphere(3), make_torus(3, 1, 16, 8), make_open_cone(1, 12, 3)})
    for (const char* ext : {".obj", ".off", ".ply"}) {
      write_mesh(m, tmp.path(std::string("s") + ext));
      TriangleMesh r = read_mesh(tmp.path(std::string("s") + ext));
      expect_bit_equal(r.positions, m.positions, ext);
      EXPECT_EQ(r.triangles, m.triangles) << ext;
    }
}

// ---------------------------------------------------------------------------
// Speed: a 1M-face text mesh should read in about a second.

TEST(MeshIoPerf, MillionFaceObjAndOffReadQuickly) {
  TempDir tmp;
  TriangleMesh m = make_grid(0, 0, 1, 1, 708, 708);  // 1,002,528 triangles
  for (const char* ext : {".obj", ".off", ".ply"}) {
    std::string p = tmp.path(std::string("big") + ext);
    write_mesh(m, p);
    auto t0 = std::chrono::steady_clock::now();
    TriangleMesh r = read_mesh(p);
    double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.num_faces(), m.num_faces());
    std::printf("read %zu faces from %s in %.3f s\n", r.num_faces(), ext, s);
    EXPECT_LT(s, 5.0) << ext;  // generous: shared CI machines; ~0.3 s expected in Release
  }
}

TEST(CoordinateRange, HugeCoordinatesAreRejectedWithTheVertex) {
  // Finite but huge: fine for the readers, too large for the predicates.
  TriangleMesh m;
  m.positions = {0, 0, 0, 1, 0, 0, 0, 8.9e307, 0};
  m.triangles = {0, 1, 2};
  EXPECT_NO_THROW(validate_mesh(m));
  try {
    check_coordinate_range(m);
    FAIL() << "accepted a coordinate of 8.9e307";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("vertex 2"), std::string::npos) << e.what();
  }
  m.positions[7] = -1e29;
  EXPECT_NO_THROW(check_coordinate_range(m));
}

// An element without properties has nothing to skip, whatever its count
// (found by mesh_io_fuzz: a count of 4e12 spun in the skip loop for hours).
TEST(MeshIo, PlyElementWithoutPropertiesIsSkippedAtOnce) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nelement junk 4000000000000\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  TriangleMesh m = parse_mesh(ply, "ply", "junk.ply");
  EXPECT_EQ(m.num_vertices(), 3u);
  EXPECT_EQ(m.num_faces(), 1u);
}

}  // namespace
}  // namespace isoslice
