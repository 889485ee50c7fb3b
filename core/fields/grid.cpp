// Regular 3D grid field: Catmull–Rom / trilinear interpolation, range
// bounds, and the grid header / NRRD readers.
#include "core/fields/grid.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "core/errors.h"

namespace isoslice {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Points this close to the grid box (in cells) count as inside under
// Outside::nan, so that rounding on the boundary does not produce NaN.
constexpr double kInsideTolerance = 1e-9;
// Largest sum of the negative parts of the tensor Catmull–Rom weights:
// per axis P + N <= 5/4 and P - N = 1, so ((5/4)^3 - 1) / 2.
constexpr double kMaxOvershoot = 61.0 / 128.0;
// Boxes whose stencil holds more samples than this use the global min/max.
constexpr size_t kMaxRangeSamples = size_t(1) << 20;

std::string dims_string(const std::array<size_t, 3>& d) {
  return std::to_string(d[0]) + " x " + std::to_string(d[1]) + " x " + std::to_string(d[2]);
}

// Dims, spacing and origin (not the values).
void validate_geometry(const Grid3& g) {
  for (int a = 0; a < 3; ++a)
    if (g.dims[a] < 2)
      throw InvalidInput("grid: dims " + dims_string(g.dims) + ", each must be >= 2");
  size_t total = 1;
  for (int a = 0; a < 3; ++a) {
    if (g.dims[a] > (size_t(1) << 31) || total > (size_t(1) << 40) / g.dims[a])
      throw InvalidInput("grid: dims " + dims_string(g.dims) + " are too large");
    total *= g.dims[a];
  }
  const double sp[3] = {g.spacing.x, g.spacing.y, g.spacing.z};
  const char* axis = "xyz";
  for (int a = 0; a < 3; ++a)
    if (!(sp[a] > 0) || !std::isfinite(sp[a])) {
      std::ostringstream s;
      s.precision(17);
      s << "grid: spacing " << axis[a] << " is " << sp[a] << ", must be > 0 and finite";
      throw InvalidInput(s.str());
    }
  if (!is_finite(g.origin)) throw InvalidInput("grid: origin is not finite");
}

size_t sample_count(const Grid3& g) { return g.dims[0] * g.dims[1] * g.dims[2]; }

// The stencil of one axis: sample indices (all valid), weights, and
// derivative weights (already divided by the spacing).
template <int K>
struct Axis {
  size_t idx[K];
  double w[K];
  double dw[K];
};

// Position s (in cells, inside [0, n-1]) and whether the derivative is zero
// (clamped from outside). Returns false if the point is outside under nan.
bool locate(double x, double origin, double h, size_t n, bool nan_outside, double& s,
            bool& zero_derivative) {
  s = (x - origin) / h;
  const double last = static_cast<double>(n - 1);
  zero_derivative = false;
  if (s < 0) {
    if (nan_outside) {
      if (s < -kInsideTolerance) return false;
    } else {
      zero_derivative = true;
    }
    s = 0;
  } else if (s > last) {
    if (nan_outside) {
      if (s > last + kInsideTolerance) return false;
    } else {
      zero_derivative = true;
    }
    s = last;
  }
  return true;
}

void cell_of(double s, size_t n, size_t& i, double& t) {
  i = std::min(static_cast<size_t>(s), n - 2);  // s >= 0 here
  t = s - static_cast<double>(i);
}

void linear_axis(double s, size_t n, double h, bool zero_derivative, Axis<2>& a) {
  size_t i;
  double t;
  cell_of(s, n, i, t);
  a.idx[0] = i;
  a.idx[1] = i + 1;
  a.w[0] = 1 - t;
  a.w[1] = t;
  const double d = zero_derivative ? 0.0 : 1 / h;
  a.dw[0] = -d;
  a.dw[1] = d;
}

void cubic_axis(double s, size_t n, double h, bool zero_derivative, Axis<4>& a) {
  size_t i;
  double t;
  cell_of(s, n, i, t);
  const double t2 = t * t, t3 = t2 * t;
  // Catmull–Rom weights of samples i-1, i, i+1, i+2 and their t-derivatives.
  double w[4] = {0.5 * (-t3 + 2 * t2 - t), 0.5 * (3 * t3 - 5 * t2 + 2),
                 0.5 * (-3 * t3 + 4 * t2 + t), 0.5 * (t3 - t2)};
  const double d = zero_derivative ? 0.0 : 1 / h;
  double dw[4] = {d * 0.5 * (-3 * t2 + 4 * t - 1), d * 0.5 * (9 * t2 - 10 * t),
                  d * 0.5 * (-9 * t2 + 8 * t + 1), d * 0.5 * (3 * t2 - 2 * t)};
  if (n == 2) {
    // Ghosts f[-1] = 2 f0 - f1, f[2] = 2 f1 - f0: exactly linear interpolation.
    a.idx[0] = 0, a.idx[1] = 1, a.idx[2] = 0, a.idx[3] = 1;
    a.w[0] = w[1] + 2 * w[0] - w[3];
    a.w[1] = w[2] - w[0] + 2 * w[3];
    a.dw[0] = dw[1] + 2 * dw[0] - dw[3];
    a.dw[1] = dw[2] - dw[0] + 2 * dw[3];
    a.w[2] = a.w[3] = a.dw[2] = a.dw[3] = 0;
    return;
  }
  if (i == 0) {
    // Ghost f[-1] = 3 f0 - 3 f1 + f2.
    a.idx[0] = 0, a.idx[1] = 1, a.idx[2] = 2, a.idx[3] = 0;
    a.w[0] = w[1] + 3 * w[0], a.w[1] = w[2] - 3 * w[0], a.w[2] = w[3] + w[0], a.w[3] = 0;
    a.dw[0] = dw[1] + 3 * dw[0], a.dw[1] = dw[2] - 3 * dw[0], a.dw[2] = dw[3] + dw[0];
    a.dw[3] = 0;
    return;
  }
  if (i + 2 == n) {
    // Ghost f[n] = 3 f[n-1] - 3 f[n-2] + f[n-3].
    a.idx[0] = i - 1, a.idx[1] = i, a.idx[2] = i + 1, a.idx[3] = i - 1;
    a.w[0] = w[0] + w[3], a.w[1] = w[1] - 3 * w[3], a.w[2] = w[2] + 3 * w[3], a.w[3] = 0;
    a.dw[0] = dw[0] + dw[3], a.dw[1] = dw[1] - 3 * dw[3], a.dw[2] = dw[2] + 3 * dw[3];
    a.dw[3] = 0;
    return;
  }
  for (int k = 0; k < 4; ++k) {
    a.idx[k] = i - 1 + k;
    a.w[k] = w[k];
    a.dw[k] = dw[k];
  }
}

template <int K>
void combine(const float* v, size_t nx, size_t nxy, const Axis<K>& ax, const Axis<K>& ay,
             const Axis<K>& az, double& value, Vec3& grad) {
  double f = 0, gx = 0, gy = 0, gz = 0;
  for (int c = 0; c < K; ++c) {
    const float* slab = v + az.idx[c] * nxy;
    double sf = 0, sx = 0, sy = 0;  // this z-slab: value, d/dx, d/dy
    for (int b = 0; b < K; ++b) {
      const float* row = slab + ay.idx[b] * nx;
      double r = 0, rx = 0;
      for (int a = 0; a < K; ++a) {
        const double s = row[ax.idx[a]];
        r += ax.w[a] * s;
        rx += ax.dw[a] * s;
      }
      sf += ay.w[b] * r;
      sx += ay.w[b] * rx;
      sy += ay.dw[b] * r;
    }
    f += az.w[c] * sf;
    gx += az.w[c] * sx;
    gy += az.w[c] * sy;
    gz += az.dw[c] * sf;
  }
  value = f;
  grad = {gx, gy, gz};
}

// Largest sum of negative Catmull–Rom weights, t(1-t)/2, over cell
// parameters in [t0, t1] (one cell), or over any cell.
double max_negative_weight(double t0, double t1) {
  const double t = std::clamp(0.5, t0, t1);
  return 0.5 * t * (1 - t);
}

}  // namespace

