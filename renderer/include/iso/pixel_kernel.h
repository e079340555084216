#pragma once
/// \file pixel_kernel.h
/// The whole per-pixel body of a frame, shared by every backend: the CPU thread pool runs it over 16×16 tiles,
/// the CUDA backend launches it with one thread per pixel and one block per tile (as NanoVDB's ray-tracing
/// example runs one render operator on host and device). Everything a pixel needs is in PixelKernel, a plain
/// struct of values and raw pointers that is built once per frame on the host (make_pixel_kernel) and copied to
/// wherever it runs. No second copy of the math exists anywhere.
///
/// Per tile: the level (fixed, or auto-LOD from the nearest box entry of the tile's corner and middle rays, in
/// double). Per pixel: the ray, trace_ray, RGB8 packing, and the depth and normal writes when asked for.

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "iso/camera.h"
#include "iso/hd.h"
#include "iso/level_view.h"
#include "iso/raycast.h"
#include "iso/traverse.h"

namespace iso {

/// Tiles of kPixelTile × kPixelTile pixels share a level (CPU tiles, CUDA blocks).
constexpr int kPixelTile = 16;

/// Auto-LOD's inputs: the coarsest level whose cell (2^j voxels) stays below bias × the pixel footprint.
struct LodParams {
  bool orthographic = false;
  double ortho_height = 1.0;   ///< world units of the image height (orthographic)
  double two_tan_half = 0.0;   ///< 2·tan(fovy/2) (perspective): the footprint at distance d is d·this/height
  int height = 1;
  double bias = 1.0;
  double min_spacing = 1.0;
  int level_count = 1;
};

/// The level auto-LOD picks for a ray whose nearest visible volume point is `distance` world units away.
ISO_HD_INLINE int lod_level(const LodParams& p, double distance) {
  const double pixel = p.orthographic ? p.ortho_height / p.height
                                      : (distance > 1e-9 ? distance : 1e-9) * p.two_tan_half / p.height;
  const double ratio = p.bias * pixel / p.min_spacing;
  int j = ratio >= 1.0 ? static_cast<int>(std::floor(std::log2(ratio))) : 0;
  return j < 0 ? 0 : (j > p.level_count - 1 ? p.level_count - 1 : j);
}

/// What one pixel adds to a frame's counters.
struct PixelCounts {
  std::uint64_t hits = 0, nodes = 0, cells = 0, polys = 0, roots = 0;
  ISO_HD_INLINE PixelCounts& operator+=(const PixelCounts& o) {
    hits += o.hits;
    nodes += o.nodes;
    cells += o.cells;
    polys += o.polys;
    roots += o.roots;
    return *this;
  }
};

/// What a tile's hit pixels add to the error-bounded auto level's report (FrameStats::lod): the error bin and
/// the first hit's level per hit pixel (at most 256 per tile: 16-bit counts), and the largest error.
struct TileLodCounts {
  static constexpr int kBins = 16;    ///< LodErrorStats::kBins
  static constexpr int kLevels = 16;  ///< LodErrorStats::kLevels
  std::uint16_t bins[kBins] = {};
  std::uint16_t levels[kLevels] = {};
  float max_px = 0;
  /// The bin of an error (LodErrorStats::bins): 0 exact, b ≤ 2^(b−9) px, the last one above.
  ISO_HD_INLINE static int bin_of(float px) {
    if (!(px > 0.0f)) return 0;
    int b = 1;
    float edge = 1.0f / 256.0f;
    while (b < kBins - 1 && px > edge) {
      ++b;
      edge *= 2.0f;
    }
    return b;
  }
  ISO_HD_INLINE void add_hit(int level, float px) {
    ++bins[bin_of(px)];
    ++levels[level < kLevels ? level : kLevels - 1];
    max_px = px > max_px ? px : max_px;
  }
};

/// The per-frame constants and output pointers of the pixel body (host or device pointers, owned elsewhere).
template <class T>
struct PixelKernel {
  CameraFrame<T> camera;
  CameraFrame<double> camera_d;  ///< the auto-LOD probe rays are traced in double on every backend
  TraceParams<T> params;
  int level = 0;                 ///< fixed level, or kAutoLevelValue (frame.h's kAutoLevel)
  LodParams lod;
  double box_hi[3] = {0, 0, 0};  ///< the volume's world box is [0, box_hi]
  int width = 1, height = 1;
  std::uint8_t* rgb = nullptr;   ///< width × height × 3
  float* depth = nullptr;        ///< width × height, or nullptr when not asked for
  float* normals = nullptr;      ///< width × height × 3, or nullptr

