#include "core/polyline_io.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "core/errors.h"

namespace isoslice {
namespace {

// Two isovalues plus an empty third: an open polyline and a closed triangle
// for iso 0, nothing for iso 1, one open polyline for iso 2.
IsolineResult sample_result() {
  IsolineResult r;
  r.isovalues = {0.5, -1.25, 3};
  Polyline open;
  open.iso = 0;
  open.points = {{0, 0, 0}, {1, 0.5, -2}, {0.1, 1e-300, 123456789.125}};
  Polyline loop;
  loop.iso = 0;
  loop.closed = true;
  loop.points = {{1, 1, 1}, {2, 1, 1}, {2, 2, 1}};
  Polyline last;
  last.iso = 2;
  last.points = {{-1, -1, -1}, {-2, -2, -2}};
  r.polylines = {open, loop, last};
  r.stats.polylines = 3;
  r.stats.closed_polylines = 1;
  r.stats.points = 8;
  return r;
}

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("isoslice_polyline_io_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(PolylineObj, ExactText) {
  const std::string expected =
      "# isoslice polylines: 3 isovalues, 3 polylines, 8 points\n"
      "o iso_0\n"
      "# isovalue 0 = 0.5\n"
      "v 0 0 0\n"
      "v 1 0.5 -2\n"
      "v 0.1 1e-300 123456789.125\n"
      "v 1 1 1\n"
      "v 2 1 1\n"
      "v 2 2 1\n"
      "l 1 2 3\n"
      "l 4 5 6 4\n"
      "o iso_1\n"
      "# isovalue 1 = -1.25\n"
      "o iso_2\n"
      "# isovalue 2 = 3\n"
      "v -1 -1 -1\n"
      "v -2 -2 -2\n"
      "l 7 8\n";
  EXPECT_EQ(polylines_obj_string(sample_result()), expected);
}

TEST(PolylineObj, EveryIsovalueGetsAGroupEvenWithoutPolylines) {
  IsolineResult r;
  r.isovalues = {1, 2};
  EXPECT_EQ(polylines_obj_string(r),
            "# isoslice polylines: 2 isovalues, 0 polylines, 0 points\n"
            "o iso_0\n# isovalue 0 = 1\n"
            "o iso_1\n# isovalue 1 = 2\n");
}

TEST(PolylineObj, FileMatchesStringAndRoundTripsExactly) {
  IsolineResult r = sample_result();
  // Values that need all 17 digits to survive.
  r.polylines[0].points[1] = {0.1 + 0.2, std::nextafter(1.0, 2.0), -1.0 / 3.0};
  const std::string path = temp_path("roundtrip.obj");
  write_polylines_obj(r, path);
  EXPECT_EQ(read_all(path), polylines_obj_string(r));

  PolylineFile back = read_polylines_obj(path);
  std::filesystem::remove(path);
  ASSERT_EQ(back.isovalues, r.isovalues);
  ASSERT_EQ(back.polylines.size(), r.polylines.size());
  for (size_t i = 0; i < r.polylines.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(back.polylines[i].iso, r.polylines[i].iso);
    EXPECT_EQ(back.polylines[i].closed, r.polylines[i].closed);
    ASSERT_EQ(back.polylines[i].points.size(), r.polylines[i].points.size());
    for (size_t j = 0; j < r.polylines[i].points.size(); ++j)
      EXPECT_TRUE(back.polylines[i].points[j] == r.polylines[i].points[j]) << j;
  }
}

TEST(PolylineObj, ClosedLoopRepeatsItsFirstIndexOnly) {
  IsolineResult r;
  r.isovalues = {0};
  Polyline a, b;
  a.closed = true;
  a.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  b.closed = true;
  b.points = {{5, 5, 5}, {6, 5, 5}, {5, 6, 5}};
  r.polylines = {a, b};
  std::string obj = polylines_obj_string(r);
  EXPECT_NE(obj.find("\nl 1 2 3 4 1\n"), std::string::npos) << obj;
  EXPECT_NE(obj.find("\nl 5 6 7 5\n"), std::string::npos) << obj;
  PolylineFile back = parse_polylines_obj(obj);
  ASSERT_EQ(back.polylines.size(), 2u);
  EXPECT_TRUE(back.polylines[0].closed);
  EXPECT_EQ(back.polylines[0].points.size(), 4u);
  EXPECT_TRUE(back.polylines[1].closed);
  EXPECT_EQ(back.polylines[1].points.size(), 3u);
}

TEST(PolylineObj, TinyLoopsRoundTrip) {
  IsolineResult r;
  r.isovalues = {0};
  Polyline two, one;
  two.closed = one.closed = true;
  two.points = {{0, 0, 0}, {1, 0, 0}};
  one.points = {{2, 0, 0}};
  r.polylines = {two, one};
  PolylineFile back = parse_polylines_obj(polylines_obj_string(r));
  ASSERT_EQ(back.polylines.size(), 2u);
  EXPECT_TRUE(back.polylines[0].closed);
  EXPECT_EQ(back.polylines[0].points.size(), 2u);
  EXPECT_TRUE(back.polylines[1].closed);
  EXPECT_EQ(back.polylines[1].points.size(), 1u);
}

TEST(PolylineObj, RejectsIsoIndexOutOfRange) {
  IsolineResult r;
  r.isovalues = {0};
  Polyline p;
  p.iso = 1;
  p.points = {{0, 0, 0}, {1, 0, 0}};
  r.polylines = {p};
  EXPECT_THROW(polylines_obj_string(r), InvalidInput);
}

TEST(PolylineObj, WriteToMissingDirectoryThrowsIoError) {
  EXPECT_THROW(write_polylines_obj(sample_result(), "/nonexistent-dir/x/lines.obj"), IoError);
}

TEST(PolylineObjRead, AcceptsForeignObjForms) {
  // Negative indices, v/vt forms, g groups, other statements ignored.
  PolylineFile f = parse_polylines_obj(
      "mtllib x.mtl\n"
      "v 0 0 0\nv 1 0 0\r\nv 1 1 0\n"
      "vt 0 0\n"
      "g iso_3\n"
      "l -3/1 -2/1 -1/1\n"
      "l 1 2\n");
  ASSERT_EQ(f.polylines.size(), 2u);
  EXPECT_EQ(f.polylines[0].iso, 3u);
  EXPECT_FALSE(f.polylines[0].closed);
  EXPECT_EQ(f.polylines[0].points.size(), 3u);
  EXPECT_TRUE(f.polylines[0].points[2] == (Vec3{1, 1, 0}));
  ASSERT_EQ(f.isovalues.size(), 4u);
  EXPECT_TRUE(std::isnan(f.isovalues[3]));
}

TEST(PolylineObjRead, MalformedInputNamesTheLine) {
  try {
    parse_polylines_obj("v 0 0 0\nv 1 0 0\nl 1 3\n");
    FAIL() << "no exception";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_polylines_obj("v 0 zero 0\n"), InvalidInput);
  EXPECT_THROW(parse_polylines_obj("v 0 0\n"), InvalidInput);
  EXPECT_THROW(parse_polylines_obj("v 0 0 0\nl 0\n"), InvalidInput);
  EXPECT_THROW(parse_polylines_obj("v 0 0 0\nl\n"), InvalidInput);
  EXPECT_THROW(read_polylines_obj("/nonexistent-dir/lines.obj"), IoError);
  EXPECT_THROW(parse_polylines_obj("o iso_4000000000\n"), InvalidInput);
}

// ---- JSON -----------------------------------------------------------------

// A strict JSON syntax checker (RFC 8259): returns true if `s` is exactly
// one JSON value with optional surrounding whitespace.
class JsonChecker {
 public:
  explicit JsonChecker(const std::string& s) : s_(s) {}
  bool ok() {
    ws();
    if (!value()) return false;
    ws();
    return i_ == s_.size();
  }

