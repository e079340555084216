#pragma once
/// \file cpu_renderer.h
/// The multithreaded CPU backend: tiles of pixels over the thread pool, each pixel running the shared per-ray
/// code of raycast.h.
///
/// Threading model: one frame at a time over the whole pool. A frame is split into 16×16 tiles that every pool
/// thread (and the caller) take in turn, so one frame finishes as fast as the machine allows; frames asked for
/// from several threads (sessions, a scheduler) are rendered one after another, never interleaved on a core.
/// Fairness between sessions is the scheduler's job, latency per frame the pool's.

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "iso/backend.h"
#include "iso/frame.h"
#include "iso/pixel_kernel.h"
#include "iso/render_tree.h"

namespace iso {

class ThreadPool;

class CpuRenderer final : public Backend {
 public:
  /// A backend over `pool` (nullptr: the process-wide pool) that renders whichever tree each call names.
  explicit CpuRenderer(ThreadPool* pool = nullptr);
  /// The same, bound to one tree for the single-tree calls below (the command-line tool, tests).
  explicit CpuRenderer(std::shared_ptr<const RenderTree> tree, ThreadPool* pool = nullptr);

  FrameStats render(const std::shared_ptr<const RenderTree>& tree, const FrameRequest& request, Frame& out,
                    const RenderControl& control = {}) override;
  /// Renders with the bound tree; throws std::logic_error when none is bound.
  FrameStats render(const FrameRequest& request, Frame& out, const RenderControl& control = {});

  std::string name() const override { return "cpu"; }
  std::string device() const override;
  std::size_t resident_bytes() const override;

  /// The level auto-LOD picks for a ray whose nearest visible volume point is `distance` world units away.
  static int auto_level(const RenderTree& tree, const FrameRequest& request, double distance);
  int auto_level(const FrameRequest& request, double distance) const { return auto_level(tree(), request, distance); }

  /// The bound tree; throws std::logic_error when none is bound.
  const RenderTree& tree() const;

  /// TraversalOrder::plain_stack runs the CUDA kernel's per-pixel path on the CPU: one ray at a time, whatever
  /// FrameRequest::packets says, through the plain-stack traversal the device compiles. So the GPU's traversal is
  /// tested, and run under the sanitizers, on machines without a GPU. The default is the CPU's own order.
  void set_traversal_order(TraversalOrder order) { order_ = order; }

 private:
  template <class T, int D>
  void render_typed(const RenderTree& tree, const FrameRequest& request, Frame& out, const RenderControl& control,
                    std::size_t first_tile, std::uint64_t stamp);

  std::shared_ptr<const RenderTree> bound_;
  ThreadPool* pool_;
  TraversalOrder order_ = TraversalOrder::nearest_in_place;
  struct TileStats {
    PixelCounts counts;  ///< what the tile's pixels added (pixel_kernel.h)
    TileLodCounts lod;   ///< its hit pixels' levels and errors
    int level = 0;
    std::uint64_t stamp = 0;  ///< the render call that finished it (0: none yet)
  };
  // Per-frame scratch, reused across frames and sessions: frame_mutex_ makes the backend safe to share, and the
  // pool renders one frame at a time anyway.
  mutable std::mutex frame_mutex_;
  std::vector<LevelView> views_;
  std::vector<TileStats> tile_stats_;
  std::uint64_t calls_ = 0;  ///< render calls so far: each stamps the tiles it finishes
};

}  // namespace iso
