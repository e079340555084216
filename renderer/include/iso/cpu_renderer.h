#pragma once
/// \file cpu_renderer.h
/// The multithreaded CPU backend: tiles of pixels over the thread pool, each pixel running the shared per-ray
/// code of raycast.h. One renderer per session is cheap; the render tree it reads is shared and immutable.

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "iso/camera.h"
#include "iso/render_tree.h"
#include "iso/roots.h"

namespace iso {

class ThreadPool;

enum class Precision { f32, f64 };
Precision parse_precision(const std::string& s);  ///< "float" | "double"; throws std::invalid_argument
RootMethod parse_root_method(const std::string& s);  ///< "bernstein" | "sturm" | "march"
std::string to_string(Precision p);
std::string to_string(RootMethod m);

/// One isosurface of a frame.
struct IsoSurface {
  double value = 0;
  std::array<double, 3> color{0.9, 0.9, 0.9};
  double opacity = 1.0;
};

constexpr int kAutoLevel = -1;
constexpr int kMaxIsosurfaces = 4;
constexpr int kMaxImageSide = 8192;

/// Everything that changes per frame. Changing any of it costs one frame, never a rebuild.
struct FrameRequest {
  Camera camera;
  std::vector<IsoSurface> isos;
  int level = 0;            ///< a fixed level, or kAutoLevel (per tile, from the pixel footprint)
  double lod_bias = 1.0;    ///< auto: a level is used while its cell is below bias × the pixel footprint
  RootMethod roots = RootMethod::bernstein;
  double march_step = 0.25; ///< voxels between samples (march only)
  Precision precision = Precision::f32;
  bool culling = true;      ///< min/max culling; off = the "no optimisation" baseline
  bool want_depth = true;
  bool want_normals = false;
};

/// Output buffers, reused from frame to frame (resized only when the image size changes).
struct Frame {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  ///< row 0 at the top
  std::vector<float> depth;       ///< s per pixel, +inf where nothing was hit
  std::vector<float> normals;     ///< 3 per pixel, world −∇F/|∇F| of the first hit (0 where none)
};

struct FrameStats {
  double render_ms = 0;
  std::size_t rays = 0, hit_pixels = 0, nodes = 0, cells = 0, polys = 0, roots = 0;
  int level_min = 0, level_max = 0;
};

/// Not thread-safe: one CpuRenderer per session or thread (it keeps per-frame scratch); they may all share one
/// RenderTree and one ThreadPool.
class CpuRenderer {
 public:
  explicit CpuRenderer(std::shared_ptr<const RenderTree> tree, ThreadPool* pool = nullptr);

  /// Renders one frame into `out`. Throws std::invalid_argument (with the field and value) on a bad request.
  FrameStats render(const FrameRequest& request, Frame& out);

  /// The level auto-LOD picks for a ray whose nearest visible volume point is `distance` world units away.
  int auto_level(const FrameRequest& request, double distance) const;

  const RenderTree& tree() const { return *tree_; }

 private:
  template <class T, int D>
  void render_typed(const FrameRequest& request, Frame& out);

  std::shared_ptr<const RenderTree> tree_;
  ThreadPool* pool_;
  std::vector<LevelView> views_;
  struct TileStats {
    std::size_t hits = 0, nodes = 0, cells = 0, polys = 0, roots = 0;
    int level = 0;
  };
  std::vector<TileStats> tile_stats_;
};

/// Validates a request against a tree; throws std::invalid_argument naming the problem.
void validate_request(const FrameRequest& request, const RenderTree& tree);

}  // namespace iso
