#pragma once
/// \file frame.h
/// The backend-neutral frame types: what a client asks for (FrameRequest), what a backend writes (Frame) and
/// what it reports (FrameStats), with the limits every backend and the service enforce. The CPU backend, the
/// CUDA backend and the server all include this header; none of them defines its own copy.

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <memory_resource>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "iso/camera.h"
#include "iso/look_inside.h"
#include "iso/roots.h"

namespace iso {

class RenderTree;

enum class Precision { f32, f64 };

/// "float" (also "f32", "single") | "double" ("f64"); throws std::invalid_argument naming the accepted names.
Precision parse_precision(const std::string& s);
/// "bernstein" | "sturm" | "march"; throws std::invalid_argument naming the accepted names.
RootMethod parse_root_method(const std::string& s);
std::string to_string(Precision p);
std::string to_string(RootMethod m);

/// One isosurface of a frame.
struct IsoSurface {
  double value = 0;
  std::array<double, 3> color{0.9, 0.9, 0.9};
  double opacity = 1.0;
};

/// Limits on a request: a frame beyond them is refused before any work.
constexpr int kAutoLevel = -1;
constexpr int kMaxIsosurfaces = 4;
constexpr int kMaxImageSide = 8192;
constexpr std::int64_t kMaxImagePixels = 16LL * 1024 * 1024;  ///< 16 MP
constexpr double kMaxMarchStepVoxels = 16.0;
/// The finest march step a client may ask for (the CLI allows finer, for studies on one's own machine): below
/// it a ray costs more samples than any picture needs (1/64 voxel is 16× finer than the default).
constexpr double kMinServedMarchStepVoxels = 1.0 / 64.0;
/// Auto level's default error budget (FrameRequest::lod_pixels) and the largest finite one.
constexpr double kDefaultLodPixels = 0.5;
constexpr double kMaxLodPixels = 64.0;

/// Everything that changes per frame. Changing any of it costs one frame, never a rebuild.
struct FrameRequest {
  Camera camera;
  std::vector<IsoSurface> isos;
  int level = 0;            ///< a fixed level, or kAutoLevel (error-bounded: lod_pixels)
  double lod_bias = 1.0;    ///< auto: a tile starts at the coarsest level whose cell is below bias × its footprint
  /// Auto level's error budget in pixels: a ray keeps a coarse level's hit only while the surface's possible
  /// displacement against level 0 (the level's stored error bound over the gradient), projected to pixels at
  /// the hit, stays within it; otherwise it goes on from that cell at the next finer level, down to level 0.
  /// Coarse levels are traversed with their bounds widened by their error bound, so no surface of level 0 is
  /// lost. +inf ("fastest"): each tile's start level as it is, no widening and no refinement (no error bound).
  double lod_pixels = kDefaultLodPixels;
  RootMethod roots = RootMethod::bernstein;
  double march_step_voxels = 0.25;  ///< samples per voxel of the finest spacing (march only)
  Precision precision = Precision::f32;
  bool culling = true;      ///< min/max culling; off = the "no optimisation" baseline
  /// CPU backend: trace 4×4 blocks of pixels as packets through the pyramid (packet_raycast.h); off = one ray at
  /// a time. Both give the same frame. Other backends ignore it.
  bool packets = true;
  bool want_depth = true;
  bool want_normals = false;
  /// Looking inside (look_inside.h): at most kMaxClipPlanes planes and a crop box cut each ray's interval before
  /// traversal; caps and colouring. All off by default, and then a frame is bit-identical to one without them.
  std::vector<ClipPlane> clip;
  CropBox crop;
  Inside inside = Inside::above;
  Coloring color;
  /// A second dataset's tree on the same grid (dims and spacing), sampled at level 0 at each hit: for colouring
  /// by it (ColorBy::second_dataset) and for picks, which then report its value. Set by the caller (the server
  /// resolves `second_dataset` names); null: none.
  std::shared_ptr<const RenderTree> second_tree;
};

/// A frame buffer's allocator: a std::pmr allocator (the memory comes from the frame's resource) whose resize
/// default-initialises new elements instead of constructing each one through the resource's construct call. A
/// 16 MP frame's 48 MB of rgb took ~1.8 s to size that way under ASan (and a SIGTERM waited for it); the buffers
/// are cleared with memset instead (prepare_frame).
template <class T>
class FrameAllocator : public std::pmr::polymorphic_allocator<T> {
 public:
  using Base = std::pmr::polymorphic_allocator<T>;
  using Base::Base;
  FrameAllocator(const Base& other) noexcept : Base(other) {}  // NOLINT: implicit, as between pmr allocators
  template <class U>
  FrameAllocator(const FrameAllocator<U>& other) noexcept : Base(other.resource()) {}  // NOLINT
  template <class U>
  struct rebind {
    using other = FrameAllocator<U>;
  };
  /// Copies of a frame keep the default resource, as pmr containers do.
  FrameAllocator select_on_container_copy_construction() const { return FrameAllocator(); }
  /// Trivial types only (the frame's bytes and floats): anything else is value-initialised as usual.
  template <class U, std::enable_if_t<std::is_trivially_default_constructible_v<U>, int> = 0>  // C++17: nvcc
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    Base::construct(p, std::forward<Args>(args)...);
  }
};
template <class T>
using FrameBuffer = std::vector<T, FrameAllocator<T>>;