void validate_grid(const Grid3& grid) {
  validate_geometry(grid);
  const size_t n = sample_count(grid);
  if (grid.values.size() != n)
    throw InvalidInput("grid: " + std::to_string(grid.values.size()) + " values for dims " +
                       dims_string(grid.dims) + " (" + std::to_string(n) + " samples)");
  for (size_t q = 0; q < n; ++q)
    if (!std::isfinite(grid.values[q])) {
      const size_t i = q % grid.dims[0], j = (q / grid.dims[0]) % grid.dims[1],
                   k = q / (grid.dims[0] * grid.dims[1]);
      throw InvalidInput("grid: value " + std::to_string(q) + " (i=" + std::to_string(i) +
                         ", j=" + std::to_string(j) + ", k=" + std::to_string(k) + ") is " +
                         (std::isnan(grid.values[q]) ? "NaN" : "infinite"));
    }
}

GridField::GridField(Grid3 grid, const GridOptions& opts) : grid_(std::move(grid)), opts_(opts) {
  validate_grid(grid_);
  const auto [lo, hi] = std::minmax_element(grid_.values.begin(), grid_.values.end());
  min_ = *lo;
  max_ = *hi;
}

void GridField::evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                         std::span<double> values, std::span<Vec3> gradients) const {
  if (values.size() != points.size() || gradients.size() != points.size() ||
      (!faces.empty() && faces.size() != points.size()))
    throw InvalidInput("grid: evaluate with " + std::to_string(points.size()) + " points, " +
                       std::to_string(faces.size()) + " faces, " + std::to_string(values.size()) +
                       " values, " + std::to_string(gradients.size()) + " gradients");
  const bool nan_outside = opts_.outside == GridOptions::Outside::nan;
  const bool cubic = opts_.interpolation == GridOptions::Interpolation::tricubic;
  const size_t nx = grid_.dims[0], ny = grid_.dims[1], nz = grid_.dims[2];
  const float* v = grid_.values.data();
  const Vec3 o = grid_.origin, h = grid_.spacing;
  for (size_t q = 0; q < points.size(); ++q) {
    const Vec3 p = points[q];
    double sx, sy, sz;
    bool zx, zy, zz;
    if (std::isnan(p.x) || std::isnan(p.y) || std::isnan(p.z) ||
        !locate(p.x, o.x, h.x, nx, nan_outside, sx, zx) ||
        !locate(p.y, o.y, h.y, ny, nan_outside, sy, zy) ||
        !locate(p.z, o.z, h.z, nz, nan_outside, sz, zz)) {
      values[q] = kNaN;
      gradients[q] = {kNaN, kNaN, kNaN};
      continue;
    }
    if (cubic) {
      Axis<4> ax, ay, az;
      cubic_axis(sx, nx, h.x, zx, ax);
      cubic_axis(sy, ny, h.y, zy, ay);
      cubic_axis(sz, nz, h.z, zz, az);
      combine<4>(v, nx, nx * ny, ax, ay, az, values[q], gradients[q]);
    } else {
      Axis<2> ax, ay, az;
      linear_axis(sx, nx, h.x, zx, ax);
      linear_axis(sy, ny, h.y, zy, ay);
      linear_axis(sz, nz, h.z, zz, az);
      combine<2>(v, nx, nx * ny, ax, ay, az, values[q], gradients[q]);
    }
  }
}