 private:
  bool value() {
    if (i_ >= s_.size()) return false;
    char c = s_[i_];
    if (c == '{') return object();
    if (c == '[') return array();
    if (c == '"') return string();
    if (c == '-' || std::isdigit(static_cast<unsigned char>(c))) return number();
    return literal("true") || literal("false") || literal("null");
  }
  bool object() {
    ++i_;
    ws();
    if (peek('}')) return ++i_, true;
    while (true) {
      ws();
      if (!string()) return false;
      ws();
      if (!peek(':')) return false;
      ++i_;
      ws();
      if (!value()) return false;
      ws();
      if (peek('}')) return ++i_, true;
      if (!peek(',')) return false;
      ++i_;
    }
  }
  bool array() {
    ++i_;
    ws();
    if (peek(']')) return ++i_, true;
    while (true) {
      ws();
      if (!value()) return false;
      ws();
      if (peek(']')) return ++i_, true;
      if (!peek(',')) return false;
      ++i_;
    }
  }
  bool string() {
    if (!peek('"')) return false;
    ++i_;
    while (i_ < s_.size()) {
      unsigned char c = static_cast<unsigned char>(s_[i_++]);
      if (c == '"') return true;
      if (c < 0x20) return false;
      if (c == '\\') {
        if (i_ >= s_.size()) return false;
        char e = s_[i_++];
        if (e == 'u') {
          for (int k = 0; k < 4; ++k)
            if (i_ >= s_.size() || !std::isxdigit(static_cast<unsigned char>(s_[i_++])))
              return false;
        } else if (std::string("\"\\/bfnrt").find(e) == std::string::npos) {
          return false;
        }
      }
    }
    return false;
  }
  bool number() {
    size_t start = i_;
    if (peek('-')) ++i_;
    if (peek('0')) {
      ++i_;
    } else if (!digits()) {
      return false;
    }
    if (peek('.')) {
      ++i_;
      if (!digits()) return false;
    }
    if (peek('e') || peek('E')) {
      ++i_;
      if (peek('+') || peek('-')) ++i_;
      if (!digits()) return false;
    }
    return i_ > start;
  }
  bool digits() {
    size_t start = i_;
    while (i_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[i_]))) ++i_;
    return i_ > start;
  }
  bool literal(const char* word) {
    std::string w(word);
    if (s_.compare(i_, w.size(), w) != 0) return false;
    i_ += w.size();
    return true;
  }
  bool peek(char c) const { return i_ < s_.size() && s_[i_] == c; }
  void ws() {
    while (i_ < s_.size() && std::string(" \t\r\n").find(s_[i_]) != std::string::npos) ++i_;
  }

