// The render trees resident on one CUDA device (resident_trees.h).
#include "resident_trees.h"

#include <array>
#include <chrono>
#include <stdexcept>
#include <string>

#include "iso/packed_level.h"

namespace iso::cuda {

/// One tree a frame needs and which of its levels (kAutoLevel: all): up to two requests, when the second dataset
/// is the frame's own tree.
struct ResidentTrees::Need {
  const std::shared_ptr<const RenderTree>* tree = nullptr;
  std::array<int, 2> levels{};
  int level_count = 0;
  DeviceTree* resident = nullptr;  ///< once acquire() returns
  bool needs(int j) const {
    for (int i = 0; i < level_count; ++i)
      if (levels[static_cast<std::size_t>(i)] == kAutoLevel || levels[static_cast<std::size_t>(i)] == j) return true;
    return false;
  }
  /// Device bytes of what the frame needs of it: the views of every level and the levels it needs.
  std::size_t bytes() const {
    const RenderTree& t = **tree;
    std::size_t n = sizeof(LevelView) * static_cast<std::size_t>(t.level_count());
    for (int j = 0; j < t.level_count(); ++j)
      if (needs(j)) n += t.level(j).stored_bytes();
    return n;
  }
};

struct ResidentTrees::Needs {
  std::array<Need, 2> trees;
  int count = 0;
  bool contains(const RenderTree* key) const {
    for (int i = 0; i < count; ++i)
      if (trees[static_cast<std::size_t>(i)].tree->get() == key) return true;
    return false;
  }
};

ResidentTrees::Hold::Hold(ResidentTrees& trees, const std::shared_ptr<const RenderTree>& tree, int level,
                          const std::shared_ptr<const RenderTree>& second, int second_level, DeviceStream stream,
                          const RenderControl& control)
    : trees_(trees) {
  if (!tree) throw std::invalid_argument("no render tree given");
  Needs needs;
  needs.trees[0] = Need{&tree, {level, 0}, 1};
  needs.count = 1;
  if (second) {
    if (second.get() == tree.get()) needs.trees[0].levels[needs.trees[0].level_count++] = second_level;
    else needs.trees[needs.count++] = Need{&second, {second_level, 0}, 1};
  }
  std::unique_lock<std::mutex> lock(trees.mutex_);
  try {
    trees.acquire(needs, stream, lock, control);
  } catch (...) {
    trees.publish();
    trees.device_.drain(stream);  // a failed upload may have left copies queued on the frame's stream
    throw;
  }
  trees.publish();
  for (int i = 0; i < needs.count; ++i) ++needs.trees[static_cast<std::size_t>(i)].resident->frames_using;
  tree_ = needs.trees[0].resident;
  if (second) second_ = needs.trees[static_cast<std::size_t>(needs.count - 1)].resident;
}

ResidentTrees::Hold::~Hold() {
  {
    std::lock_guard<std::mutex> lock(trees_.mutex_);
    --tree_->frames_using;
    if (second_ && second_ != tree_) --second_->frames_using;
  }
  trees_.released_.notify_all();  // a frame waiting for room may evict them now
}

/// Makes every tree in `needs` resident with the levels it needs, uploading on `stream`, and sets their
/// `resident`. Evicts the least recently used trees no frame is using to stay within the budget. `lock` holds
/// mutex_; make_room may release it while it waits for a frame to end, and then everything looked up before is
/// stale (an entry may have been evicted, a level uploaded by another frame), so the lookup starts over. The
/// frame holds none of its trees meanwhile: its holds count only once all of them are resident.
void ResidentTrees::acquire(Needs& needs, DeviceStream stream, std::unique_lock<std::mutex>& lock,
                            const RenderControl& control) {
  // What the frame needs, against the budget before anything is evicted for it: trees that cannot fit even
  // alone fail at once instead of first evicting every idle tree for the levels that do fit.
  std::size_t needed = 0;
  for (int i = 0; i < needs.count; ++i) needed += needs.trees[static_cast<std::size_t>(i)].bytes();
  if (needed > budget_) over_budget(needed);
  for (;;) {
    if (control.should_stop()) throw FrameCancelled{};
    // Entries of trees that are gone are dropped (no frame uses them: a frame holds its tree). A new tree at a
    // freed tree's address finds the old entry expired, so it is never mistaken for the old one.
    for (auto it = trees_.begin(); it != trees_.end();)
      it = it->second.tree.expired() && it->second.frames_using == 0 ? trees_.erase(it) : std::next(it);
    bool complete = true;
    for (int i = 0; i < needs.count && complete; ++i)
      complete = resident(needs.trees[static_cast<std::size_t>(i)], needs, stream, lock);
    if (complete) return;
  }
}

/// One tree of the frame's made resident with the levels it needs, or false when making room meant waiting.
bool ResidentTrees::resident(Need& need, const Needs& keep, DeviceStream stream, std::unique_lock<std::mutex>& lock) {
  const std::shared_ptr<const RenderTree>& tree_ptr = *need.tree;
  const int count = tree_ptr->level_count();
  DeviceTree& dt = trees_[tree_ptr.get()];
  if (dt.levels.empty()) {
    // Set up in full before the entry counts as resident: a throw (out of memory) leaves an entry without a
    // tree, which the next call's sweep drops. Views of levels not yet uploaded stay zero (the kernel reads
    // only uploaded ones); zeroed on `stream`, which is non-blocking and so not ordered with the default one.
    const std::size_t views_bytes = sizeof(LevelView) * static_cast<std::size_t>(count);
    if (!make_room(keep, views_bytes, lock)) return false;
    TreeBuffer views;
    views.allocate(device_, views_bytes);
    device_.memset_async(views.get(), 0, views.size(), stream, "views");
    device_.synchronize(stream, "views");
    dt.views = std::move(views);
    dt.levels.resize(static_cast<std::size_t>(count));
    dt.tree = tree_ptr;
  }
  dt.last_use = ++use_clock_;
  for (int j = 0; j < count; ++j)
    if (need.needs(j) && !dt.levels[static_cast<std::size_t>(j)].uploaded &&
        !upload_level(*tree_ptr, keep, dt, j, stream, lock))
      return false;
  need.resident = &dt;
  return true;
}

/// Uploads level j, or returns false when making room meant waiting (the caller looks everything up again).
bool ResidentTrees::upload_level(const RenderTree& tree, const Needs& keep, DeviceTree& dt, int j,
                                 DeviceStream stream, std::unique_lock<std::mutex>& lock) {
  const Level& L = tree.level(j);
  DeviceLevel& dl = dt.levels[static_cast<std::size_t>(j)];
  dl.buffer = TreeBuffer{};  // what a failed earlier upload left: not counted twice below
  if (!make_room(keep, L.stored_bytes(), lock)) return false;
  // The level is one host buffer already (Level::storage, packed_level.h): one copy, straight from it. The
  // host side is pageable, so the runtime stages it through its own pinned buffers; an upload happens once per
  // level and device, and a whole-level pinned copy would hold as much host memory as the level itself.
  dl.buffer.allocate(device_, L.stored_bytes());
  publish();
  device_.copy_to_device_async(dl.buffer.get(), L.storage.data(), L.stored_bytes(), stream, "tree upload");
  dl.view = packed_view(tree.view(j), L.layout, static_cast<const float*>(dl.buffer.get()));
  device_.copy_to_device_async(static_cast<LevelView*>(dt.views.get()) + j, &dl.view, sizeof(LevelView), stream,
                               "view upload");
  // Before any frame reads it: frames on other streams see it uploaded only after this returns.
  device_.synchronize(stream, "tree upload");
  dl.uploaded = true;
  return true;
}

/// Frees least recently used trees (never one of `keep`, never one a frame is using) until `bytes` more fit in
/// the budget: true once they do. Where only trees in use stand in the way it waits (for up to 50 ms) for a
/// frame to end and returns false: the lock was released meanwhile, and acquire() starts over (checking for a
/// stop first). Throws when the bytes cannot fit even with every other tree gone.
bool ResidentTrees::make_room(const Needs& keep, std::size_t bytes, std::unique_lock<std::mutex>& lock) {
  for (;;) {
    if (resident_locked() + bytes <= budget_) return true;
    std::size_t needed = bytes;
    for (int i = 0; i < keep.count; ++i) {
      const auto own = trees_.find(keep.trees[static_cast<std::size_t>(i)].tree->get());
      if (own != trees_.end()) needed += own->second.bytes();
    }
    if (needed > budget_) over_budget(needed);
    auto victim = trees_.end();
    for (auto it = trees_.begin(); it != trees_.end(); ++it)
      if (!keep.contains(it->first) && it->second.frames_using == 0 &&
          (victim == trees_.end() || it->second.last_use < victim->second.last_use))
        victim = it;
    if (victim == trees_.end()) {
      // Every other tree is in a frame in flight; those frames need no lock to finish, so one will end.
      publish();
      waits_.fetch_add(1, std::memory_order_relaxed);
      waiting_.fetch_add(1, std::memory_order_relaxed);
      released_.wait_for(lock, std::chrono::milliseconds(50));
      waiting_.fetch_sub(1, std::memory_order_relaxed);
      return false;
    }
    trees_.erase(victim);
    publish();
  }
}

void ResidentTrees::over_budget(std::size_t needed) const {
  throw std::runtime_error("the render tree needs " + std::to_string(needed >> 20) +
                           " MiB of device memory; the budget is " + std::to_string(budget_ >> 20) +
                           " MiB (--gpu-memory-budget)");
}

std::size_t ResidentTrees::resident_locked() const {
  std::size_t n = 0;
  for (const auto& [k, t] : trees_) n += t.bytes();
  return n;
}

}  // namespace iso::cuda