std::optional<Interval> GridField::range(const Box3& box) const {
  const double lo[3] = {box.lo.x, box.lo.y, box.lo.z}, hi[3] = {box.hi.x, box.hi.y, box.hi.z};
  const double org[3] = {grid_.origin.x, grid_.origin.y, grid_.origin.z};
  const double sp[3] = {grid_.spacing.x, grid_.spacing.y, grid_.spacing.z};
  const bool nan_outside = opts_.outside == GridOptions::Outside::nan;
  const bool cubic = opts_.interpolation == GridOptions::Interpolation::tricubic;
  size_t first[3], last[3];
  double total_lebesgue = 1;
  size_t count = 1;
  for (int a = 0; a < 3; ++a) {
    if (std::isnan(lo[a]) || std::isnan(hi[a]) || lo[a] > hi[a]) return std::nullopt;
    const size_t n = grid_.dims[a];
    const double end = static_cast<double>(n - 1);
    double s0 = (lo[a] - org[a]) / sp[a], s1 = (hi[a] - org[a]) / sp[a];
    if (nan_outside && (s1 < -kInsideTolerance || s0 > end + kInsideTolerance))
      return std::nullopt;  // f is NaN on all of the box
    s0 = std::clamp(s0, 0.0, end);
    s1 = std::clamp(s1, 0.0, end);
    size_t c0, c1;
    double t0, t1;
    cell_of(s0, n, c0, t0);
    cell_of(s1, n, c1, t1);
    if (cubic) {
      first[a] = c0 == 0 ? 0 : c0 - 1;
      last[a] = std::min(n - 1, c1 + 2);
      double neg = n == 2 ? 0.0 : c0 == c1 ? max_negative_weight(t0, t1) : 0.125;
      total_lebesgue *= 1 + 2 * neg;
    } else {
      first[a] = c0;
      last[a] = c1 + 1;
    }
    count *= last[a] - first[a] + 1;
  }
  double m, M;
  if (count > kMaxRangeSamples) {
    m = min_;
    M = max_;
  } else {
    const size_t nx = grid_.dims[0], nxy = nx * grid_.dims[1];
    float fm = std::numeric_limits<float>::infinity(), fM = -fm;
    for (size_t k = first[2]; k <= last[2]; ++k)
      for (size_t j = first[1]; j <= last[1]; ++j) {
        const float* row = grid_.values.data() + k * nxy + j * nx;
        for (size_t i = first[0]; i <= last[0]; ++i) {
          fm = std::min(fm, row[i]);
          fM = std::max(fM, row[i]);
        }
      }
    m = fm;
    M = fM;
  }
  double widen = 0;
  if (cubic) widen = std::min(kMaxOvershoot, (total_lebesgue - 1) / 2) * (M - m);
  // A few ulps for the rounding of the evaluation.
  const double pad = 1e-12 * std::max({std::abs(m), std::abs(M), M - m});
  return Interval{m - widen - pad, M + widen + pad};
}

