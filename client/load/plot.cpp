// The latency plot of report.h, drawn with cairo: left, latency against
// percentile on the usual 1/(1-p) axis (HdrHistogram style, so the tail is
// readable); right, each job's latency against time, failures marked.
#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "client/load/report.h"
#include "core/errors.h"

namespace isoslice::load {
namespace {

struct Rgb {
  double r, g, b;
};

// Tableau's palette without its red, which marks failures.
constexpr Rgb kPalette[] = {{0.122, 0.467, 0.706}, {1.000, 0.498, 0.055}, {0.173, 0.627, 0.173},
                            {0.580, 0.404, 0.741}, {0.549, 0.337, 0.294}, {0.890, 0.467, 0.761},
                            {0.737, 0.741, 0.133}, {0.090, 0.745, 0.812}};
constexpr Rgb kError = {0.839, 0.153, 0.157};
constexpr Rgb kWarmup = {0.70, 0.70, 0.70};
constexpr Rgb kInk = {0.15, 0.15, 0.15};
constexpr Rgb kGrid = {0.88, 0.88, 0.88};

Rgb level_color(size_t i) { return kPalette[i % (sizeof kPalette / sizeof kPalette[0])]; }

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string ms_label(double v) {
  if (v >= 100 || v == std::floor(v)) return fmt("%.0f", v);
  if (v >= 1) return fmt("%.3g", v);
  return fmt("%.2g", v);
}

/// A value axis mapped onto [p0, p1] pixels, linear or log10.
struct Axis {
  double lo = 0, hi = 1;
  bool log = false;
  double p0 = 0, p1 = 1;

  double t(double v) const {
    if (log) v = std::log10(std::max(v, lo));
    double a = log ? std::log10(lo) : lo, b = log ? std::log10(hi) : hi;
    return p0 + (v - a) / (b - a) * (p1 - p0);
  }
  double clamp(double v) const { return std::clamp(v, lo, hi); }

  std::vector<double> ticks() const {
    std::vector<double> out;
    if (log) {
      const int k0 = static_cast<int>(std::floor(std::log10(lo))), k1 = static_cast<int>(std::ceil(std::log10(hi)));
      const bool dense = k1 - k0 <= 3;
      for (int k = k0; k <= k1; ++k)
        for (double m : dense ? std::vector<double>{1, 2, 5} : std::vector<double>{1}) {
          const double v = m * std::pow(10.0, k);
          if (v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9)) out.push_back(v);
        }
      return out;
    }
    const double step = nice_step((hi - lo) / 5);
    for (double v = std::ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push_back(v);
    return out;
  }

