// The GPU's tree residency (cuda/src/resident_trees.h) on a fake device, without CUDA: the budget, LRU eviction,
// holds, waits for room, failed uploads and cancels, with real render trees so that the sizes are real.
// Deterministic: a test that needs frames to be waiting for room waits for ResidentTrees::waiting() to count
// them (counted under the trees' lock just before the wait releases it), never for a time; the deadlines and
// timeouts below only end a test that has already failed (and one test that is about deadlines).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <barrier>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "iso/render_tree.h"
#include "iso/synthetic.h"
#include "resident_trees.h"

namespace iso::cuda {
namespace {

using namespace std::chrono_literals;
using Hold = ResidentTrees::Hold;

/// Device memory in host memory, with what a test needs to see: which allocations are live (addresses are never
/// reused: freed blocks are kept until the device goes, so a pointer names one allocation), the most bytes live
/// at once, operations queued on each stream and not yet synchronised, and failures on demand.
class FakeDevice final : public TreeDevice {
 public:
  ~FakeDevice() override {
    for (auto& [p, b] : blocks_) ::operator delete(p);
  }

  void* allocate(std::size_t bytes) override {
    std::lock_guard<std::mutex> lock(mutex_);
    ++allocations_;
    if (fail_allocation_ > 0 && --fail_allocation_ == 0)
      throw std::runtime_error("fake device: cudaMalloc of " + std::to_string(bytes) +
                               " bytes: cudaErrorMemoryAllocation: out of memory");
    void* p = ::operator new(bytes);
    blocks_[p] = Block{bytes, true};
    live_bytes_ += bytes;
    peak_bytes_ = std::max(peak_bytes_, live_bytes_);
    return p;
  }
  void free(void* p) noexcept override {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = blocks_.find(p);
    if (it == blocks_.end() || !it->second.live) {
      bad_frees_++;
      return;
    }
    it->second.live = false;
    live_bytes_ -= it->second.bytes;
  }
  void memset_async(void* p, int value, std::size_t bytes, DeviceStream stream, const char*) override {
    std::lock_guard<std::mutex> lock(mutex_);
    require_inside(p, bytes);
    std::memset(p, value, bytes);
    ++pending_[stream];
  }
  void copy_to_device_async(void* dst, const void* src, std::size_t bytes, DeviceStream stream,
                            const char* what) override {
    std::lock_guard<std::mutex> lock(mutex_);
    ++copies_;
    if (fail_copy_ > 0 && --fail_copy_ == 0) {
      ++pending_[stream];  // as if an earlier copy were still queued when this one failed
      throw std::runtime_error(std::string("fake device: ") + what + ": cudaErrorLaunchFailure: copy failed");
    }
    require_inside(dst, bytes);
    std::memcpy(dst, src, bytes);
    ++pending_[stream];
  }
  void synchronize(DeviceStream stream, const char*) override {
    std::lock_guard<std::mutex> lock(mutex_);
    pending_[stream] = 0;
  }
  void drain(DeviceStream stream) noexcept override {
    std::lock_guard<std::mutex> lock(mutex_);
    pending_[stream] = 0;
    ++drains_;
  }

  /// The `n`th allocation (copy) from now fails.
  void fail_allocation(int n) { std::lock_guard<std::mutex> lock(mutex_); fail_allocation_ = n; }
  void fail_copy(int n) { std::lock_guard<std::mutex> lock(mutex_); fail_copy_ = n; }

  bool live(const void* p) const {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = blocks_.find(const_cast<void*>(p));
    return it != blocks_.end() && it->second.live;
  }
  /// Whether [p, p + bytes) lies inside one live allocation.
  bool inside(const void* p, std::size_t bytes) const {
    std::lock_guard<std::mutex> lock(mutex_);
    return inside_locked(p, bytes);
  }
  std::size_t live_bytes() const { std::lock_guard<std::mutex> lock(mutex_); return live_bytes_; }
  std::size_t peak_bytes() const { std::lock_guard<std::mutex> lock(mutex_); return peak_bytes_; }
  int allocations() const { std::lock_guard<std::mutex> lock(mutex_); return allocations_; }
  int copies() const { std::lock_guard<std::mutex> lock(mutex_); return copies_; }
  int drains() const { std::lock_guard<std::mutex> lock(mutex_); return drains_; }
  int bad_frees() const { std::lock_guard<std::mutex> lock(mutex_); return bad_frees_; }
  int pending(DeviceStream s) const {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = pending_.find(s);
    return it == pending_.end() ? 0 : it->second;
  }
  int pending_total() const {
    std::lock_guard<std::mutex> lock(mutex_);
    int n = 0;
    for (const auto& [s, k] : pending_) n += k;
    return n;
  }