std::string GridField::description() const {
  std::ostringstream s;
  s << (opts_.name.empty() ? "grid" : opts_.name) << ' ' << grid_.dims[0] << 'x' << grid_.dims[1]
    << 'x' << grid_.dims[2]
    << (opts_.interpolation == GridOptions::Interpolation::tricubic ? " (tricubic, "
                                                                     : " (trilinear, ")
    << (opts_.outside == GridOptions::Outside::clamp ? "clamp)" : "nan outside)");
  return s.str();
}

// ---------------------------------------------------------------------------
// Files

namespace {

std::string trim(std::string_view s) {
  const auto sp = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; };
  size_t b = 0, e = s.size();
  while (b < e && sp(s[b])) ++b;
  while (e > b && sp(s[e - 1])) --e;
  return std::string(s.substr(b, e - b));
}

std::vector<std::string> split_ws(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string t; in >> t;) out.push_back(t);
  return out;
}

bool parse_double(std::string_view t, double& v) {
  if (!t.empty() && t[0] == '+') t.remove_prefix(1);
  const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

bool parse_size(std::string_view t, size_t& v) {
  unsigned long long x = 0;
  const auto r = std::from_chars(t.data(), t.data() + t.size(), x);
  if (r.ec != std::errc() || r.ptr != t.data() + t.size()) return false;
  v = static_cast<size_t>(x);
  return true;
}

[[noreturn]] void header_error(const std::string& path, size_t line, const std::string& msg) {
  throw InvalidInput(path + ":" + std::to_string(line) + ": " + msg);
}

std::filesystem::path relative_to(const std::string& header, const std::string& file) {
  std::filesystem::path p(file);
  if (p.is_absolute()) return p;
  return std::filesystem::path(header).parent_path() / p;
}

// Reads `count` samples of `bytes_per` bytes (4: float32, 8: float64) at
// `offset` (or, if offset < 0, the last bytes) of `file`; the bytes from the
// offset to the end must be exactly the data.
std::vector<float> read_samples(const std::filesystem::path& file, const std::string& from,
                                long long offset, size_t count, int bytes_per, bool little,
                                const Grid3& g) {
  std::ifstream in(file, std::ios::binary);
  if (!in)
    throw IoError("cannot open grid data '" + file.string() + "' (from '" + from + "')");
  in.seekg(0, std::ios::end);
  const long long size = static_cast<long long>(in.tellg());
  const long long want = static_cast<long long>(count) * bytes_per;
  if (offset < 0) offset = std::max(0LL, size - want);
  const long long got = size - offset;
  if (got != want)
    throw InvalidInput("grid data '" + file.string() + "': expected " + std::to_string(want) +
                       " bytes (" + dims_string(g.dims) + (bytes_per == 4 ? " float32" : " float64") +
                       "), got " + std::to_string(std::max(0LL, got)));
  in.seekg(offset);
  std::vector<char> raw(static_cast<size_t>(want));
  if (!in.read(raw.data(), want)) throw IoError("error reading grid data '" + file.string() + "'");
  const bool swap = little != (std::endian::native == std::endian::little);
  std::vector<float> out(count);
  for (size_t q = 0; q < count; ++q) {
    char* b = raw.data() + q * bytes_per;
    if (swap) std::reverse(b, b + bytes_per);
    if (bytes_per == 4) {
      std::memcpy(&out[q], b, 4);
    } else {
      double d;
      std::memcpy(&d, b, 8);
      out[q] = static_cast<float>(d);
    }
  }
  return out;
}

Grid3 read_isoslice_grid(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open grid header '" + path + "'");
  Grid3 g;
  bool have_dims = false, have_origin = false, have_spacing = false, have_data = false;
  std::string data_file, line;
  size_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line_no == 1 && line.find('\0') != std::string::npos)
      header_error(path, line_no, "not a text grid header");
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    const std::string t = trim(line);
    if (t.empty()) continue;
    const size_t sp = t.find_first_of(" \t");
    const std::string key = t.substr(0, sp);
    const std::string rest = sp == std::string::npos ? "" : trim(t.substr(sp));
    const auto tokens = split_ws(rest);
    const auto once = [&](bool& seen) {
      if (seen) header_error(path, line_no, "'" + key + "' given twice");
      seen = true;
    };
    if (key == "dims") {
      once(have_dims);
      if (tokens.size() != 3 || !parse_size(tokens[0], g.dims[0]) ||
          !parse_size(tokens[1], g.dims[1]) || !parse_size(tokens[2], g.dims[2]))
        header_error(path, line_no, "expected 'dims NX NY NZ' with non-negative integers");
    } else if (key == "origin" || key == "spacing") {
      once(key == "origin" ? have_origin : have_spacing);
      Vec3& v = key == "origin" ? g.origin : g.spacing;
      if (tokens.size() != 3 || !parse_double(tokens[0], v.x) || !parse_double(tokens[1], v.y) ||
          !parse_double(tokens[2], v.z))
        header_error(path, line_no, "expected '" + key + " X Y Z' with three numbers");
    } else if (key == "data") {
      once(have_data);
      if (rest.empty()) header_error(path, line_no, "expected 'data FILE'");
      data_file = rest;
    } else {
      header_error(path, line_no,
                   "unknown key '" + key + "' (expected dims, origin, spacing or data)");
    }
  }
  if (in.bad()) throw IoError("error reading grid header '" + path + "'");
  for (auto [seen, name] : {std::pair{have_dims, "dims"}, std::pair{have_spacing, "spacing"},
                            std::pair{have_data, "data"}})
    if (!seen) throw InvalidInput("grid header '" + path + "': missing '" + name + "'");
  validate_geometry(g);
  g.values = read_samples(relative_to(path, data_file), path, 0, sample_count(g), 4, true, g);
  validate_grid(g);
  return g;
}

