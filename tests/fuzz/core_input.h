// The structured input of core_fuzz: how its bytes decode into a small mesh,
// a field, isovalues and options (and, for tests/fuzz/make_seeds.cpp, the
// layout to encode seeds in).
//
// Layout (Bytes: past the end every byte reads 0):
//   flags     1 byte: bits 0-1 hidden search (0 off, 1 auto, 2 full, 3 auto),
//             2 normalize, 3 cut, 4 tolerance on, 5 PLM method,
//             6 vertex values (else an expression), 7 linear interpolation
//   sampling  1 byte: power: samples = b % 13; PLM: subdivisions = 1 + b % 12
//   nv        1 byte: 3 + b % 10 vertices
//   nf        1 byte: 1 + b % 16 faces
//   niso      1 byte: 1 + b % 3 isovalues
//   tolerance 1 byte: the bounding box diagonal times 10^-(1 + b % 6)
//   positions nv x 3 numbers (Bytes::number: 3 bytes each)
//   faces     nf x 3 bytes, each a vertex id modulo nv
//   field     vertex values: nv numbers; expression: a prefix tree of nodes
//             (expression_node below), at most kMaxNodes nodes and
//             kMaxDepth deep
//   isovalues niso numbers
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "core/field.h"
#include "core/fields/builtins.h"
#include "core/fields/vertex_values.h"
#include "core/isolines.h"
#include "core/mesh.h"
#include "tests/fuzz/fuzz_util.h"

namespace isoslice::fuzz {

/// Expression node opcodes (the first byte of a node, modulo kOps).
enum ExprOp : uint8_t {
  kX, kY, kZ, kConst,  // leaves; kConst is followed by one constant byte
  kAdd, kSub, kMul, kDiv, kPow,  // binary: two subtrees follow
  kSin, kCos, kSqrt, kAbs, kNeg,  // unary: one subtree follows
  kIntPow,  // one subtree, then a byte: ^(b % 5)
  kRadius,  // x^2+y^2+z^2 (a leaf)
  kOps
};

constexpr int kMaxDepth = 6;
constexpr int kMaxNodes = 24;

/// A constant from one byte: b < 200 gives (b - 100) / 16, above a table of
/// magnitudes that stress the numerics.
inline double expression_constant(uint8_t b) {
  static const double kTable[] = {0.5, 1e-3, 1e3, 1e-12, 1e12, 3.141592653589793, 1e30, 1e-30,
                                  123456.789, 0.1, 2, 10};
  if (b < 200) return (b - 100) / 16.0;
  return kTable[(b - 200) % std::size(kTable)];
}

struct CoreInput {
  TriangleMesh mesh;
  int hidden = 1;  // 0 off, 1 auto, 2 full
  bool normalize = false, cut = false, tolerance_on = false, plm = false;
  bool vertex_values = false, linear = false;
  int samples = 0, plm_subdivisions = 1, tolerance_exponent = 1;
  std::string expression;
  std::vector<double> values;
  std::vector<double> isovalues;

  static CoreInput decode(const uint8_t* data, size_t size) {
    Bytes in(data, size);
    CoreInput c;
    const uint8_t flags = in.u8();
    c.hidden = (flags & 3) == 3 ? 1 : flags & 3;
    c.normalize = flags & 4;
    c.cut = flags & 8;
    c.tolerance_on = flags & 16;
    c.plm = flags & 32;
    c.vertex_values = flags & 64;
    c.linear = flags & 128;
    const uint8_t sampling = in.u8();
    c.samples = sampling % 13;
    c.plm_subdivisions = 1 + sampling % 12;
    const size_t nv = 3 + in.u8() % 10;
    const size_t nf = 1 + in.u8() % 16;
    const size_t niso = 1 + in.u8() % 3;
    c.tolerance_exponent = 1 + in.u8() % 6;
    for (size_t i = 0; i < 3 * nv; ++i) c.mesh.positions.push_back(in.number());
    for (size_t i = 0; i < 3 * nf; ++i) c.mesh.triangles.push_back(static_cast<uint32_t>(in.u8() % nv));
    if (c.vertex_values) {
      for (size_t i = 0; i < nv; ++i) c.values.push_back(in.number());
    } else {
      int nodes = 0;
      c.expression = expression_node(in, 0, nodes);
    }
    for (size_t i = 0; i < niso; ++i) c.isovalues.push_back(in.number());
    return c;
  }