  const std::string& s_;
  size_t i_ = 0;
};

bool valid_json(const std::string& s) { return JsonChecker(s).ok(); }

TEST(StatsJson, CheckerSelfTest) {
  EXPECT_TRUE(valid_json(R"({"a": [1, -2.5e-3, true, null], "b": {"c": "x\"\\\n"}})"));
  EXPECT_FALSE(valid_json(R"({"a": 1,})"));
  EXPECT_FALSE(valid_json(R"({"a": nan})"));
  EXPECT_FALSE(valid_json("{\"a\": \"line\nbreak\"}"));
  EXPECT_FALSE(valid_json(R"({"a": 01})"));
}

StatsInfo sample_info() {
  StatsInfo info;
  info.mesh = "data/meshes/bunny00.off";
  info.field = "torus";
  info.field_description = "sqrt((8*x^2 + 8*z^2 - 2)^2 + 8*y^2)";
  info.samples = 10;
  info.normalized = true;
  return info;
}

TEST(StatsJson, HasEveryKeyAndIsValid) {
  IsolineResult r = sample_result();
  r.stats.faces = 27648;
  r.stats.seconds.total = 1.5;
  r.stats.e_max = 2.5e-7;
  std::string json = stats_json(r, sample_info());
  EXPECT_TRUE(valid_json(json)) << json;
  for (const char* key : {"mesh",
                          "field",
                          "field_description",
                          "method",
                          "samples",
                          "tolerance",
                          "normalized",
                          "isovalues",
                          "faces",
                          "vertices",
                          "edges",
                          "crossed_faces",
                          "polylines",
                          "closed_polylines",
                          "points",
                          "degenerate_faces",
                          "faces_at_isovalue",
                          "crossings",
                          "singular_points",
                          "hidden_components",
                          "unresolved_regions",
                          "unconverged_points",
                          "nan_points",
                          "nan_faces",
                          "nan_faces_total",
                          "nan_faces_truncated",
                          "field_evaluations",
                          "threads",
                          "seconds",
                          "sampling",
                          "power_diagram",
                          "refinement",
                          "chaining",
                          "total",
                          "triangulation_cpu",
                          "e_avg",
                          "e_max",
                          "distance_bound",
                          "per_isovalue",
                          "iso",
                          "value"}) {
    // Appended piecewise: GCC 12 warns falsely (-Wrestrict) on "..." + std::string.
    std::string needle = "\"";
    needle += key;
    needle += "\": ";
    EXPECT_NE(json.find(needle), std::string::npos) << key;
  }
  EXPECT_NE(json.find("\"faces\": 27648,"), std::string::npos) << json;
  EXPECT_NE(json.find("\"e_max\": 2.5e-07,"), std::string::npos) << json;
  EXPECT_NE(json.find("\"method\": \"power\","), std::string::npos) << json;
  EXPECT_NE(json.find("\"isovalues\": [0.5, -1.25, 3],"), std::string::npos) << json;
  EXPECT_EQ(json.find("plm_subdivisions"), std::string::npos) << "only for plm";
  EXPECT_EQ(json.back(), '\n');
}