 private:
  struct Block {
    std::size_t bytes = 0;
    bool live = false;
  };
  bool inside_locked(const void* p, std::size_t bytes) const {
    const auto* c = static_cast<const char*>(p);
    auto it = blocks_.upper_bound(const_cast<void*>(p));
    if (it == blocks_.begin()) return false;
    --it;
    const auto* base = static_cast<const char*>(it->first);
    return it->second.live && c >= base && c + bytes <= base + it->second.bytes;
  }
  void require_inside(const void* p, std::size_t bytes) const {
    if (!inside_locked(p, bytes)) throw std::logic_error("fake device: access outside a live allocation");
  }

  mutable std::mutex mutex_;
  std::map<void*, Block> blocks_;
  std::map<DeviceStream, int> pending_;
  std::size_t live_bytes_ = 0, peak_bytes_ = 0;
  int allocations_ = 0, copies_ = 0, drains_ = 0, bad_frees_ = 0;
  int fail_allocation_ = 0, fail_copy_ = 0;
};

/// A stream handle the fake device tells apart from the others (never dereferenced).
DeviceStream stream(int i) { return reinterpret_cast<DeviceStream>(static_cast<std::uintptr_t>(0x1000 + 0x10 * i)); }

std::shared_ptr<const RenderTree> sphere(int n) { return RenderTree::build(make_sphere(n), BuildOptions{}); }

/// Device bytes of `tree` held at `level` (kAutoLevel: all levels): the views array and the levels' buffers.
std::size_t device_bytes(const RenderTree& tree, int level) {
  std::size_t n = sizeof(LevelView) * static_cast<std::size_t>(tree.level_count());
  for (int j = 0; j < tree.level_count(); ++j)
    if (level == kAutoLevel || level == j) n += tree.level(j).stored_bytes();
  return n;
}

RenderControl with_cancel(const std::atomic<bool>& stop) {
  RenderControl c;
  c.cancel = &stop;
  return c;
}
RenderControl with_deadline(std::chrono::milliseconds in) {
  RenderControl c;
  c.deadline = std::chrono::steady_clock::now() + in;
  return c;
}

/// A frame on its own thread: takes a hold, says how that went, and keeps it until release() (or the end).
class FrameThread {
 public:
  explicit FrameThread(std::function<std::unique_ptr<Hold>()> take) {
    auto released = release_.get_future();
    thread_ = std::thread([this, take = std::move(take), released = std::move(released)] {
      std::unique_ptr<Hold> hold;
      std::string outcome = "held";
      try {
        hold = take();
      } catch (const FrameCancelled&) {
        outcome = "cancelled";
      } catch (const std::exception& e) {
        outcome = std::string("error: ") + e.what();
      }
      taken_.set_value(outcome);
      released.wait();
    });
    outcome_ = taken_.get_future();
  }
  ~FrameThread() {
    release();
    thread_.join();
  }
  FrameThread(const FrameThread&) = delete;
  FrameThread& operator=(const FrameThread&) = delete;

  /// How the hold went: "held", "cancelled" or "error: …"; "still waiting" after `timeout` (a failed test).
  std::string outcome(std::chrono::milliseconds timeout = 10s) {
    if (!result_) {
      if (outcome_.wait_for(timeout) != std::future_status::ready) return "still waiting";
      result_ = outcome_.get();
    }
    return *result_;
  }
  void release() {
    if (!released_) release_.set_value();
    released_ = true;
  }