  static std::string number_text(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return v < 0 ? std::string("(") + buf + ")" : std::string(buf);
  }

  static std::string expression_node(Bytes& in, int depth, int& nodes) {
    uint8_t op = in.u8() % kOps;
    ++nodes;
    const bool leaf_only = depth >= kMaxDepth || nodes >= kMaxNodes;
    if (leaf_only && op != kX && op != kY && op != kZ && op != kConst && op != kRadius) op = op % 3;
    auto sub = [&] { return expression_node(in, depth + 1, nodes); };
    switch (op) {
      case kX: return "x";
      case kY: return "y";
      case kZ: return "z";
      case kConst: return number_text(expression_constant(in.u8()));
      case kRadius: return "(x^2+y^2+z^2)";
      case kAdd: { std::string a = sub(); return "(" + a + "+" + sub() + ")"; }
      case kSub: { std::string a = sub(); return "(" + a + "-" + sub() + ")"; }
      case kMul: { std::string a = sub(); return "(" + a + "*" + sub() + ")"; }
      case kDiv: { std::string a = sub(); return "(" + a + "/" + sub() + ")"; }
      case kPow: { std::string a = sub(); return "pow(" + a + "," + sub() + ")"; }
      case kSin: return "sin(" + sub() + ")";
      case kCos: return "cos(" + sub() + ")";
      case kSqrt: return "sqrt(" + sub() + ")";
      case kAbs: return "abs(" + sub() + ")";
      case kNeg: return "(-" + sub() + ")";
      case kIntPow: { std::string a = sub(); return "(" + a + ")^" + std::to_string(in.u8() % 5); }
      default: return "x";
    }
  }

  std::unique_ptr<Field> make_field(const TriangleMesh& m) const {
    if (!vertex_values) return make_expression_field(expression);
    VertexValuesOptions o;
    o.interpolation = linear ? VertexValuesOptions::Interpolation::linear : VertexValuesOptions::Interpolation::cubic;
    return std::make_unique<VertexValuesField>(m, values, std::vector<Vec3>{}, o);
  }

  IsolineOptions options(const TriangleMesh& m) const {
    IsolineOptions o;
    o.method = plm ? IsolineMethod::plm : IsolineMethod::power;
    o.samples = samples;
    o.plm_subdivisions = plm_subdivisions;
    o.find_hidden_components = hidden != 0;
    if (hidden == 2) o.hidden_search_reach = 0;
    if (tolerance_on) {
      const Box3 b = bounding_box(m);
      const double diag = norm(b.hi - b.lo);
      if (std::isfinite(diag) && diag > 0) o.tolerance = diag * std::pow(10.0, -tolerance_exponent);
    }
    // The CLI's extract keeps neither (run_local); slice keeps both.
    o.edge_list = cut;
    o.keep_pieces = cut;
    return o;
  }

  /// The input in the CLI's terms, for reports.
  std::string describe() const {
    std::string s = "mesh with " + std::to_string(mesh.num_vertices()) + " vertices, " +
                    std::to_string(mesh.num_faces()) + " faces: positions";
    for (double p : mesh.positions) s += " " + number_text(p);
    s += "; faces";
    for (uint32_t t : mesh.triangles) s += " " + std::to_string(t);
    s += vertex_values ? std::string("; --field-vertex-values") + (linear ? " (linear)" : " (cubic)") + ":"
                       : "; --field '" + expression + "'";
    for (double v : values) s += " " + number_text(v);
    s += "; --iso";
    for (double c : isovalues) s += " " + number_text(c);
    s += std::string("; --hidden-search ") + (hidden == 0 ? "off" : hidden == 1 ? "auto" : "full");
    s += plm ? "; --method plm --plm-subdivisions " + std::to_string(plm_subdivisions)
             : "; --samples " + std::to_string(samples);
    if (tolerance_on) s += "; --tolerance diag*1e-" + std::to_string(tolerance_exponent);
    if (normalize) s += "; --normalize";
    if (cut) s += "; slice";
    return s;
  }
};

}  // namespace isoslice::fuzz
