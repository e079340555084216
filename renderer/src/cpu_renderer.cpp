// The CPU backend: 16×16 pixel tiles handed out over the thread pool; per tile a level (fixed or from the pixel
// footprint), per pixel the shared per-ray code. No allocation per frame once the buffers have their size.
#include "iso/cpu_renderer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <functional>
#include <stdexcept>

#include "iso/raycast.h"
#include "iso/thread_pool.h"

namespace iso {
namespace {
constexpr int kTile = 16;
constexpr double kPi = 3.14159265358979323846;
}

Precision parse_precision(const std::string& s) {
  if (s == "float" || s == "f32" || s == "single") return Precision::f32;
  if (s == "double" || s == "f64") return Precision::f64;
  throw std::invalid_argument("unknown precision '" + s + "' (use float or double)");
}
RootMethod parse_root_method(const std::string& s) {
  if (s == "bernstein") return RootMethod::bernstein;
  if (s == "sturm") return RootMethod::sturm;
  if (s == "march") return RootMethod::march;
  throw std::invalid_argument("unknown root finder '" + s + "' (use bernstein, sturm or march)");
}
std::string to_string(Precision p) { return p == Precision::f32 ? "float" : "double"; }
std::string to_string(RootMethod m) {
  return m == RootMethod::bernstein ? "bernstein" : (m == RootMethod::sturm ? "sturm" : "march");
}

void validate_request(const FrameRequest& r, const RenderTree& tree) {
  auto fail = [](const std::string& m) { throw std::invalid_argument(m); };
  const Camera& c = r.camera;
  if (c.width < 1 || c.height < 1 || c.width > kMaxImageSide || c.height > kMaxImageSide)
    fail("image size " + std::to_string(c.width) + "x" + std::to_string(c.height) + " is outside 1.." +
         std::to_string(kMaxImageSide));
  if (r.isos.empty() || static_cast<int>(r.isos.size()) > kMaxIsosurfaces)
    fail("between 1 and 4 isosurfaces are needed, not " + std::to_string(r.isos.size()));
  for (const auto& s : r.isos) {
    if (!std::isfinite(s.value)) fail("isovalue must be finite");
    if (!(s.opacity >= 0 && s.opacity <= 1)) fail("opacity must be in [0, 1]");
    for (double ch : s.color)
      if (!(ch >= 0 && ch <= 1)) fail("colour components must be in [0, 1]");
  }
  if (r.level != kAutoLevel && (r.level < 0 || r.level >= tree.level_count()))
    fail("level " + std::to_string(r.level) + " is outside 0.." + std::to_string(tree.level_count() - 1));
  if (!(r.lod_bias > 0) || !std::isfinite(r.lod_bias)) fail("lod bias must be positive");
  if (!(r.march_step > 0) || r.march_step > 16) fail("march step must be in (0, 16] voxels");
  auto finite3 = [](const Vec3<double>& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); };
  if (!finite3(c.eye) || !finite3(c.target) || !finite3(c.up)) fail("camera vectors must be finite");
  Vec3<double> f = c.target - c.eye;
  if (length(f) <= 0) fail("camera eye and target coincide");
  if (length(cross(normalize(f), c.up)) < 1e-9) fail("camera up is parallel to the view direction");
  if (!c.orthographic && !(c.fovy_deg > 0 && c.fovy_deg < 180)) fail("fovy must be in (0, 180) degrees");
  if (c.orthographic && !(c.ortho_height > 0 && std::isfinite(c.ortho_height)))
    fail("orthographic height must be positive and finite");
}

CpuRenderer::CpuRenderer(std::shared_ptr<const RenderTree> tree, ThreadPool* pool)
    : tree_(std::move(tree)), pool_(pool ? pool : &ThreadPool::global()) {
  for (int j = 0; j < tree_->level_count(); ++j) views_.push_back(tree_->view(j));
}

int CpuRenderer::auto_level(const FrameRequest& r, double distance) const {
  const Camera& c = r.camera;
  const auto sp = tree_->spacing();
  const double min_spacing = std::min({sp[0], sp[1], sp[2]});
  const double pixel = c.orthographic ? c.ortho_height / c.height
                                      : std::max(distance, 1e-9) * 2.0 * std::tan(c.fovy_deg * kPi / 360.0) / c.height;
  // The coarsest level whose cell (2^j voxels) stays below bias × the pixel footprint.
  const double ratio = r.lod_bias * pixel / min_spacing;
  int j = ratio >= 1.0 ? static_cast<int>(std::floor(std::log2(ratio))) : 0;
  return std::clamp(j, 0, tree_->level_count() - 1);
}