 private:
  std::promise<std::string> taken_;
  std::future<std::string> outcome_;
  std::optional<std::string> result_;
  std::promise<void> release_;
  bool released_ = false;
  std::thread thread_;
};

class ResidentTreesTest : public ::testing::Test {
 protected:
  /// Waits until `n` frames wait for room at once. Nothing a waiting frame waits for changes unless the test
  /// changes it, so from then on they wait (in turns of 50 ms, each looking again) until it does.
  void wait_until_waiting(const ResidentTrees& trees, int n) {
    const auto give_up = std::chrono::steady_clock::now() + 10s;
    while (trees.waiting() < n && std::chrono::steady_clock::now() < give_up) std::this_thread::yield();
    ASSERT_GE(trees.waiting(), n) << "fewer frames than expected wait for room";
  }
  /// What every test checks at its end: the published bytes are the device's, nothing freed twice, the budget
  /// never exceeded, every queued operation synchronised.
  void expect_consistent(const ResidentTrees& trees) {
    EXPECT_EQ(trees.bytes(), device_.live_bytes());
    EXPECT_EQ(device_.bad_frees(), 0);
    EXPECT_LE(device_.peak_bytes(), trees.budget());
    EXPECT_EQ(device_.pending_total(), 0);
  }

  FakeDevice device_;  // outlives the trees in each test
};

// --- One frame: the upload and what it hands out ---

TEST_F(ResidentTreesTest, UploadsTheLevelsAndTheirViews) {
  const auto tree = sphere(32);
  ASSERT_GE(tree->level_count(), 2);
  ResidentTrees trees(device_bytes(*tree, kAutoLevel), device_);
  {
    Hold hold(trees, tree, kAutoLevel, stream(0), {});
    EXPECT_EQ(device_.pending(stream(0)), 0) << "the upload must be synchronised before the hold returns";
    EXPECT_EQ(trees.bytes(), device_bytes(*tree, kAutoLevel));
    EXPECT_EQ(hold.second_views(), nullptr);
    for (int j = 0; j < tree->level_count(); ++j) {
      const Level& L = tree->level(j);
      const LevelView& v = hold.level_view(j);
      // The level's bytes, at the device address its view points into; its view in the device array.
      ASSERT_TRUE(device_.inside(v.coef, L.coef_bytes())) << "level " << j;
      const auto* base = reinterpret_cast<const char*>(v.coef) - (reinterpret_cast<const char*>(L.coef.data()) -
                                                                  reinterpret_cast<const char*>(L.storage.data()));
      ASSERT_TRUE(device_.inside(base, L.stored_bytes()));
      EXPECT_EQ(std::memcmp(base, L.storage.data(), L.stored_bytes()), 0);
      EXPECT_EQ(std::memcmp(hold.views() + j, &v, sizeof(LevelView)), 0);
    }
  }
  // A second frame finds it resident: no allocation, no copy.
  const int allocations = device_.allocations(), copies = device_.copies();
  { Hold again(trees, tree, 0, stream(1), {}); }
  EXPECT_EQ(device_.allocations(), allocations);
  EXPECT_EQ(device_.copies(), copies);
  expect_consistent(trees);
}

// --- Failed uploads: a clear error, nothing counted twice, the next frame succeeds ---

TEST_F(ResidentTreesTest, FailedAllocationThrowsAndTheNextFrameSucceeds) {
  const auto tree = sphere(32), other = sphere(32);
  ASSERT_GE(tree->level_count(), 2);
  // The budget fits the tree exactly: a stale or doubly counted buffer would not fit beside it.
  ResidentTrees trees(device_bytes(*tree, kAutoLevel), device_);
  // Allocations: the views, then level 0, level 1, … Each of them fails once, in turn.
  for (int failing = 1; failing <= 1 + tree->level_count(); ++failing) {
    SCOPED_TRACE("allocation " + std::to_string(failing) + " fails");
    device_.fail_allocation(failing);
    const int drains = device_.drains();
    try {
      Hold hold(trees, tree, kAutoLevel, stream(0), {});
      ADD_FAILURE() << "no error";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("cudaMalloc of"), std::string::npos) << e.what();
    }
    EXPECT_EQ(device_.drains(), drains + 1) << "the failed frame's stream must be drained";
    EXPECT_EQ(trees.bytes(), device_.live_bytes()) << "what the failed upload left, as published";
    // The next frame uploads the rest and holds the tree: its bytes once.
    {
      Hold hold(trees, tree, kAutoLevel, stream(0), {});
      EXPECT_EQ(trees.bytes(), device_bytes(*tree, kAutoLevel));
      EXPECT_EQ(device_.live_bytes(), device_bytes(*tree, kAutoLevel));
    }
    expect_consistent(trees);
    // Start over from nothing for the next case: another tree takes the whole budget.
    { Hold hold(trees, other, kAutoLevel, stream(1), {}); }
  }
  expect_consistent(trees);
}

TEST_F(ResidentTreesTest, FailedCopyThrowsAndIsNotCountedTwice) {
  const auto tree = sphere(32);
  ResidentTrees trees(device_bytes(*tree, kAutoLevel), device_);
  device_.fail_copy(1);  // level 0's data: its buffer is allocated, the copy fails
  EXPECT_THROW(Hold(trees, tree, kAutoLevel, stream(0), {}), std::runtime_error);
  EXPECT_EQ(device_.pending(stream(0)), 0) << "the failed frame's stream must be drained";
  EXPECT_EQ(trees.bytes(), device_.live_bytes());
  // The retry replaces the half-uploaded level's buffer; counted beside it, the tree would not fit its budget.
  {
    Hold hold(trees, tree, kAutoLevel, stream(0), {});
    EXPECT_EQ(trees.bytes(), device_bytes(*tree, kAutoLevel));
    const Level& L = tree->level(0);
    EXPECT_EQ(std::memcmp(hold.level_view(0).coef, L.coef.data(), L.coef_bytes()), 0);
  }
  expect_consistent(trees);
}

// --- The budget ---

TEST_F(ResidentTreesTest, TreeOverTheBudgetFailsAtOnceWithoutEvicting) {
  const auto small = sphere(16), big = sphere(32);
  ASSERT_GE(big->level_count(), 2);
  // The budget fits the big tree's views and level 0, not all its levels; the small tree fits beside nothing.
  const std::size_t budget = device_bytes(*big, 0);
  ASSERT_LE(device_bytes(*small, kAutoLevel), budget);
  ResidentTrees trees(budget, device_);
  const LevelView* small_views = nullptr;
  {
    Hold hold(trees, small, kAutoLevel, stream(0), {});
    small_views = hold.views();
  }
  const int allocations = device_.allocations();
  try {
    Hold hold(trees, big, kAutoLevel, stream(1), {});
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--gpu-memory-budget"), std::string::npos) << e.what();
  }
  EXPECT_EQ(device_.allocations(), allocations) << "nothing allocated for a tree that cannot fit";
  EXPECT_TRUE(device_.live(small_views)) << "the idle tree was evicted for a tree that cannot fit";
  EXPECT_EQ(trees.bytes(), device_bytes(*small, kAutoLevel));
  // Its level 0 alone fits.
  { Hold hold(trees, big, 0, stream(1), {}); }
  EXPECT_FALSE(device_.live(small_views));
  expect_consistent(trees);
}

// --- LRU eviction ---

TEST_F(ResidentTreesTest, EvictsTheLeastRecentlyUsedIdleTree) {
  const auto a = sphere(16), b = sphere(16), c = sphere(16);
  const std::size_t one = device_bytes(*a, 0);
  ResidentTrees trees(2 * one, device_);  // room for two
  auto views_of = [&](const std::shared_ptr<const RenderTree>& t) {
    Hold hold(trees, t, 0, stream(0), {});
    return hold.views();
  };
  const LevelView* va = views_of(a);
  const LevelView* vb = views_of(b);
  views_of(a);  // a is now the more recently used
  const LevelView* vc = views_of(c);
  EXPECT_TRUE(device_.live(va)) << "the more recently used tree was evicted";
  EXPECT_FALSE(device_.live(vb)) << "the least recently used tree was kept";
  EXPECT_TRUE(device_.live(vc));
  EXPECT_EQ(trees.bytes(), 2 * one);
  expect_consistent(trees);
}

TEST_F(ResidentTreesTest, NeverEvictsATreeInUse) {
  const auto a = sphere(16), b = sphere(16), c = sphere(16);
  const std::size_t one = device_bytes(*a, 0);
  ResidentTrees trees(2 * one, device_);
  Hold in_use(trees, a, 0, stream(0), {});  // the least recently used, but a frame is on it
  const LevelView* vb = nullptr;
  {
    Hold hold(trees, b, 0, stream(1), {});
    vb = hold.views();
  }
  {
    Hold hold(trees, c, 0, stream(1), {});
    EXPECT_TRUE(device_.live(in_use.views())) << "a tree in use was evicted";
    EXPECT_FALSE(device_.live(vb));
  }
  expect_consistent(trees);
}

// --- Frames sharing trees ---

TEST_F(ResidentTreesTest, ConcurrentFramesShareOneUpload) {
  const auto tree = sphere(32), other = sphere(32);
  const std::size_t one = device_bytes(*tree, kAutoLevel);
  ResidentTrees trees(one, device_);  // room for one of them
  constexpr int kFrames = 8;
  std::barrier all_holding(kFrames);
  std::vector<const LevelView*> views(kFrames);
  std::vector<std::string> outcomes(kFrames);
  {
    std::vector<std::thread> frames;
    for (int i = 0; i < kFrames; ++i)
      frames.emplace_back([&, i] {
        try {
          Hold hold(trees, tree, kAutoLevel, stream(i), {});
          views[static_cast<std::size_t>(i)] = hold.views();
          outcomes[static_cast<std::size_t>(i)] = "held";
          all_holding.arrive_and_wait();  // every frame holds the tree at once
        } catch (const std::exception& e) {
          outcomes[static_cast<std::size_t>(i)] = e.what();
          all_holding.arrive_and_drop();
        }
      });
    for (auto& t : frames) t.join();
  }
  for (int i = 0; i < kFrames; ++i) {
    EXPECT_EQ(outcomes[static_cast<std::size_t>(i)], "held");
    EXPECT_EQ(views[static_cast<std::size_t>(i)], views[0]);
  }
  // One upload: the views, then one allocation and two copies (data, view) per level.
  EXPECT_EQ(device_.allocations(), 1 + tree->level_count());
  EXPECT_EQ(device_.copies(), 2 * tree->level_count());
  EXPECT_EQ(trees.bytes(), one);
  // Every frame has ended: another tree takes its room without waiting for any.
  const std::size_t waits = trees.waits();
  { Hold next(trees, other, kAutoLevel, stream(0), with_deadline(5s)); }
  EXPECT_EQ(trees.waits(), waits);
  EXPECT_FALSE(device_.live(views[0]));
  expect_consistent(trees);
}

// --- Waiting for room ---

TEST_F(ResidentTreesTest, WaitingFrameProceedsWhenAHoldEnds) {
  const auto a = sphere(16), b = sphere(16), c = sphere(16);
  const std::size_t one = device_bytes(*a, 0);
  ResidentTrees trees(2 * one, device_);
  auto hold_a = std::make_unique<Hold>(trees, a, 0, stream(0), RenderControl{});
  const LevelView* va = hold_a->views();
  Hold hold_b(trees, b, 0, stream(1), {});
  FrameThread frame([&] { return std::make_unique<Hold>(trees, c, 0, stream(2), with_deadline(10s)); });
  wait_until_waiting(trees, 1);  // both trees are in use: the frame waits
  EXPECT_EQ(trees.bytes(), 2 * one);
  hold_a.reset();  // a's frame ends
  EXPECT_EQ(frame.outcome(), "held");
  EXPECT_FALSE(device_.live(va));
  EXPECT_TRUE(device_.live(hold_b.views()));
  frame.release();
  expect_consistent(trees);
}

TEST_F(ResidentTreesTest, CancelEndsTheWaitForRoom) {
  const auto a = sphere(16), b = sphere(16);
  ResidentTrees trees(device_bytes(*a, 0), device_);  // room for one
  auto hold_a = std::make_unique<Hold>(trees, a, 0, stream(0), RenderControl{});
  const LevelView* va = hold_a->views();
  std::atomic<bool> stop{false};
  FrameThread frame([&] { return std::make_unique<Hold>(trees, b, 0, stream(1), with_cancel(stop)); });
  wait_until_waiting(trees, 1);
  stop = true;
  // A frame that missed the cancel would wait on: then the end of a's frame below lets it finish (and fail).
  EXPECT_EQ(frame.outcome(5s), "cancelled");
  EXPECT_TRUE(device_.live(va));
  hold_a.reset();
  EXPECT_EQ(frame.outcome(), "cancelled");
  EXPECT_EQ(device_.pending(stream(1)), 0);
  expect_consistent(trees);
}

// --- A second dataset: two trees in one hold ---

TEST_F(ResidentTreesTest, SecondDatasetIsHeldWithTheFramesTree) {
  const auto tree = sphere(16), second = sphere(16), third = sphere(16);
  const std::size_t one = device_bytes(*tree, 0);
  ResidentTrees trees(2 * one, device_);
  {
    Hold hold(trees, tree, 0, second, 0, stream(0), {});
    const LevelView* second_view = hold.second_level_view(0);
    ASSERT_NE(second_view, nullptr);
    EXPECT_NE(hold.second_views(), hold.views());
    EXPECT_TRUE(second_view && device_.inside(second_view->coef, second->level(0).coef_bytes()));
    EXPECT_EQ(trees.bytes(), 2 * one);
    // Neither is evicted while the frame runs: a third tree waits, and a cancel ends its wait.
    std::atomic<bool> stop{false};
    FrameThread frame([&] { return std::make_unique<Hold>(trees, third, 0, stream(1), with_cancel(stop)); });
    wait_until_waiting(trees, 1);
    stop = true;
    EXPECT_EQ(frame.outcome(), "cancelled");
    EXPECT_TRUE(device_.live(hold.views()));
    EXPECT_TRUE(device_.live(hold.second_views()));
  }
  // Both released: the third takes their room without waiting.
  const std::size_t waits = trees.waits();
  { Hold hold(trees, third, kAutoLevel, stream(1), with_deadline(5s)); }
  EXPECT_EQ(trees.waits(), waits);
  expect_consistent(trees);
}

TEST_F(ResidentTreesTest, SecondDatasetMayBeTheFramesOwnTree) {
  const auto tree = sphere(32), other = sphere(32);
  ResidentTrees trees(device_bytes(*tree, kAutoLevel), device_);  // room for one
  {
    Hold hold(trees, tree, 1, tree, 0, stream(0), {});  // the frame at level 1, coloured by its own level 0
    EXPECT_EQ(hold.second_views(), hold.views());
    const LevelView* second_view = hold.second_level_view(0);
    EXPECT_TRUE(second_view && device_.inside(second_view->coef, tree->level(0).coef_bytes()));
    EXPECT_TRUE(device_.inside(hold.level_view(1).coef, tree->level(1).coef_bytes()));
    EXPECT_EQ(trees.bytes(), device_bytes(*tree, 0) + tree->level(1).stored_bytes());
  }
  // Released once, as taken once: another tree may evict it now.
  const std::size_t waits = trees.waits();
  const auto outcome = [&] {
    try {
      Hold hold(trees, other, kAutoLevel, stream(1), with_deadline(2s));
      return std::string("held");
    } catch (const FrameCancelled&) {
      return std::string("cancelled");
    }
  }();
  EXPECT_EQ(outcome, "held");
  EXPECT_EQ(trees.waits(), waits);
  expect_consistent(trees);
}

// A frame waits for room holding none of its trees: the one it already made resident can be evicted by another
// frame meanwhile, and so that frame does not wait on it.
TEST_F(ResidentTreesTest, FrameWaitingForItsSecondTreeHoldsNeither) {
  const auto x = sphere(16), z = sphere(16), y = sphere(16), w = sphere(16), q = sphere(16);
  const std::size_t one = device_bytes(*x, 0);
  ResidentTrees trees(3 * one, device_);
  auto first = std::make_unique<Hold>(trees, x, 0, z, 0, stream(0), RenderControl{});  // 2 of 3
  FrameThread second([&] { return std::make_unique<Hold>(trees, y, 0, w, 0, stream(1), with_deadline(10s)); });
  wait_until_waiting(trees, 1);  // y is resident (3 of 3), w waits for the first frame
  // Another frame evicts y, which the waiting frame does not hold, instead of waiting too.
  std::string outcome = "held";
  try {
    Hold hold(trees, q, 0, stream(2), with_deadline(2s));
  } catch (const FrameCancelled&) {
    outcome = "cancelled";
  }
  EXPECT_EQ(outcome, "held") << "the waiting frame holds the tree it made resident";
  first.reset();
  EXPECT_EQ(second.outcome(), "held");
  second.release();
  expect_consistent(trees);
}

// The mutual wait of issue 22: frames that each make their own tree resident and then wait for room for a
// second dataset's, behind a third frame. Were a frame's first tree held while it waits, each would hold the tree
// the other needs evicted once the third frame ends, and both would wait until their deadlines.
TEST_F(ResidentTreesTest, FramesWaitingForTheirSecondTreesDoNotWaitOnEachOther) {
  const auto c = sphere(16), x = sphere(16), y = sphere(16), z = sphere(18), w = sphere(18);
  const std::size_t one = device_bytes(*x, 0), second = device_bytes(*z, 0);
  const std::size_t budget = 3 * one;
  ASSERT_GT(second, one);            // z does not fit beside c and x; y does
  ASSERT_LE(one + second, budget);   // each frame's two trees fit
  ASSERT_GT(2 * one + second, budget);  // x, y and z do not (nor x, y and w)
  ResidentTrees trees(budget, device_);
  auto third = std::make_unique<Hold>(trees, c, 0, stream(0), RenderControl{});
  FrameThread a([&] { return std::make_unique<Hold>(trees, x, 0, z, 0, stream(1), with_deadline(2s)); });
  wait_until_waiting(trees, 1);  // x resident, z waits for the third frame
  FrameThread b([&] { return std::make_unique<Hold>(trees, y, 0, w, 0, stream(2), with_deadline(2s)); });
  wait_until_waiting(trees, 2);  // y resident (x evicted, or beside it were x held), w waits too
  // Each frame ends as soon as it holds its trees: whichever gets them first, the other follows.
  a.release();
  b.release();
  third.reset();
  EXPECT_EQ(a.outcome(), "held");
  EXPECT_EQ(b.outcome(), "held");
  expect_consistent(trees);
}

// What one hold per tree would do, and why the backend takes both in one: each frame holds its first tree while
// it waits for room for the second, which only the other frame's end would make. Neither ends; both wait until
// their deadline. (Kept as the known limit of nested holds: the wait ends only with a frame's deadline.)
TEST_F(ResidentTreesTest, NestedHoldsWaitOnEachOtherUntilTheDeadline) {
  const auto x = sphere(16), z = sphere(16), y = sphere(16), w = sphere(16);
  const std::size_t one = device_bytes(*x, 0);
  ResidentTrees trees(5 * one / 2, device_);
  std::barrier both_hold_one(2);
  std::vector<std::string> outcomes(2);
  // One deadline for both: with two, the frame whose deadline came first would end, and the other get its room.
  const RenderControl until = with_deadline(300ms);
  auto frame = [&](int f, const std::shared_ptr<const RenderTree>& tree, const std::shared_ptr<const RenderTree>& s) {
    Hold first(trees, tree, 0, stream(f), {});
    both_hold_one.arrive_and_wait();
    try {
      Hold second(trees, s, 0, stream(f), until);
      outcomes[static_cast<std::size_t>(f)] = "held";
    } catch (const FrameCancelled&) {
      outcomes[static_cast<std::size_t>(f)] = "cancelled";
    } catch (const std::exception& e) {
      outcomes[static_cast<std::size_t>(f)] = e.what();
    }
  };
  std::thread f0(frame, 0, x, z), f1(frame, 1, y, w);
  f0.join();
  f1.join();
  EXPECT_EQ(outcomes[0], "cancelled");
  EXPECT_EQ(outcomes[1], "cancelled");
  expect_consistent(trees);
}

}  // namespace
}  // namespace iso::cuda
