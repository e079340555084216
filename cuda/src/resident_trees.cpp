// The render trees resident on one CUDA device (resident_trees.h).
#include "resident_trees.h"

#include <chrono>
#include <stdexcept>
#include <string>

#include "iso/packed_level.h"

namespace iso::cuda {

ResidentTrees::Hold::Hold(ResidentTrees& trees, const std::shared_ptr<const RenderTree>& tree, int level,
                          cudaStream_t stream, const RenderControl& control)
    : trees_(trees) {
  std::unique_lock<std::mutex> lock(trees.mutex_);
  try {
    dt_ = &trees.resident(tree, level, stream, lock, control);
  } catch (...) {
    trees.publish();
    cudaStreamSynchronize(stream);  // a failed upload may have left copies queued on the frame's stream
    cudaGetLastError();
    throw;
  }
  trees.publish();
  ++dt_->frames_using;
  views_ = static_cast<const LevelView*>(dt_->views.get());
}

ResidentTrees::Hold::~Hold() {
  {
    std::lock_guard<std::mutex> lock(trees_.mutex_);
    --dt_->frames_using;
  }
  trees_.released_.notify_all();  // a frame waiting for room may evict it now
}

/// The tree's device copy with the levels `level` needs uploaded (auto-LOD: all of them), uploading on
/// `stream`. Evicts the least recently used trees no frame is using to stay within the budget. `lock` holds
/// mutex_; make_room may release it while it waits for a frame to end, and then everything looked up
/// before is stale (this entry may have been evicted, a level uploaded by another frame), so the lookup starts
/// over.
DeviceTree& ResidentTrees::resident(const std::shared_ptr<const RenderTree>& tree_ptr, int level,
                                    cudaStream_t stream, std::unique_lock<std::mutex>& lock,
                                    const RenderControl& control) {
  const RenderTree* key = tree_ptr.get();
  // What the frame needs, against the budget before anything is evicted for it: a tree that cannot fit even
  // alone fails at once instead of first evicting every idle tree for the levels that do fit.
  const int count = tree_ptr->level_count();
  auto needs = [&](int j) { return level == kAutoLevel || j == level; };
  std::size_t needed = sizeof(LevelView) * static_cast<std::size_t>(count);
  for (int j = 0; j < count; ++j)
    if (needs(j)) needed += tree_ptr->level(j).stored_bytes();
  if (needed > budget_) over_budget(needed);
  for (;;) {
    if (control.should_stop()) throw FrameCancelled{};
    // Entries of trees that are gone are dropped (no frame uses them: a frame holds its tree). A new tree at a
    // freed tree's address finds the old entry expired, so it is never mistaken for the old one.
    for (auto it = trees_.begin(); it != trees_.end();)
      it = it->second.tree.expired() && it->second.frames_using == 0 ? trees_.erase(it) : std::next(it);
    DeviceTree& dt = trees_[key];
    if (dt.levels.empty()) {
      // Set up in full before the entry counts as resident: a throw (out of memory) leaves an entry without a
      // tree, which the next call's sweep drops. Views of levels not yet uploaded stay zero (the kernel reads
      // only uploaded ones); zeroed on `stream`, which is non-blocking and so not ordered with the default one.
      DeviceBuffer views;
      views.allocate(sizeof(LevelView) * static_cast<std::size_t>(count));
      check(cudaMemsetAsync(views.get(), 0, views.size(), stream), "views");
      check(cudaStreamSynchronize(stream), "views");
      dt.views = std::move(views);
      dt.levels.resize(static_cast<std::size_t>(count));
      dt.tree = tree_ptr;
    }
    dt.last_use = ++use_clock_;
    bool complete = true;
    for (int j = 0; j < count && complete; ++j)
      if (needs(j) && !dt.levels[static_cast<std::size_t>(j)].uploaded)
        complete = upload_level(*tree_ptr, key, dt, j, stream, lock);
    if (complete) return dt;
  }
}

/// Uploads level j, or returns false when making room meant waiting (the caller looks everything up again).
bool ResidentTrees::upload_level(const RenderTree& tree, const RenderTree* key, DeviceTree& dt, int j,
                                 cudaStream_t stream, std::unique_lock<std::mutex>& lock) {
  const Level& L = tree.level(j);
  DeviceLevel& dl = dt.levels[static_cast<std::size_t>(j)];
  dl.buffer = DeviceBuffer{};  // what a failed earlier upload left: not counted twice below
  if (!make_room(key, L.stored_bytes(), lock)) return false;
  // The level is one host buffer already (Level::storage, packed_level.h): one copy, straight from it. The
  // host side is pageable, so the runtime stages it through its own pinned buffers; an upload happens once per
  // level and device, and a whole-level pinned copy would hold as much host memory as the level itself.
  dl.buffer.allocate(L.stored_bytes());
  publish();
  check(cudaMemcpyAsync(dl.buffer.get(), L.storage.data(), L.stored_bytes(), cudaMemcpyHostToDevice, stream),
        "tree upload");
  dl.view = packed_view(tree.view(j), L.layout, static_cast<const float*>(dl.buffer.get()));
  check(cudaMemcpyAsync(static_cast<LevelView*>(dt.views.get()) + j, &dl.view, sizeof(LevelView),
                        cudaMemcpyHostToDevice, stream),
        "view upload");
  // Before any frame reads it: frames on other streams see it uploaded only after this returns.
  check(cudaStreamSynchronize(stream), "tree upload");
  dl.uploaded = true;
  return true;
}

/// Frees least recently used trees (never `keep`, never one a frame is using) until `bytes` more fit in the
/// budget: true once they do. Where only trees in use stand in the way it waits (for up to 50 ms) for a frame
/// to end and returns false: the lock was released meanwhile, and resident() starts over (checking for a stop
/// first). Throws when the bytes cannot fit even with every other tree gone.
bool ResidentTrees::make_room(const RenderTree* keep, std::size_t bytes, std::unique_lock<std::mutex>& lock) {
  for (;;) {
    if (resident_locked() + bytes <= budget_) return true;
    const auto own = trees_.find(keep);
    const std::size_t needed = (own != trees_.end() ? own->second.bytes() : 0) + bytes;
    if (needed > budget_) over_budget(needed);
    auto victim = trees_.end();
    for (auto it = trees_.begin(); it != trees_.end(); ++it)
      if (it->first != keep && it->second.frames_using == 0 &&
          (victim == trees_.end() || it->second.last_use < victim->second.last_use))
        victim = it;
    if (victim == trees_.end()) {
      // Every other tree is in a frame in flight; those frames need no lock to finish, so one will end.
      publish();
      released_.wait_for(lock, std::chrono::milliseconds(50));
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