FrameStats CpuRenderer::render(const FrameRequest& r, Frame& out) {
  validate_request(r, *tree_);
  const auto t0 = std::chrono::steady_clock::now();
  const int w = r.camera.width, h = r.camera.height;
  if (out.width != w || out.height != h || out.rgb.size() != static_cast<std::size_t>(w) * h * 3) {
    out.width = w;
    out.height = h;
    out.rgb.assign(static_cast<std::size_t>(w) * h * 3, 0);
  }
  // Buffers that were not asked for are emptied rather than left holding an older frame.
  out.depth.resize(r.want_depth ? static_cast<std::size_t>(w) * h : 0);
  out.normals.resize(r.want_normals ? static_cast<std::size_t>(w) * h * 3 : 0);
  const int tiles = ((w + kTile - 1) / kTile) * ((h + kTile - 1) / kTile);
  if (static_cast<int>(tile_stats_.size()) != tiles) tile_stats_.resize(static_cast<std::size_t>(tiles));
  const int d = tree_->degree();
  const bool dbl = r.precision == Precision::f64;
  if (d == 1) dbl ? render_typed<double, 1>(r, out) : render_typed<float, 1>(r, out);
  else if (d == 2) dbl ? render_typed<double, 2>(r, out) : render_typed<float, 2>(r, out);
  else dbl ? render_typed<double, 3>(r, out) : render_typed<float, 3>(r, out);
  FrameStats st;
  st.rays = static_cast<std::size_t>(w) * h;
  st.level_min = std::numeric_limits<int>::max();
  st.level_max = 0;
  for (const auto& t : tile_stats_) {
    st.hit_pixels += t.hits;
    st.nodes += t.nodes;
    st.cells += t.cells;
    st.polys += t.polys;
    st.roots += t.roots;
    st.level_min = std::min(st.level_min, t.level);
    st.level_max = std::max(st.level_max, t.level);
  }
  st.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return st;
}

template <class T, int D>
void CpuRenderer::render_typed(const FrameRequest& r, Frame& out) {
  const int w = r.camera.width, h = r.camera.height;
  const int tiles_x = (w + kTile - 1) / kTile;
  const CameraFrame<T> frame = make_frame<T>(r.camera);
  TraceParams<T> params;
  params.isos.count = static_cast<int>(r.isos.size());
  for (int i = 0; i < params.isos.count; ++i) {
    params.isos.value[i] = static_cast<T>(r.isos[static_cast<std::size_t>(i)].value);
    for (int ch = 0; ch < 3; ++ch) params.style[i].color[ch] = static_cast<T>(r.isos[static_cast<std::size_t>(i)].color[static_cast<std::size_t>(ch)]);
    params.style[i].opacity = static_cast<T>(r.isos[static_cast<std::size_t>(i)].opacity);
  }
  params.method = r.roots;
  params.cull = r.culling;
  const auto sp = tree_->spacing();
  const auto dims = tree_->dims();
  params.spacing = Vec3<T>{T(sp[0]), T(sp[1]), T(sp[2])};
  params.domain_hi = Vec3<T>{T(dims[0] - 1), T(dims[1] - 1), T(dims[2] - 1)};
  params.march_step = static_cast<T>(r.march_step * std::min({sp[0], sp[1], sp[2]}));
  const Vec3<double> box_hi{(dims[0] - 1) * sp[0], (dims[1] - 1) * sp[1], (dims[2] - 1) * sp[2]};
  const CameraFrame<double> frame_d = make_frame<double>(r.camera);

  auto render_tile = [&](std::size_t tile) {
    const int tx = static_cast<int>(tile) % tiles_x, ty = static_cast<int>(tile) / tiles_x;
    const int x0 = tx * kTile, y0 = ty * kTile, x1 = std::min(w, x0 + kTile), y1 = std::min(h, y0 + kTile);
    TileStats ts;
    // Level of detail: per tile, from the nearest box entry among its corner rays.
    int level = r.level;
    if (level == kAutoLevel) {
      double nearest = std::numeric_limits<double>::infinity();
      const int cx[3] = {x0, x1 - 1, (x0 + x1) / 2}, cy[3] = {y0, y1 - 1, (y0 + y1) / 2};
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
          Ray<double> ray = pixel_ray(frame_d, double(cx[a]), double(cy[b]));
          CellRay<double> cr = make_cell_ray(ray.origin, ray.dir);
          double ta, tb;
          if (slab(cr, Vec3<double>{0, 0, 0}, box_hi, 0.0, std::numeric_limits<double>::infinity(), ta, tb))
            nearest = std::min(nearest, ta);
        }
      level = std::isfinite(nearest) ? auto_level(r, nearest) : 0;
    }
    ts.level = level;
    const LevelView& view = views_[static_cast<std::size_t>(level)];
    for (int py = y0; py < y1; ++py)
      for (int px = x0; px < x1; ++px) {
        const Ray<T> ray = pixel_ray(frame, T(px), T(py));
        const TraceResult<T> res = trace_ray<T, D>(view, params, ray);
        const std::size_t pix = static_cast<std::size_t>(py) * w + px;
        for (int ch = 0; ch < 3; ++ch) {
          T v = res.rgb[ch] * T(255) + T(0.5);
          out.rgb[pix * 3 + ch] = static_cast<std::uint8_t>(v < T(0) ? T(0) : (v > T(255) ? T(255) : v));
        }
        if (r.want_depth) out.depth[pix] = res.hit ? static_cast<float>(res.depth) : std::numeric_limits<float>::infinity();
        if (r.want_normals) {
          out.normals[pix * 3 + 0] = static_cast<float>(res.normal.x);
          out.normals[pix * 3 + 1] = static_cast<float>(res.normal.y);
          out.normals[pix * 3 + 2] = static_cast<float>(res.normal.z);
        }
        ts.hits += res.hit ? 1 : 0;
        ts.nodes += res.traversal.nodes;
        ts.cells += res.traversal.cells;
        ts.polys += res.roots.polys;
        ts.roots += res.roots.roots;
      }
    tile_stats_[tile] = ts;
  };
  // A reference wrapper fits std::function's small buffer: no allocation per frame.
  pool_->parallel_for(0, tile_stats_.size(), 1, std::ref(render_tile));
}

}  // namespace iso
