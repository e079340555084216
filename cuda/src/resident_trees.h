#pragma once
// The render trees resident on one CUDA device, shared by every frame: one device buffer per level (a copy of the
// level's host buffer, Level::storage), a device array of the levels' views, LRU eviction within a byte budget,
// and holds that keep a frame's trees on the device while it uses them. Plain C++: the device calls go through a
// TreeDevice (tree_device.h; the CUDA runtime in the backend, a fake in tests/cuda); the kernels read what a Hold
// hands out.
#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "iso/backend.h"
#include "iso/level_view.h"
#include "iso/render_tree.h"
#include "tree_device.h"

namespace iso::cuda {

/// One level as uploaded: its device buffer and the view whose pointers point into it.
struct DeviceLevel {
  TreeBuffer buffer;
  LevelView view;
  bool uploaded = false;
};

/// One resident tree: its levels and the device array of their views the kernel indexes by level.
struct DeviceTree {
  std::weak_ptr<const RenderTree> tree;
  std::vector<DeviceLevel> levels;
  TreeBuffer views;  ///< LevelView[level_count]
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
  /// `device` outlives this.
  ResidentTrees(std::size_t budget, TreeDevice& device) : budget_(budget), device_(device) {}
  ResidentTrees(const ResidentTrees&) = delete;
  ResidentTrees& operator=(const ResidentTrees&) = delete;

  std::size_t budget() const { return budget_; }
  /// Device bytes of the resident trees as last published: lock-free (the /metrics handler reads it while an
  /// upload may hold the lock for as long as its copy takes).
  std::size_t bytes() const { return bytes_.load(std::memory_order_relaxed); }
  /// How many times a frame has waited for other frames' holds to end, and how many frames wait now (lock-free;
  /// the tests watch them).
  std::size_t waits() const { return waits_.load(std::memory_order_relaxed); }
  int waiting() const { return waiting_.load(std::memory_order_relaxed); }

  /// A frame's trees held on the device for the frame: the levels `level` needs (kAutoLevel: all) are uploaded
  /// on `stream` before the constructor returns, and the trees are not evicted until the hold ends. Throws
  /// FrameCancelled when `control` stops the frame while it waits for room, std::runtime_error when the trees
  /// cannot fit the budget together or a device call fails (with the stream drained).
  ///
  /// A frame takes every tree it needs in one Hold. A frame holds nothing while it waits for room, so frames
  /// in flight always end and a waiting frame proceeds; a frame that waited for room while holding another Hold
  /// could wait on a frame waiting on it (each holding the tree the other needs evicted) until its deadline.
  class Hold {
   public:
    /// One tree.
    Hold(ResidentTrees& trees, const std::shared_ptr<const RenderTree>& tree, int level, DeviceStream stream,
         const RenderControl& control)
        : Hold(trees, tree, level, nullptr, 0, stream, control) {}
    /// The frame's tree and, unless null, a second dataset's (its levels `second_level` needs), taken together:
    /// both fit the budget beside each other or neither is held.
    Hold(ResidentTrees& trees, const std::shared_ptr<const RenderTree>& tree, int level,
         const std::shared_ptr<const RenderTree>& second, int second_level, DeviceStream stream,
         const RenderControl& control);
    ~Hold();
    Hold(const Hold&) = delete;
    Hold& operator=(const Hold&) = delete;
    /// The frame's tree's device array of level views, indexed by level.
    const LevelView* views() const { return static_cast<const LevelView*>(tree_->views.get()); }
    /// Level j's view, held on the host with device pointers (j must be one of the levels uploaded).
    const LevelView& level_view(int j) const { return tree_->levels.at(static_cast<std::size_t>(j)).view; }
    /// The second dataset's device array of level views, null without one.
    const LevelView* second_views() const {
      return second_ ? static_cast<const LevelView*>(second_->views.get()) : nullptr;
    }
    /// The second dataset's level j on the host with device pointers (null without one).
    const LevelView* second_level_view(int j) const {
      return second_ ? &second_->levels.at(static_cast<std::size_t>(j)).view : nullptr;
    }

   private:
    ResidentTrees& trees_;
    DeviceTree* tree_ = nullptr;    ///< std::map nodes: stay put while other entries come and go
    DeviceTree* second_ = nullptr;  ///< == tree_ when the second dataset is the frame's own tree
  };

 private:
  struct Need;   ///< one tree a frame needs and which of its levels
  struct Needs;  ///< the trees a frame needs: at most two, distinct
  void acquire(Needs& needs, DeviceStream stream, std::unique_lock<std::mutex>& lock, const RenderControl& control);
  bool resident(Need& need, const Needs& keep, DeviceStream stream, std::unique_lock<std::mutex>& lock);
  bool upload_level(const RenderTree& tree, const Needs& keep, DeviceTree& dt, int j, DeviceStream stream,
                    std::unique_lock<std::mutex>& lock);
  bool make_room(const Needs& keep, std::size_t bytes, std::unique_lock<std::mutex>& lock);
  [[noreturn]] void over_budget(std::size_t needed) const;
  void publish() { bytes_.store(resident_locked(), std::memory_order_relaxed); }
  std::size_t resident_locked() const;

  const std::size_t budget_;
  TreeDevice& device_;
  mutable std::mutex mutex_;  ///< trees_, use_clock_ and every DeviceTree in them
  std::condition_variable released_;  ///< a frame stopped using its trees (make_room waits for one)
  std::map<const RenderTree*, DeviceTree> trees_;
  std::atomic<std::size_t> bytes_{0};  ///< resident_locked() as last published
  std::atomic<std::size_t> waits_{0};
  std::atomic<int> waiting_{0};
  std::uint64_t use_clock_ = 0;
};

}  // namespace iso::cuda
