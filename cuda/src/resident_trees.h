#pragma once
// The render trees resident on one CUDA device, shared by every frame: one device buffer per level (a copy of the
// level's host buffer, Level::storage), a device array of the levels' views, LRU eviction within a byte budget,
// and holds that keep a tree on the device while frames use it. Host code (the runtime API only); the kernels
// read what a Hold hands out.
#include <cuda_runtime.h>

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "device_memory.h"
#include "iso/backend.h"
#include "iso/level_view.h"
#include "iso/render_tree.h"

namespace iso::cuda {

/// One level as uploaded: its device buffer and the view whose pointers point into it.
struct DeviceLevel {
  DeviceBuffer buffer;
  LevelView view;
  bool uploaded = false;
};

/// One resident tree: its levels and the device array of their views the kernel indexes by level.
struct DeviceTree {
  std::weak_ptr<const RenderTree> tree;
  std::vector<DeviceLevel> levels;
  DeviceBuffer views;  ///< LevelView[level_count]
  std::uint64_t last_use = 0;
  int frames_using = 0;  ///< frames in flight on it: never evicted while > 0
  std::size_t bytes() const {
    std::size_t n = views.size();
    for (const auto& l : levels) n += l.buffer.size();
    return n;
  }
};

/// Thrown by ResidentTrees when a frame is stopped while it waits for device memory.
struct FrameCancelled {};

class ResidentTrees {
 public:
  explicit ResidentTrees(std::size_t budget) : budget_(budget) {}
  ResidentTrees(const ResidentTrees&) = delete;
  ResidentTrees& operator=(const ResidentTrees&) = delete;

  std::size_t budget() const { return budget_; }
  /// Device bytes of the resident trees as last published: lock-free (the /metrics handler reads it while an
  /// upload may hold the lock for as long as its copy takes).
  std::size_t bytes() const { return bytes_.load(std::memory_order_relaxed); }

  /// A tree held on the device for one frame: the levels `level` needs (kAutoLevel: all) are uploaded on
  /// `stream` before the constructor returns, and the tree is not evicted until the hold ends. Throws
  /// FrameCancelled when `control` stops the frame while it waits for room, std::runtime_error when the tree
  /// cannot fit the budget or a CUDA call fails (with the stream drained).
  class Hold {
   public:
    Hold(ResidentTrees& trees, const std::shared_ptr<const RenderTree>& tree, int level, cudaStream_t stream,
         const RenderControl& control);
    ~Hold();
    Hold(const Hold&) = delete;
    Hold& operator=(const Hold&) = delete;
    const LevelView* views() const { return views_; }  ///< device array, indexed by level
    /// Level j's view, held on the host with device pointers (j must be one of the levels uploaded).
    const LevelView& level_view(int j) const { return dt_->levels.at(static_cast<std::size_t>(j)).view; }

   private:
    ResidentTrees& trees_;
    DeviceTree* dt_ = nullptr;  ///< a std::map node: stays put while other entries come and go
    const LevelView* views_ = nullptr;
  };

 private:
  DeviceTree& resident(const std::shared_ptr<const RenderTree>& tree_ptr, int level, cudaStream_t stream,
                       std::unique_lock<std::mutex>& lock, const RenderControl& control);
  bool upload_level(const RenderTree& tree, const RenderTree* key, DeviceTree& dt, int j, cudaStream_t stream,
                    std::unique_lock<std::mutex>& lock);
  bool make_room(const RenderTree* keep, std::size_t bytes, std::unique_lock<std::mutex>& lock);
  [[noreturn]] void over_budget(std::size_t needed) const;
  void publish() { bytes_.store(resident_locked(), std::memory_order_relaxed); }
  std::size_t resident_locked() const;

  const std::size_t budget_;
  mutable std::mutex mutex_;  ///< trees_, use_clock_ and every DeviceTree in them
  std::condition_variable released_;  ///< a frame stopped using its tree (make_room waits for one)
  std::map<const RenderTree*, DeviceTree> trees_;
  std::atomic<std::size_t> bytes_{0};  ///< resident_locked() as last published
  std::uint64_t use_clock_ = 0;
};

}  // namespace iso::cuda