  static constexpr int kAutoLevelValue = -1;

  /// Whether the frame is the error-bounded auto level (shade_lod per pixel from the tile's level).
  ISO_HD_INLINE bool error_bounded() const { return level == kAutoLevelValue && params.lod.budget_px > T(0); }

  /// The level of the tile [x0, x1) × [y0, y1): fixed, or auto's (the error-bounded auto level's start level).
  /// Auto: from the nearest box entry of the tile's corner and middle rays; where they all miss the box (which
  /// other rays of the tile may still hit), from the eye's distance to the box.
  ISO_HD int tile_level(int x0, int y0, int x1, int y1) const {
    if (level != kAutoLevelValue) return level;
    double nearest = infinity_value<double>();
    const int cx[3] = {x0, x1 - 1, (x0 + x1) / 2}, cy[3] = {y0, y1 - 1, (y0 + y1) / 2};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        const Ray<double> ray = pixel_ray(camera_d, double(cx[a]), double(cy[b]));
        const CellRay<double> cr = make_cell_ray(ray.origin, ray.dir);
        double ta, tb;
        if (slab(cr, Vec3<double>{0, 0, 0}, Vec3<double>{box_hi[0], box_hi[1], box_hi[2]}, 0.0,
                 infinity_value<double>(), ta, tb))
          nearest = ta < nearest ? ta : nearest;
      }
    if (!(nearest < infinity_value<double>())) {
      double d2 = 0;
      for (int ax = 0; ax < 3; ++ax) {
        const double e = camera_d.eye[ax];
        const double out = e < 0.0 ? -e : (e > box_hi[ax] ? e - box_hi[ax] : 0.0);
        d2 += out * out;
      }
      nearest = std::sqrt(d2);
    }
    return lod_level(lod, nearest);
  }

  /// Traces pixel (px, py) with the error-bounded auto level from level `start` of `views` (every level) and
  /// writes its outputs; returns the level of its first hit and its error (for TileLodCounts; counts.hits says
  /// whether it hit).
  template <int D, TraversalOrder Order = TraversalOrder::nearest_in_place>
  ISO_HD LodTrace<T> shade_lod(const LevelView* views, int start, int px, int py, PixelCounts& counts) const {
    const Ray<T> ray = pixel_ray(camera, T(px), T(py));
    LodTrace<T> lt;
    write(px, py, trace_ray_lod<T, D, Order>(views, start, params, ray, lt), counts);
    return lt;
  }

  /// Traces pixel (px, py) through `view` (the tile's level) and writes its outputs.
  template <int D, TraversalOrder Order = TraversalOrder::nearest_in_place>
  ISO_HD void shade(const LevelView& view, int px, int py, PixelCounts& counts) const {
    const Ray<T> ray = pixel_ray(camera, T(px), T(py));
    write(px, py, trace_ray<T, D, Order>(view, params, ray), counts);
  }

  /// Writes pixel (px, py)'s outputs from its ray's result and adds its counters.
  ISO_HD void write(int px, int py, const TraceResult<T>& res, PixelCounts& counts) const {
    const std::size_t pix = static_cast<std::size_t>(py) * static_cast<std::size_t>(width) + static_cast<std::size_t>(px);
    for (int ch = 0; ch < 3; ++ch) {
      T v = res.rgb[ch] * T(255) + T(0.5);
      rgb[pix * 3 + ch] = static_cast<std::uint8_t>(v < T(0) ? T(0) : (v > T(255) ? T(255) : v));
    }
    if (depth != nullptr) depth[pix] = res.hit ? static_cast<float>(res.depth) : infinity_value<float>();
    if (normals != nullptr) {
      normals[pix * 3 + 0] = static_cast<float>(res.normal.x);
      normals[pix * 3 + 1] = static_cast<float>(res.normal.y);
      normals[pix * 3 + 2] = static_cast<float>(res.normal.z);
    }
    counts.hits += res.hit ? 1 : 0;
    counts.nodes += res.traversal.nodes;
    counts.cells += res.traversal.cells;
    counts.polys += res.roots.polys;
    counts.roots += res.roots.roots;
  }
};

}  // namespace iso