/// Output buffers, reused from frame to frame (resized only when the image size changes). Their memory comes from
/// a std::pmr resource: the heap by default; a backend may move a frame to memory of its own (use_memory), as the
/// CUDA backend does with pinned host memory so that its readback lands here directly, without a host copy.
struct Frame {
  int width = 0, height = 0;
  FrameBuffer<std::uint8_t> rgb;  ///< row 0 at the top
  FrameBuffer<float> depth;       ///< s per pixel, +inf where nothing was hit (empty unless asked for)
  FrameBuffer<float> normals;     ///< 3 per pixel, world −∇F/|∇F| of the first hit (0 where none)

  std::pmr::memory_resource* memory() const { return rgb.get_allocator().resource(); }
  /// Empties the buffers and takes later ones from `memory` (which must outlive the frame). A pmr vector keeps
  /// its allocator through assignment, so each buffer is made anew in place.
  void use_memory(std::pmr::memory_resource* memory);
};

/// Auto level's error report (FrameRequest::lod_pixels): per hit pixel, the largest projected displacement of
/// its hits against level 0, in pixels (0 for hits at level 0), as a histogram, and the hit pixels per level of
/// their first hit. Mergeable across slices and tiles.
struct LodErrorStats {
  /// Bin 0: exact (0 px). Bin b in 1..kBins−2: (2^(b−10), 2^(b−9)] px, so bin 9 ends at 1 px; the last bin is
  /// everything above 2^(kBins−11) px.
  static constexpr int kBins = 16;
  static constexpr int kLevels = 16;
  std::array<std::uint64_t, kBins> bins{};
  std::array<std::uint64_t, kLevels> level_pixels{};  ///< hit pixels by the level of their first hit
  double max_px = 0;
  static double bin_upper_px(int b);  ///< the bin's upper edge (0 for bin 0, +inf for the last)
  /// The p-quantile (0..1) of the hit pixels' error, as the upper edge of its bin (so never below the true
  /// quantile), capped by max_px; 0 without hit pixels.
  double quantile_px(double p) const;
  void add(const LodErrorStats& o);
};

/// What one frame cost and found.
struct FrameStats {
  double render_ms = 0;
  std::size_t rays = 0, hit_pixels = 0, nodes = 0, cells = 0, polys = 0, roots = 0;
  int level_min = 0, level_max = 0;  ///< the tiles' (start) levels
  LodErrorStats lod;                  ///< hits by level and their error (every frame: fixed levels report theirs)
  /// The frame was stopped (cancel flag or deadline) before every tile was rendered; its pixels are partial.
  bool cancelled = false;
  /// Tiles this call rendered, of the frame's tiles_total. The frame is complete once next_tile == tiles_total:
  /// next_tile is the first tile not rendered, where the next slice starts (backend.h, RenderControl).
  std::size_t tiles_done = 0, tiles_total = 0, next_tile = 0;
  bool complete() const { return next_tile >= tiles_total; }
};

/// Adds one slice's stats to a frame's running total (render time, counts, tiles and levels; next_tile and
/// cancelled are the slice's), for callers that render a frame in slices (backend.h, RenderControl).
void add_slice(FrameStats& total, const FrameStats& slice);

/// Validates a request against a tree's levels; throws std::invalid_argument naming the field and the value.
void validate_request(const FrameRequest& request, const RenderTree& tree);

/// Sizes `out` for `request` (every backend): rgb kept when the size is unchanged, depth and normals sized when
/// asked for and emptied otherwise, so a buffer never holds an older frame's data as if it were this one's.
void prepare_frame(const FrameRequest& request, Frame& out);

}  // namespace iso