bool parse_vector(const std::string& s, double out[3]) {
  // "(a,b,c)"
  std::string t = trim(s);
  if (t.size() < 2 || t.front() != '(' || t.back() != ')') return false;
  t = t.substr(1, t.size() - 2);
  std::replace(t.begin(), t.end(), ',', ' ');
  const auto tok = split_ws(t);
  if (tok.size() != 3) return false;
  for (int a = 0; a < 3; ++a)
    if (!parse_double(tok[a], out[a])) return false;
  return true;
}

Grid3 read_nrrd(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open NRRD file '" + path + "'");
  std::string line;
  if (!std::getline(in, line) || line.rfind("NRRD000", 0) != 0)
    throw InvalidInput(path + ":1: not a NRRD file (expected 'NRRD000X')");
  Grid3 g;
  int bytes_per = 0, dimension = 0;
  bool have_sizes = false, little = true, endian_given = false, have_spacing = false;
  std::string encoding, data_file;
  long long byte_skip = 0;
  size_t line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) break;  // end of header; attached data follows
    if (line[0] == '#') continue;
    if (line.find(":=") != std::string::npos) continue;  // key/value pairs
    const size_t colon = line.find(": ");
    if (colon == std::string::npos) header_error(path, line_no, "expected 'field: value'");
    std::string field = line.substr(0, colon);
    std::transform(field.begin(), field.end(), field.begin(),
                   [](unsigned char c) { return std::tolower(c); });
    const std::string value = trim(line.substr(colon + 2));
    const auto tokens = split_ws(value);
    if (field == "type") {
      if (value == "float" || value == "float32")
        bytes_per = 4;
      else if (value == "double" || value == "float64")
        bytes_per = 8;
      else
        header_error(path, line_no, "type '" + value + "' not supported (float or double)");
    } else if (field == "dimension") {
      size_t d = 0;
      if (!parse_size(value, d) || d != 3)
        header_error(path, line_no, "dimension '" + value + "' not supported (must be 3)");
      dimension = 3;
    } else if (field == "sizes") {
      if (tokens.size() != 3 || !parse_size(tokens[0], g.dims[0]) ||
          !parse_size(tokens[1], g.dims[1]) || !parse_size(tokens[2], g.dims[2]))
        header_error(path, line_no, "expected three sizes");
      have_sizes = true;
    } else if (field == "endian") {
      endian_given = true;
      if (value == "little")
        little = true;
      else if (value == "big")
        little = false;
      else
        header_error(path, line_no, "endian '" + value + "' (expected little or big)");
    } else if (field == "encoding") {
      encoding = value;
      if (value != "raw")
        header_error(path, line_no, "encoding '" + value + "' not supported (only raw)");
    } else if (field == "space origin") {
      double o[3];
      if (!parse_vector(value, o)) header_error(path, line_no, "expected '(x,y,z)'");
      g.origin = {o[0], o[1], o[2]};
    } else if (field == "space directions") {
      if (tokens.size() != 3) header_error(path, line_no, "expected three direction vectors");
      double sp[3];
      for (int a = 0; a < 3; ++a) {
        double d[3];
        if (!parse_vector(tokens[a], d)) header_error(path, line_no, "expected '(x,y,z)' vectors");
        for (int b = 0; b < 3; ++b)
          if (b != a && d[b] != 0)
            header_error(path, line_no, "only axis-aligned space directions are supported");
        sp[a] = d[a];
      }
      g.spacing = {sp[0], sp[1], sp[2]};
      have_spacing = true;
    } else if (field == "spacings") {
      if (tokens.size() != 3 || !parse_double(tokens[0], g.spacing.x) ||
          !parse_double(tokens[1], g.spacing.y) || !parse_double(tokens[2], g.spacing.z))
        header_error(path, line_no, "expected three spacings");
      have_spacing = true;
    } else if (field == "data file" || field == "datafile") {
      if (tokens.size() != 1 || value == "LIST")
        header_error(path, line_no, "only a single detached data file is supported");
      data_file = value;
    } else if (field == "byte skip" || field == "byteskip") {
      size_t skip = 0;
      if (value == "-1")
        byte_skip = -1;
      else if (parse_size(value, skip) && skip < (size_t(1) << 40))
        byte_skip = static_cast<long long>(skip);
      else
        header_error(path, line_no, "byte skip must be -1 or >= 0");
    } else if (field == "line skip" || field == "lineskip") {
      if (value != "0") header_error(path, line_no, "line skip is not supported");
    }
    // Other fields (space, kinds, units, content, ...) do not change the layout.
  }
  if (bytes_per == 0) throw InvalidInput(path + ": NRRD header has no 'type'");
  if (dimension != 3) throw InvalidInput(path + ": NRRD header has no 'dimension: 3'");
  if (!have_sizes) throw InvalidInput(path + ": NRRD header has no 'sizes'");
  if (encoding.empty()) throw InvalidInput(path + ": NRRD header has no 'encoding'");
  if (!endian_given) throw InvalidInput(path + ": NRRD header has no 'endian'");
  (void)have_spacing;  // default spacing 1
  validate_geometry(g);
  long long offset = byte_skip;
  std::filesystem::path file;
  if (data_file.empty()) {
    file = path;
    const long long header_end = static_cast<long long>(in.tellg());
    if (header_end < 0) throw InvalidInput(path + ": NRRD file has no attached data");
    offset = byte_skip < 0 ? -1 : header_end + byte_skip;
  } else {
    file = relative_to(path, data_file);
  }
  g.values = read_samples(file, path, offset, sample_count(g), bytes_per, little, g);
  validate_grid(g);
  return g;
}

}  // namespace

