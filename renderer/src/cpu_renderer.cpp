// The CPU backend: 16×16 pixel tiles handed out over the thread pool, each running the shared pixel body
// (pixel_kernel.h: the tile's level, then per pixel the ray, trace_ray and the output writes). No allocation per
// frame once the buffers have their size.
#include "iso/cpu_renderer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>

#include "iso/dispatch_degree.h"
#include "iso/packet_raycast.h"
#include "iso/pixel_kernel_setup.h"
#include "iso/thread_pool.h"

namespace iso {
CpuRenderer::CpuRenderer(ThreadPool* pool) : pool_(pool ? pool : &ThreadPool::global()) {}

CpuRenderer::CpuRenderer(std::shared_ptr<const RenderTree> tree, ThreadPool* pool)
    : bound_(std::move(tree)), pool_(pool ? pool : &ThreadPool::global()) {}

const RenderTree& CpuRenderer::tree() const {
  if (!bound_) throw std::logic_error("CpuRenderer: no render tree is bound");
  return *bound_;
}

std::string CpuRenderer::device() const { return "cpu: " + std::to_string(pool_->size()) + " threads"; }

std::size_t CpuRenderer::resident_bytes() const {
  std::lock_guard<std::mutex> lock(frame_mutex_);
  return views_.capacity() * sizeof(LevelView) + tile_stats_.capacity() * sizeof(TileStats);
}

int CpuRenderer::auto_level(const RenderTree& tree, const FrameRequest& r, double distance) {
  return lod_level(make_lod_params(tree, r), distance);
}

FrameStats CpuRenderer::render(const FrameRequest& request, Frame& out, const RenderControl& control) {
  if (!bound_) throw std::logic_error("CpuRenderer: no render tree is bound");
  return render(bound_, request, out, control);
}

FrameStats CpuRenderer::render(const std::shared_ptr<const RenderTree>& tree_ptr, const FrameRequest& r, Frame& out,
                               const RenderControl& control) {
  if (!tree_ptr) throw std::invalid_argument("no render tree given");
  const RenderTree& tree = *tree_ptr;
  validate_request(r, tree);
  std::lock_guard<std::mutex> lock(frame_mutex_);
  const auto t0 = std::chrono::steady_clock::now();
  const int w = r.camera.width, h = r.camera.height;
  prepare_frame(r, out);
  const std::size_t tiles = static_cast<std::size_t>((w + kPixelTile - 1) / kPixelTile) *
                            static_cast<std::size_t>((h + kPixelTile - 1) / kPixelTile);
  const std::size_t first = std::min(control.first_tile, tiles);
  // Nothing is reset per call: a 16 MP frame has 65 536 tiles and a slice may render a handful, so a tile counts
  // as done by this call only when it carries this call's stamp.
  tile_stats_.resize(tiles);
  const std::uint64_t stamp = ++calls_;
  views_.clear();
  for (int j = 0; j < tree.level_count(); ++j) views_.push_back(tree.view(j));
  dispatch_degree(tree.degree(), [&](auto deg) {
    constexpr int D = decltype(deg)::value;
    if (r.precision == Precision::f64) render_typed<double, D>(tree, r, out, control, first, stamp);
    else render_typed<float, D>(tree, r, out, control, first, stamp);
  });
  FrameStats st;
  st.rays = static_cast<std::size_t>(w) * h;
  st.level_min = std::numeric_limits<int>::max();
  st.level_max = 0;
  st.tiles_total = tiles;
  // The slice ends at its first tile not done: tiles are handed out in order and a started one finishes unless
  // the frame is stopped, so only a stop (or a thread that found the slice over just before starting its tile)
  // leaves a gap. Tiles done past it are not counted; the next slice renders them again.
  st.next_tile = first;
  while (st.next_tile < tiles && tile_stats_[st.next_tile].stamp == stamp) ++st.next_tile;
  for (std::size_t i = first; i < st.next_tile; ++i) {
    const TileStats& t = tile_stats_[i];
    ++st.tiles_done;
    st.hit_pixels += t.counts.hits;
    st.nodes += t.counts.nodes;
    st.cells += t.counts.cells;
    st.polys += t.counts.polys;
    st.roots += t.counts.roots;
    st.level_min = std::min(st.level_min, t.level);
    st.level_max = std::max(st.level_max, t.level);
    for (int b = 0; b < TileLodCounts::kBins; ++b) st.lod.bins[static_cast<std::size_t>(b)] += t.lod.bins[b];
    for (int j = 0; j < TileLodCounts::kLevels; ++j) st.lod.level_pixels[static_cast<std::size_t>(j)] += t.lod.levels[j];
    st.lod.max_px = std::max(st.lod.max_px, static_cast<double>(t.lod.max_px));
  }
  if (st.tiles_done == 0) st.level_min = 0;
  st.cancelled = !st.complete() && control.should_stop();
  st.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return st;
}

static_assert(TileLodCounts::kBins == LodErrorStats::kBins && TileLodCounts::kLevels == LodErrorStats::kLevels,
              "a tile's error counts add into the frame's bin by bin");

namespace {

/// Packets are square blocks of kPacketSide² pixels: 16 lanes, two AVX2 registers of floats (one AVX-512).
constexpr int kPacketSide = 4;
constexpr int kPacketLanes = kPacketSide * kPacketSide;
static_assert(kPixelTile % kPacketSide == 0, "packets tile the level's tiles");

/// The pixels of the block at (bx, by), clipped to [.., x1) × [.., y1), traced as one packet and written.
template <class T, int D>
void render_packet(const PixelKernel<T>& kernel, const LevelView& view, int bx, int by, int x1, int y1,
                   PixelCounts& counts) {
  T pxs[kPacketLanes], pys[kPacketLanes];
  int px[kPacketLanes], py[kPacketLanes];
  int count = 0;
  for (int y = by; y < by + kPacketSide && y < y1; ++y)
    for (int x = bx; x < bx + kPacketSide && x < x1; ++x) {
      px[count] = x;
      py[count] = y;
      ++count;
    }
  // Lanes past the image's edge repeat its last pixel (traced, never written).
  for (int l = 0; l < kPacketLanes; ++l) {
    pxs[l] = T(px[l < count ? l : count - 1]);
    pys[l] = T(py[l < count ? l : count - 1]);
  }
  PacketRays<T, kPacketLanes> rays;
  rays.set_pixels(kernel.camera, pxs, pys);
  TraceResult<T> res[kPacketLanes];
  TraversalCounters traversal;
  trace_packet<T, D, kPacketLanes>(view, kernel.params, rays, count, res, traversal);
  // Counted in a local first: the pixel writes go through pointers that the compiler must assume may alias
  // `counts`, which would then make every pixel's five additions a load and a store.
  PixelCounts local;
  for (int l = 0; l < count; ++l) kernel.write(px[l], py[l], res[l], local);
  local.nodes += traversal.nodes;
  local.cells += traversal.cells;
  counts += local;
}

}  // namespace

template <class T, int D>
void CpuRenderer::render_typed(const RenderTree& tree, const FrameRequest& r, Frame& out,
                               const RenderControl& control, std::size_t first_tile, std::uint64_t stamp) {
  const int w = r.camera.width, h = r.camera.height;
  const int tiles_x = (w + kPixelTile - 1) / kPixelTile;
  PixelKernel<T> kernel = make_pixel_kernel<T>(tree, r);
  kernel.rgb = out.rgb.data();
  kernel.depth = r.want_depth ? out.depth.data() : nullptr;
  kernel.normals = r.want_normals ? out.normals.data() : nullptr;

  auto render_tile = [&](std::size_t tile) {
    // Checked per tile and again per row of packets (per pixel row one ray at a time): a cancelled or late frame
    // stops within one row's time, even when one tile of an expensive request takes long, and reports the tiles
    // it finished (a tile left midway is not counted as done).
    // A new slice's first tile always runs (unless stopped), so every slice makes progress. Once stopped or over,
    // the pool hands out no further tile: a slice costs the tiles it renders, not the frame's remaining ones.
    if (control.should_stop() || (tile > first_tile && control.slice_over())) return ThreadPool::skip_remaining();
    const int tx = static_cast<int>(tile) % tiles_x, ty = static_cast<int>(tile) / tiles_x;
    const int x0 = tx * kPixelTile, y0 = ty * kPixelTile;
    const int x1 = std::min(w, x0 + kPixelTile), y1 = std::min(h, y0 + kPixelTile);
    const int level = kernel.tile_level(x0, y0, x1, y1);
    const LevelView& view = views_[static_cast<std::size_t>(level)];
    TileStats ts;
    const bool per_ray_levels = kernel.error_bounded() && level > 0;  // from level 0 it is level 0's frame
    if (per_ray_levels) {
      // One ray at a time (no packets): each ray chooses its own levels.
      for (int py = y0; py < y1; ++py) {
        if (py > y0 && control.should_stop()) return;
        for (int px = x0; px < x1; ++px) {
          const std::uint64_t hits = ts.counts.hits;
          const LodTrace<T> lt =
              order_ == TraversalOrder::plain_stack
                  ? kernel.template shade_lod<D, TraversalOrder::plain_stack>(views_.data(), level, px, py, ts.counts)
                  : kernel.template shade_lod<D>(views_.data(), level, px, py, ts.counts);
          if (ts.counts.hits != hits) ts.lod.add_hit(lt.first_level, static_cast<float>(lt.err_px));
        }
      }
    } else if (order_ == TraversalOrder::plain_stack) {  // the CUDA kernel's path (cuda_backend.cu, render_band)
      for (int py = y0; py < y1; ++py) {
        if (py > y0 && control.should_stop()) return;
        for (int px = x0; px < x1; ++px)
          kernel.template shade<D, TraversalOrder::plain_stack>(view, px, py, ts.counts);
      }
    } else if (r.packets) {
      for (int by = y0; by < y1; by += kPacketSide) {
        if (by > y0 && control.should_stop()) return;
        for (int bx = x0; bx < x1; bx += kPacketSide) render_packet<T, D>(kernel, view, bx, by, x1, y1, ts.counts);
      }
    } else {
      for (int py = y0; py < y1; ++py) {
        if (py > y0 && control.should_stop()) return;
        for (int px = x0; px < x1; ++px) kernel.template shade<D>(view, px, py, ts.counts);
      }
    }
    if (!per_ray_levels) {
      // A fixed (or "fastest") level: every hit is the tile's level's, its error not bounded here (0: exact only
      // at level 0; the report counts coarse "fastest" hits as level-j hits of unknown error, bin 0).
      ts.lod.levels[std::min(level, TileLodCounts::kLevels - 1)] = static_cast<std::uint16_t>(ts.counts.hits);
      ts.lod.bins[0] = static_cast<std::uint16_t>(ts.counts.hits);
    }
    ts.level = level;
    ts.stamp = stamp;
    tile_stats_[tile] = ts;
  };
  // A reference wrapper fits std::function's small buffer: no allocation per frame.
  pool_->parallel_for(first_tile, tile_stats_.size(), 1, std::ref(render_tile));
}

}  // namespace iso