  static double nice_step(double raw) {
    if (!(raw > 0)) return 1;
    const double e = std::pow(10.0, std::floor(std::log10(raw)));
    for (double m : {1.0, 2.0, 2.5, 5.0, 10.0})
      if (raw <= m * e) return m * e;
    return 10 * e;
  }
};

/// Latency axis over [lo, hi] ms: log when the range spans more than 20x.
Axis latency_axis(double lo, double hi) {
  Axis a;
  if (!(hi > 0)) hi = 1;
  if (!(lo > 0)) lo = hi / 10;
  if (hi / lo > 20) {
    a.log = true;
    a.lo = std::pow(10.0, std::floor(std::log10(lo)));
    a.hi = std::pow(10.0, std::ceil(std::log10(hi * 1.05)));
    if (a.hi / hi > 4) a.hi = std::max(hi * 1.3, a.lo * 10);
  } else {
    a.lo = 0;
    const double step = Axis::nice_step(hi * 1.05 / 5);
    a.hi = std::ceil(hi * 1.05 / step) * step;
  }
  return a;
}

class Canvas {
 public:
  Canvas(int w, int h)
      : surface_(cairo_image_surface_create(CAIRO_FORMAT_RGB24, w, h), cairo_surface_destroy),
        cr_(cairo_create(surface_.get()), cairo_destroy) {
    cairo_set_source_rgb(cr(), 1, 1, 1);
    cairo_paint(cr());
    cairo_select_font_face(cr(), "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  }
  cairo_t* cr() { return cr_.get(); }
  cairo_surface_t* surface() { return surface_.get(); }

  void color(Rgb c, double alpha = 1) { cairo_set_source_rgba(cr(), c.r, c.g, c.b, alpha); }

  void line(double x0, double y0, double x1, double y1, double width) {
    cairo_set_line_width(cr(), width);
    cairo_move_to(cr(), x0, y0);
    cairo_line_to(cr(), x1, y1);
    cairo_stroke(cr());
  }

  /// Text anchored at (x, y): ax 0 left, 0.5 centre, 1 right; ay the same
  /// from the top of the text to its baseline-ish bottom.
  void text(const std::string& s, double x, double y, double size, double ax = 0, double ay = 0,
            bool bold = false, bool vertical = false) {
    cairo_save(cr());
    cairo_select_font_face(cr(), "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                           bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr(), size);
    cairo_text_extents_t e;
    cairo_text_extents(cr(), s.c_str(), &e);
    cairo_translate(cr(), x, y);
    if (vertical) cairo_rotate(cr(), -M_PI / 2);
    cairo_move_to(cr(), -ax * e.x_advance, ay * size * 0.72);
    cairo_show_text(cr(), s.c_str());
    cairo_restore(cr());
  }

  double text_width(const std::string& s, double size) {
    cairo_save(cr());
    cairo_set_font_size(cr(), size);
    cairo_text_extents_t e;
    cairo_text_extents(cr(), s.c_str(), &e);
    cairo_restore(cr());
    return e.x_advance;
  }

 private:
  std::unique_ptr<cairo_surface_t, void (*)(cairo_surface_t*)> surface_;
  std::unique_ptr<cairo_t, void (*)(cairo_t*)> cr_;
};

struct Panel {
  double x0, y0, x1, y1;  // Plot area in pixels (y0 top).
};

/// Frame, grid lines and tick labels of a panel.
/// y tick labels are y's values divided by `y_unit` (1000: ms shown as s).
void draw_axes(Canvas& c, const Panel& p, const Axis& x, const std::vector<std::pair<double, std::string>>& xticks,
               const Axis& y, double y_unit, const std::string& xlabel, const std::string& ylabel, const std::string& title) {
  c.color(kGrid);
  for (auto& [v, label] : xticks) c.line(x.t(v), p.y0, x.t(v), p.y1, 1);
  for (double v : y.ticks()) c.line(p.x0, y.t(v), p.x1, y.t(v), 1);
  c.color(kInk);
  cairo_rectangle(c.cr(), p.x0, p.y0, p.x1 - p.x0, p.y1 - p.y0);
  cairo_set_line_width(c.cr(), 1.2);
  cairo_stroke(c.cr());
  for (auto& [v, label] : xticks) {
    c.line(x.t(v), p.y1, x.t(v), p.y1 + 5, 1.2);
    c.text(label, x.t(v), p.y1 + 9, 13, 0.5, 1);
  }
  for (double v : y.ticks()) {
    c.line(p.x0 - 5, y.t(v), p.x0, y.t(v), 1.2);
    c.text(ms_label(v / y_unit), p.x0 - 8, y.t(v), 13, 1, 0.5);
  }
  c.text(xlabel, (p.x0 + p.x1) / 2, p.y1 + 32, 14, 0.5, 1);
  c.text(ylabel, p.x0 - 52, (p.y0 + p.y1) / 2, 14, 0.5, 0, false, true);
  c.text(title, p.x0, p.y0 - 12, 15, 0, 0, true);
}

}  // namespace

namespace {

cairo_status_t draw_plot(const std::string& path, const std::string& title, const std::vector<LevelResult>& levels,
                         const std::vector<LevelSummary>& summaries) {
  constexpr int W = 1500, H = 640;
  Canvas c(W, H);
  c.color(kInk);
  c.text(title, W / 2.0, 14, 17, 0.5, 1, true);

  // Ranges over every job drawn.
  double lat_lo = std::numeric_limits<double>::infinity(), lat_hi = 0;
  double t_lo = std::numeric_limits<double>::infinity(), t_hi = 0;
  size_t n_max = 1;
  bool any_failure = false, any_warmup = false;
  for (const LevelResult& l : levels) {
    size_t n = 0;
    for (const Sample& s : l.samples) {
      t_lo = std::min(t_lo, s.start);
      t_hi = std::max(t_hi, s.start + s.latency);
      if (s.code == absl::StatusCode::kOk && !s.mismatch) {
        lat_lo = std::min(lat_lo, s.latency * 1e3);
        lat_hi = std::max(lat_hi, s.latency * 1e3);
        if (!s.warmup) ++n;
      } else {
        any_failure = true;
      }
      any_warmup = any_warmup || s.warmup;
    }
    n_max = std::max(n_max, n);
  }
  if (!std::isfinite(t_lo)) t_lo = 0;
  if (!std::isfinite(lat_lo)) lat_lo = 0;
  const double t0 = levels.empty() ? 0 : levels.front().origin;

  // Left: latency by percentile.
  const Panel left{90, 70, 700, H - 80.0};
  Axis y = latency_axis(lat_lo, lat_hi);
  y.p0 = left.y1;
  y.p1 = left.y0;
  Axis xp;
  xp.lo = 0;
  xp.hi = std::max(1.0, std::ceil(std::log10(static_cast<double>(n_max)) - 1e-9));
  xp.p0 = left.x0;
  xp.p1 = left.x1;
  std::vector<std::pair<double, std::string>> pticks = {{0, "0%"}, {std::log10(2.0), "50%"}};
  const char* nines[] = {"90%", "99%", "99.9%", "99.99%", "99.999%", "99.9999%"};
  for (int k = 1; k <= static_cast<int>(xp.hi) && k <= 6; ++k) pticks.push_back({k, nines[k - 1]});
  // Jobs of many seconds read better in seconds.
  const double y_unit = y.hi > 20000 ? 1000 : 1;
  const std::string y_label = y_unit > 1 ? "latency (s)" : "latency (ms)";
  draw_axes(c, left, xp, pticks, y, y_unit, "percentile", y_label,
            "Latency by percentile (successful jobs" + std::string(y.log ? ", log scale)" : ")"));

  cairo_save(c.cr());
  cairo_rectangle(c.cr(), left.x0, left.y0, left.x1 - left.x0, left.y1 - left.y0);
  cairo_clip(c.cr());
  for (size_t li = 0; li < levels.size(); ++li) {
    std::vector<double> v;
    for (const Sample& s : levels[li].samples)
      if (!s.warmup && s.code == absl::StatusCode::kOk && !s.mismatch) v.push_back(s.latency * 1e3);
    if (v.empty()) continue;
    std::sort(v.begin(), v.end());
    c.color(level_color(li));
    cairo_set_line_width(c.cr(), 2.2);
    cairo_set_line_join(c.cr(), CAIRO_LINE_JOIN_ROUND);
    const double n = static_cast<double>(v.size());
    for (size_t i = 0; i < v.size(); ++i) {
      // Sample i covers fractions [i/n, (i+1)/n): a step per sample.
      const double ua = std::log10(1.0 / (1.0 - static_cast<double>(i) / n));
      const double ub = i + 1 < v.size() ? std::log10(1.0 / (1.0 - static_cast<double>(i + 1) / n)) : xp.hi;
      if (i == 0)
        cairo_move_to(c.cr(), xp.t(ua), y.t(y.clamp(v[i])));
      else
        cairo_line_to(c.cr(), xp.t(ua), y.t(y.clamp(v[i])));
      cairo_line_to(c.cr(), xp.t(std::min(ub, xp.hi)), y.t(y.clamp(v[i])));
    }
    cairo_stroke(c.cr());
  }
  cairo_restore(c.cr());

  // Legend, top left inside the panel.
  {
    std::vector<std::string> rows;
    for (const LevelSummary& s : summaries) {
      std::string r = s.label + ":  p50 " + ms_label(s.latency.p50 * 1e3) + "  p99 " + ms_label(s.latency.p99 * 1e3) +
                      " ms,  " +
                      fmt(s.jobs_per_second < 10 ? "%.2f" : "%.1f", s.jobs_per_second) + " jobs/s";
      if (s.shed) r += ",  " + std::to_string(s.shed) + " shed";
      if (s.dropped) r += ",  " + std::to_string(s.dropped) + " dropped";
      if (s.errors > s.shed) r += ",  " + std::to_string(s.errors - s.shed) + " errors";
      if (!s.latency.count) r = s.label + ":  no successful job";
      rows.push_back(r);
    }
    double w = 0;
    for (const std::string& r : rows) w = std::max(w, c.text_width(r, 13));
    const double lx = left.x0 + 12, ly = left.y0 + 12, row_h = 20;
    cairo_rectangle(c.cr(), lx, ly, w + 48, row_h * static_cast<double>(rows.size()) + 10);
    cairo_set_source_rgba(c.cr(), 1, 1, 1, 0.88);
    cairo_fill_preserve(c.cr());
    c.color(kGrid);
    cairo_set_line_width(c.cr(), 1);
    cairo_stroke(c.cr());
    for (size_t i = 0; i < rows.size(); ++i) {
      const double yy = ly + 5 + row_h * (static_cast<double>(i) + 0.5);
      c.color(level_color(i));
      c.line(lx + 8, yy, lx + 32, yy, 3);
      c.color(kInk);
      c.text(rows[i], lx + 40, yy, 13, 0, 0.5);
    }
  }

  // Right: latency over time.
  const Panel right{820, 70, W - 30.0, H - 80.0};
  Axis y2 = y;
  y2.p0 = right.y1;
  y2.p1 = right.y0;
  Axis xt;
  xt.lo = 0;
  const double span = std::max(1e-3, t_hi - t0);
  const double tstep = Axis::nice_step(span / 8);
  xt.hi = std::ceil(span / tstep) * tstep;
  xt.p0 = right.x0;
  xt.p1 = right.x1;
  std::vector<std::pair<double, std::string>> tticks;
  for (double v : xt.ticks()) tticks.push_back({v, ms_label(v)});
  draw_axes(c, right, xt, tticks, y2, y_unit, "time the job returned, since start (s)", y_label,
            "Latency over time (one dot per job)");

  cairo_save(c.cr());
  cairo_rectangle(c.cr(), right.x0, right.y0, right.x1 - right.x0, right.y1 - right.y0);
  cairo_clip(c.cr());
  size_t total = 0;
  for (const LevelResult& l : levels) total += l.samples.size();
  const double radius = total > 20000 ? 1.2 : total > 2000 ? 1.8 : 2.6;
  for (size_t li = 0; li < levels.size(); ++li) {
    // Level boundaries.
    c.color(kInk, 0.35);
    const double bx = xt.t(levels[li].origin - t0);
    std::vector<double> dash = {4, 4};
    cairo_set_dash(c.cr(), dash.data(), 2, 0);
    c.line(bx, right.y0, bx, right.y1, 1);
    cairo_set_dash(c.cr(), nullptr, 0, 0);
    c.color(level_color(li));
    c.text(levels[li].spec.label, bx + 4, right.y0 + 6, 12, 0, 1, true);
  }
  // Failures first, light, so that a flood of shed jobs does not hide the
  // successful ones drawn over them.
  size_t failures = 0;
  for (const LevelResult& l : levels)
    for (const Sample& s : l.samples) failures += s.code != absl::StatusCode::kOk || s.mismatch;
  const double cross = failures > 500 ? 2.0 : 3.0;
  c.color(kError, failures > 500 ? 0.3 : 0.8);
  for (const LevelResult& l : levels)
    for (const Sample& s : l.samples) {
      if (s.code == absl::StatusCode::kOk && !s.mismatch) continue;
      const double px = xt.t(s.start + s.latency - t0), py = y2.t(y2.clamp(s.latency * 1e3));
      c.line(px - cross, py - cross, px + cross, py + cross, 1.1);
      c.line(px - cross, py + cross, px + cross, py - cross, 1.1);
    }
  for (size_t li = 0; li < levels.size(); ++li)
    for (const Sample& s : levels[li].samples) {
      if (s.code != absl::StatusCode::kOk || s.mismatch) continue;
      const double px = xt.t(s.start + s.latency - t0), py = y2.t(y2.clamp(s.latency * 1e3));
      c.color(s.warmup ? kWarmup : level_color(li), 0.55);
      cairo_arc(c.cr(), px, py, radius, 0, 2 * M_PI);
      cairo_fill(c.cr());
    }
  cairo_restore(c.cr());
  // Key for the marks that are not levels.
  double kx = right.x1;
  auto key = [&](const std::string& label, bool cross, Rgb color) {
    const double w = c.text_width(label, 12);
    c.color(kInk);
    c.text(label, kx - w, H - 14, 12, 0, 0.5);
    const double mx = kx - w - 10, my = H - 14.0;
    c.color(color);
    if (cross) {
      c.line(mx - 3, my - 3, mx + 3, my + 3, 1.3);
      c.line(mx - 3, my + 3, mx + 3, my - 3, 1.3);
    } else {
      cairo_arc(c.cr(), mx, my, 3, 0, 2 * M_PI);
      cairo_fill(c.cr());
    }
    kx = mx - 24;
  };
  if (any_failure) key("failed (shed, errors; drawn at their latency)", true, kError);
  if (any_warmup) key("warmup (not counted)", false, kWarmup);

  cairo_surface_flush(c.surface());
  return cairo_surface_write_to_png(c.surface(), path.c_str());
}

}  // namespace

void write_latency_plot(const std::string& path, const std::string& title, const std::vector<LevelResult>& levels,
                        const std::vector<LevelSummary>& summaries) {
  const cairo_status_t status = draw_plot(path, title, levels, summaries);
  // Every cairo object is gone: drop cairo's font caches too, so that leak
  // checkers (ASan) see a clean exit.
  cairo_debug_reset_static_data();
  if (status != CAIRO_STATUS_SUCCESS)
    throw IoError("--plot: cannot write " + path + ": " + cairo_status_to_string(status));
}

}  // namespace isoslice::load