TEST(StatsJson, PerIsovalueCountsComeFromThePolylines) {
  std::string json = stats_json(sample_result(), sample_info());
  // iso 0: one open and one closed; iso 1: none; iso 2: one open.
  auto entry = [](int k, double c, int n, int closed, int points) {
    std::ostringstream s;
    s << "\"iso\": " << k << ",\n      \"value\": " << c << ",\n      \"polylines\": " << n
      << ",\n      \"closed_polylines\": " << closed << ",\n      \"points\": " << points;
    return s.str();
  };
  EXPECT_NE(json.find(entry(0, 0.5, 2, 1, 6)), std::string::npos) << json;
  EXPECT_NE(json.find(entry(1, -1.25, 0, 0, 0)), std::string::npos) << json;
  EXPECT_NE(json.find(entry(2, 3, 1, 0, 2)), std::string::npos) << json;
}

TEST(StatsJson, EscapesStrings) {
  StatsInfo info = sample_info();
  info.field = "a\"b\\c\nd\te\x01";
  info.mesh = "caf\xc3\xa9 \xff.off";  // Valid UTF-8 kept, a stray byte replaced.
  std::string json = stats_json(sample_result(), info);
  EXPECT_TRUE(valid_json(json)) << json;
  EXPECT_NE(json.find(R"("field": "a\"b\\c\nd\te\u0001",)"), std::string::npos) << json;
  EXPECT_NE(json.find("\"mesh\": \"caf\xc3\xa9 \\ufffd.off\","), std::string::npos) << json;
}

TEST(StatsJson, NonFiniteNumbersBecomeNull) {
  IsolineResult r = sample_result();
  r.stats.e_avg = std::numeric_limits<double>::quiet_NaN();
  r.stats.e_max = std::numeric_limits<double>::infinity();
  r.stats.distance_bound = -std::numeric_limits<double>::infinity();
  std::string json = stats_json(r, sample_info());
  EXPECT_TRUE(valid_json(json)) << json;
  EXPECT_NE(json.find("\"e_avg\": null,"), std::string::npos) << json;
  EXPECT_NE(json.find("\"e_max\": null,"), std::string::npos) << json;
  EXPECT_NE(json.find("\"distance_bound\": null,"), std::string::npos) << json;
}

TEST(StatsJson, NanFacesAreTruncatedWithTheirCount) {
  IsolineResult r = sample_result();
  for (uint32_t f = 0; f < 2500; ++f) r.stats.nan_faces.push_back(f);
  std::string json = stats_json(r, sample_info());
  EXPECT_TRUE(valid_json(json));
  EXPECT_NE(json.find("\"nan_faces_total\": 2500,"), std::string::npos);
  EXPECT_NE(json.find("\"nan_faces_truncated\": true,"), std::string::npos);
  EXPECT_NE(json.find(", 999]"), std::string::npos);
  EXPECT_EQ(json.find(", 1000"), std::string::npos);
}

TEST(StatsJson, PlmRecordsSubdivisions) {
  StatsInfo info = sample_info();
  info.method = IsolineMethod::plm;
  info.plm_subdivisions = 4;
  std::string json = stats_json(sample_result(), info);
  EXPECT_TRUE(valid_json(json));
  EXPECT_NE(json.find("\"method\": \"plm\","), std::string::npos);
  EXPECT_NE(json.find("\"plm_subdivisions\": 4,"), std::string::npos);
  EXPECT_EQ(json.find("\"samples\""), std::string::npos) << "unused by plm";
}

TEST(StatsJson, EmptyResultIsValid) {
  IsolineResult r;
  std::string json = stats_json(r, StatsInfo{});
  EXPECT_TRUE(valid_json(json)) << json;
  EXPECT_NE(json.find("\"isovalues\": [],"), std::string::npos) << json;
  EXPECT_NE(json.find("\"per_isovalue\": []"), std::string::npos) << json;
}

TEST(StatsJson, WriteToMissingDirectoryThrowsIoError) {
  EXPECT_THROW(write_stats_json(sample_result(), sample_info(), "/nonexistent-dir/s.json"),
               IoError);
}

}  // namespace
}  // namespace isoslice
