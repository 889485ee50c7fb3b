#include "server/job.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cctype>
#include <functional>
#include <vector>

#include "core/allocator.h"
#include "core/cut_mesh.h"
#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/field_spec.h"
#include "core/isolines.h"
#include "core/parallel.h"
#include "core/polyline_io.h"
#include "render/render.h"

namespace isoslice::server {

namespace {

bool is_identifier(const std::string& s) {
  if (s.empty() || std::isdigit(static_cast<unsigned char>(s[0]))) return false;
  for (char c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') return false;
  return true;
}

void check_cancel(const std::atomic<bool>& cancel) {
  if (cancel.load(std::memory_order_relaxed)) throw Cancelled();
}

// Counts this driver as computing for its lifetime, except inside idle().
class Computing {
 public:
  explicit Computing(std::atomic<int64_t>& n) : n_(n) { n_.fetch_add(1); }
  ~Computing() { n_.fetch_sub(1); }
  template <class F>
  void idle(F&& f) {
    n_.fetch_sub(1);
    struct Back {
      std::atomic<int64_t>& n;
      ~Back() { n.fetch_add(1); }
    } back{n_};
    f();
  }

 private:
  std::atomic<int64_t>& n_;
};

RenderOptions render_options(const v1::PictureOptions& p) {
  RenderOptions ro;
  ro.width = p.width() ? static_cast<int>(p.width()) : 1024;
  ro.height = p.height() ? static_cast<int>(p.height()) : 768;
  ro.view = static_cast<RenderOptions::View>(p.view());  // same order as the enum
  ro.up = p.y_up() ? RenderOptions::Up::y : RenderOptions::Up::z;
  return ro;
}

// The field's label in the stats: what the CLI records as the flag's value.
std::string field_label(const v1::FieldDescription& f) {
  switch (f.kind_case()) {
    case v1::FieldDescription::kExpression: return f.expression().expression();
    case v1::FieldDescription::kVertexValues: return f.vertex_values().name();
    case v1::FieldDescription::kGrid: return f.grid().name();
    case v1::FieldDescription::kMeshDistance: return f.mesh_distance().name();
    case v1::FieldDescription::kPointCloudDistance: return f.point_cloud_distance().name();
    case v1::FieldDescription::kGeodesic: return f.geodesic().name();
    default: return "";
  }
}

constexpr size_t kPicturePart = 1 << 20;
// Meshes from this size on hand the memory freed while receiving them back
// before the extraction (a trim refaults pages, which small jobs avoid).
constexpr size_t kReleaseAfterReceiveBytes = size_t{16} << 20;

// outputs.pieces: all crossings, then all pieces (isoslice.proto PieceChunk),
// chunks of about wire::kChunkElements numbers.
void for_each_piece_chunk(const IsolineResult& r, const std::function<void(v1::PieceChunk&&)>& emit) {
  v1::PieceChunk chunk;
  size_t in_chunk = 0;
  auto flush = [&](size_t next) {
    if (in_chunk > 0 && in_chunk + next > wire::kChunkElements) {
      emit(std::move(chunk));
      chunk = v1::PieceChunk();
      in_chunk = 0;
    }
    in_chunk += next;
  };
  for (size_t i = 0; i < r.crossings.size(); ++i) {
    flush(7);
    const Crossing& c = r.crossings[i];
    v1::CrossingMessage* m = chunk.add_crossings();
    m->set_iso(i < r.crossing_iso.size() ? r.crossing_iso[i] : 0);
    m->set_edge(c.edge);
    m->set_vertex(c.vertex);
    m->set_t(c.t);
    m->set_x(c.position.x);
    m->set_y(c.position.y);
    m->set_z(c.position.z);
  }
  for (const CurvePiece& p : r.pieces) {
    flush(5 + 3 * p.interior.size());
    v1::PieceMessage* m = chunk.add_pieces();
    m->set_face(p.face);
    m->set_iso(p.iso);
    m->set_begin(p.begin);
    m->set_end(p.end);
    m->set_edge(p.edge);
    auto* pts = m->mutable_interior();
    pts->Reserve(static_cast<int>(3 * p.interior.size()));
    for (const Vec3& q : p.interior) {
      pts->AddAlreadyReserved(q.x);
      pts->AddAlreadyReserved(q.y);
      pts->AddAlreadyReserved(q.z);
    }
  }
  if (chunk.crossings_size() > 0 || chunk.pieces_size() > 0) emit(std::move(chunk));
}

// The summary's typed copy of the stats (what stats_json writes).
void fill_stats(const IsolineStats& st, v1::ExtractionStats& m) {
  m.set_faces(st.faces);
  m.set_vertices(st.vertices);
  m.set_edges(st.edges);
  m.set_degenerate_faces(st.degenerate_faces);
  m.set_crossed_faces(st.crossed_faces);
  m.set_faces_at_isovalue(st.faces_at_isovalue);
  m.set_crossings(st.crossings);
  m.set_polylines(st.polylines);
  m.set_closed_polylines(st.closed_polylines);
  m.set_points(st.points);
  m.set_singular_points(st.singular_points);
  m.set_hidden_components(st.hidden_components);
  m.set_unresolved_regions(st.unresolved_regions);
  m.set_unconverged_points(st.unconverged_points);
  m.set_nan_points(st.nan_points);
  m.set_nan_faces_total(st.nan_faces.size());
  for (size_t i = 0; i < st.nan_faces.size() && i < kStatsMaxNanFaces; ++i)
    m.add_nan_faces(st.nan_faces[i]);
  m.set_field_evaluations(st.field_evaluations);
  m.set_threads(st.threads);
  m.set_e_avg(st.e_avg);
  m.set_e_max(st.e_max);
  m.set_distance_bound(st.distance_bound);
  m.set_seconds_topology(st.seconds.topology);
  m.set_seconds_sampling(st.seconds.sampling);
  m.set_seconds_crossings(st.seconds.crossings);
  m.set_seconds_power_diagram(st.seconds.power_diagram);
  m.set_seconds_refinement(st.seconds.refinement);
  m.set_seconds_chaining(st.seconds.chaining);
  m.set_seconds_total(st.seconds.total);
  m.set_seconds_triangulation_cpu(st.seconds.triangulation_cpu);
}

}  // namespace

std::unique_ptr<Field> make_expression(const std::string& text) {
  if (text.empty()) throw InvalidInput("field: empty expression");
  try {
    return make_expression_field(text);
  } catch (const InvalidInput& e) {
    if (is_identifier(text))
      throw InvalidInput("field: '" + text +
                         "' is not a built-in function (see ListFunctions) nor a valid expression: " +
                         e.what());
    throw InvalidInput(std::string("field: ") + e.what());
  }
}

void run_job(JobRequest& req, ThreadPool& pool, const std::atomic<bool>& cancel, JobSink& sink,
             std::atomic<int64_t>& computing, JobFigures& figures) {
  Computing busy(computing);
  // Phase times for the debug log: where a slow job spent its time.
  using Clock = std::chrono::steady_clock;
  auto mark = Clock::now();
  auto lap = [&mark] {
    const auto now = Clock::now();
    const double s = std::chrono::duration<double>(now - mark).count();
    mark = now;
    return s;
  };
  double t_mesh = 0, t_field = 0, t_extract = 0, t_cut = 0, t_picture = 0;
  auto send = [&](v1::JobOutput&& out) { busy.idle([&] { sink.send(std::move(out)); }); };
  const v1::JobHeader& h = req.header;

  // The mesh, as the CLI would have read it, normalized if asked.
  std::string mesh_id;
  std::shared_ptr<const TriangleMesh> mesh_ptr;
  if (req.cached_mesh) {
    mesh_id = h.mesh_id();
    if (h.normalize()) {
      auto copy = std::make_shared<TriangleMesh>(*req.cached_mesh);
      normalize_to_unit_cube(*copy);
      mesh_ptr = std::move(copy);
    } else {
      mesh_ptr = req.cached_mesh;
    }
    req.cached_mesh.reset();
  } else {
    auto mesh = std::make_shared<TriangleMesh>(req.mesh->take());
    req.mesh.reset();
    // The receive buffers of a large mesh sit freed in the RPC threads'
    // arenas, where the pool cannot reuse them (a cached mesh left none).
    if (wire::mesh_bytes(*mesh) >= kReleaseAfterReceiveBytes) release_freed_memory();
    mesh_id = wire::mesh_content_hash(*mesh);
    if (h.normalize()) normalize_to_unit_cube(*mesh);
    mesh_ptr = std::move(mesh);
  }
  const TriangleMesh& mesh = *mesh_ptr;
  t_mesh = lap();
  figures.faces = mesh.num_faces();
  figures.vertices = mesh.num_vertices();
  check_cancel(cancel);

  // The field; data fields check their data against the mesh here.
  std::unique_ptr<Field> field = std::move(req.expression);
  if (!field) {
    wire::DataAssembler no_data({});
    FieldSpec spec = wire::field_spec_from_wire(h.field(), req.data ? *req.data : no_data);
    req.data.reset();
    try {
      field = make_field(spec, mesh);
    } catch (const InvalidInput& e) {
      throw InvalidInput(std::string("field (") + field_kind_name(spec.kind) + "): " + e.what());
    }
  }
  check_cancel(cancel);

  {
    v1::JobOutput out;
    v1::JobAccepted* a = out.mutable_accepted();
    a->set_request_id(req.request_id);
    a->set_mesh_id(mesh_id);
    a->set_num_faces(mesh.num_faces());
    a->set_num_vertices(mesh.num_vertices());
    send(std::move(out));
  }

  // The CLI's IsolineOptions mapping (JobSpec defaults and --hidden-search).
  const v1::ExtractOptions& o = h.options();
  IsolineOptions opts;
  opts.method = o.method() == v1::PLM ? IsolineMethod::plm : IsolineMethod::power;
  opts.samples = o.has_samples() ? o.samples() : IsolineOptions{}.samples;
  opts.plm_subdivisions = o.has_plm_subdivisions() ? o.plm_subdivisions() : IsolineOptions{}.plm_subdivisions;
  opts.tolerance = o.tolerance();
  opts.max_points = req.max_output_points;
  switch (o.hidden_search()) {
    case v1::ExtractOptions::HIDDEN_SEARCH_FULL:
      opts.find_hidden_components = true;
      opts.hidden_search_reach = 0;
      break;
    case v1::ExtractOptions::HIDDEN_SEARCH_OFF:
      opts.find_hidden_components = false;
      break;
    default:
      break;
  }
  opts.edge_list = h.outputs().cut();  // 8 bytes an edge that only the cut reads
  opts.keep_pieces = h.outputs().cut() || h.outputs().pieces();
  opts.face_begin = h.face_begin();
  if (h.face_end() != 0) opts.face_end = h.face_end();
  opts.pool = &pool;
  opts.cancel = &cancel;
  // A large mesh's extraction hands back what it freed before its sampling
  // and before its first isovalue: the edge table's and the sampling's
  // scratch sits freed in the arenas of the threads that used it, where the
  // next phase does not reuse all of it, and the process keeps freed memory
  // (retain_freed_memory). Isovalues reuse each other's scratch; a trim
  // before each one saved nothing more and cost 10% of the job in refaults.
  const bool large = wire::mesh_bytes(mesh) >= kReleaseAfterReceiveBytes;
  opts.progress = [&sink, large](IsolinePhase phase, size_t done, size_t total) {
    if (large && (phase == IsolinePhase::sampling || (phase == IsolinePhase::crossings && done == 0))) {
      release_freed_memory();
    }
    if (phase != IsolinePhase::done) sink.progress(phase_name(phase), done, total);
  };
  const std::vector<double> isovalues(h.isovalues().begin(), h.isovalues().end());
  t_field = lap();
  IsolineResult result = extract_isolines(mesh, *field, isovalues, opts);
  t_extract = lap();
  figures.extracted = true;

  StatsInfo info;
  info.mesh = h.mesh_name();
  info.field = field_label(h.field());
  info.field_description = field->description();
  info.method = opts.method;
  info.samples = opts.samples;
  info.plm_subdivisions = opts.plm_subdivisions;
  info.tolerance = opts.tolerance;
  info.normalized = h.normalize();

  v1::JobOutput summary_out;
  v1::JobSummary* s = summary_out.mutable_summary();
  s->set_request_id(req.request_id);
  s->set_stats_json(stats_json(result, info));
  const IsolineStats& st = result.stats;
  s->set_polylines(st.polylines);
  s->set_closed_polylines(st.closed_polylines);
  s->set_points(st.points);
  s->set_crossed_faces(st.crossed_faces);
  s->set_e_avg(st.e_avg);
  s->set_e_max(st.e_max);
  s->set_seconds_total(st.seconds.total);
  s->set_field_description(info.field_description);
  fill_stats(st, *s->mutable_stats());

  // Everything is computed before anything streams, so that the outputs
  // come in the documented order (progress before results).
  const bool picture = h.outputs().picture();
  CutResult cut;
  if (h.outputs().cut()) {
    check_cancel(cancel);
    sink.progress("cut", 0, 1);
    CutOptions cut_opts;  // the CLI's defaults
    cut_opts.pool = &pool;
    cut_opts.cancel = &cancel;
    cut = cut_mesh(mesh, result, *field, cut_opts);
    t_cut = lap();
    sink.progress("cut", 1, 1);
    s->set_cut_json(cut_stats_json(cut, st.seconds.total));
    s->set_seconds_cut(cut.stats.seconds);
    for (double c : cut.sorted_isovalues) s->add_sorted_isovalues(c);
    s->set_bands(cut.bands.size());
  }
  std::string png;
  if (picture) {
    check_cancel(cancel);
    sink.progress("picture", 0, 1);
    RenderScene scene;
    if (h.outputs().cut())
      for (const TriangleMesh& b : cut.bands) scene.bands.push_back(&b);
    else
      scene.mesh = &mesh;
    scene.polylines = std::move(result.polylines);  // lent, not copied
    try {
      RenderOptions ro = render_options(h.outputs().picture_options());
      ro.cancel = &cancel;
      png = render_png_bytes(scene, ro);
    } catch (...) {
      result.polylines = std::move(scene.polylines);
      throw;
    }
    result.polylines = std::move(scene.polylines);
    sink.progress("picture", 1, 1);
    t_picture = lap();
  }
  field.reset();
  if (!h.outputs().cut() && !picture) mesh_ptr.reset();  // the mesh is not needed any more

  if (h.outputs().polylines())
    wire::for_each_polyline_chunk(result.polylines, [&](v1::PolylineChunk&& c) {
      check_cancel(cancel);
      v1::JobOutput out;
      *out.mutable_polylines() = std::move(c);
      send(std::move(out));
    });
  if (h.outputs().pieces())
    for_each_piece_chunk(result, [&](v1::PieceChunk&& c) {
      check_cancel(cancel);
      v1::JobOutput out;
      *out.mutable_pieces() = std::move(c);
      send(std::move(out));
    });
  result = IsolineResult();
  mesh_ptr.reset();

  for (size_t b = 0; b < cut.bands.size(); ++b) {
    wire::for_each_band_chunk(static_cast<uint32_t>(b), cut.bands[b], cut.band_original_vertex[b],
                              [&](v1::CutMeshChunk&& c) {
                                check_cancel(cancel);
                                v1::JobOutput out;
                                *out.mutable_cut_mesh() = std::move(c);
                                send(std::move(out));
                              });
    cut.bands[b] = TriangleMesh();  // sent: free it
    cut.band_original_vertex[b] = {};
  }

  for (size_t begin = 0; picture && begin < std::max<size_t>(png.size(), 1); begin += kPicturePart) {
    v1::JobOutput out;
    v1::Picture* p = out.mutable_picture();
    const size_t end = std::min(png.size(), begin + kPicturePart);
    p->set_png(png.substr(begin, end - begin));
    p->set_last(end == png.size());
    send(std::move(out));
  }

  check_cancel(cancel);
  send(std::move(summary_out));
  spdlog::debug(
      "job_phases request_id={} mesh_seconds={:.3f} field_seconds={:.3f} extract_seconds={:.3f} "
      "cut_seconds={:.3f} picture_seconds={:.3f} stream_seconds={:.3f}",
      req.request_id, t_mesh, t_field, t_extract, t_cut, t_picture, lap());
}

}  // namespace isoslice::server
