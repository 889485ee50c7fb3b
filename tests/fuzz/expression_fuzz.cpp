// libFuzzer target for the expression language: arbitrary bytes must either
// be rejected with InvalidInput or compile into a field whose evaluation and
// range never crash, and which keeps two invariants: batch evaluation equals
// single-point evaluation bit for bit, and range() contains every finite
// value found in its box.
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>
#include <vector>

#include "core/errors.h"
#include "core/fields/builtins.h"

namespace {

using isoslice::Box3;
using isoslice::Vec3;

bool same_bits(double a, double b) {
  return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b);
}

[[noreturn]] void fail(const char* what, std::string_view source) {
  std::fprintf(stderr, "expression_fuzz: %s for source '%.*s'\n", what,
               static_cast<int>(source.size()), source.data());
  std::abort();
}

void check(const isoslice::ExpressionField& f) {
  // More points than one block, with signs, zeros and extremes mixed in.
  const double coords[] = {0.0, -0.0, 1.0, -1.0, 0.5, -0.125, 2.0, -3.7, 1e-300, -1e300, 7.25};
  std::vector<Vec3> pts;
  for (int i = 0; i < 90; ++i)
    pts.push_back({coords[i % 11], coords[(i * 7 + 3) % 11], coords[(i * 5 + 1) % 11]});
  std::vector<double> values(pts.size());
  std::vector<Vec3> grads(pts.size());
  f.evaluate(pts, {}, values, grads);
  for (size_t i = 0; i < pts.size(); i += 13) {
    double v = 0;
    Vec3 g;
    f.evaluate(std::span<const Vec3>(&pts[i], 1), {}, std::span<double>(&v, 1),
               std::span<Vec3>(&g, 1));
    if (!same_bits(v, values[i]) || !same_bits(g.x, grads[i].x) ||
        !same_bits(g.y, grads[i].y) || !same_bits(g.z, grads[i].z))
      fail("batch and single evaluation differ", f.source());
  }

  const Box3 boxes[] = {{{-1, -1, -1}, {1, 1, 1}},
                        {{0.25, -2, 0}, {0.75, -1, 3}},
                        {{-1e-3, -1e-3, -1e-3}, {1e-3, 1e-3, 1e-3}},
                        {{-5, 0, 0}, {-5, 0, 0}}};
  for (const Box3& box : boxes) {
    std::optional<isoslice::Interval> r = f.range(box);
    if (!r) continue;
    if (!(r->lo <= r->hi)) fail("range with lo > hi", f.source());
    std::vector<Vec3> in;
    for (int i = 0; i < 27; ++i) {
      double t[3] = {(i % 3) / 2.0, (i / 3 % 3) / 2.0, (i / 9) / 2.0};
      in.push_back({box.lo.x + t[0] * (box.hi.x - box.lo.x), box.lo.y + t[1] * (box.hi.y - box.lo.y),
                    box.lo.z + t[2] * (box.hi.z - box.lo.z)});
    }
    std::vector<double> v(in.size());
    std::vector<Vec3> g(in.size());
    f.evaluate(in, {}, v, g);
    for (double value : v)
      if (std::isfinite(value) && !r->contains(value)) fail("range excludes a value", f.source());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string_view text(reinterpret_cast<const char*>(data), size);
  std::unique_ptr<isoslice::ExpressionField> field;
  try {
    field = isoslice::make_expression_field(text);
  } catch (const isoslice::InvalidInput&) {
    return 0;  // rejected cleanly; any other exception escapes and is a finding
  }
  check(*field);
  return 0;
}