Grid3 read_grid(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext == ".nrrd" || ext == ".nhdr") return read_nrrd(path);
  return read_isoslice_grid(path);
}

void write_grid(const std::string& header_path, const Grid3& grid, const std::string& data_name) {
  validate_grid(grid);
  const std::string name =
      data_name.empty() ? std::filesystem::path(header_path).stem().string() + ".raw" : data_name;
  {
    std::ofstream h(header_path, std::ios::binary);
    if (!h) throw IoError("cannot write grid header '" + header_path + "'");
    char buf[256];
    h << "# isoslice grid: raw little-endian float32, x fastest\n";
    h << "dims " << grid.dims[0] << " " << grid.dims[1] << " " << grid.dims[2] << "\n";
    std::snprintf(buf, sizeof buf, "origin %.17g %.17g %.17g\n", grid.origin.x, grid.origin.y,
                  grid.origin.z);
    h << buf;
    std::snprintf(buf, sizeof buf, "spacing %.17g %.17g %.17g\n", grid.spacing.x, grid.spacing.y,
                  grid.spacing.z);
    h << buf;
    h << "data " << name << "\n";
    if (!h) throw IoError("error writing grid header '" + header_path + "'");
  }
  const std::filesystem::path data = relative_to(header_path, name);
  std::ofstream d(data, std::ios::binary);
  if (!d) throw IoError("cannot write grid data '" + data.string() + "'");
  std::vector<char> raw(grid.values.size() * 4);
  for (size_t q = 0; q < grid.values.size(); ++q) {
    std::memcpy(raw.data() + 4 * q, &grid.values[q], 4);
    if (std::endian::native != std::endian::little) std::reverse(raw.begin() + 4 * q, raw.begin() + 4 * q + 4);
  }
  d.write(raw.data(), static_cast<std::streamsize>(raw.size()));
  if (!d) throw IoError("error writing grid data '" + data.string() + "'");
}

}  // namespace isoslice
