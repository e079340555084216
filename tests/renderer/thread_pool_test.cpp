// The thread pool and its model, "one frame at a time over the whole pool": every call covers its range exactly
// once, callers from several threads are served one after another (each still over every thread), a nested call
// runs serially, an exception reaches the caller and leaves the pool usable. Then the CPU backend shared by two
// threads: the same frames as a single-threaded render.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include "iso/cpu_renderer.h"
#include "iso/synthetic.h"
#include "iso/thread_pool.h"
#include "support/test_support.h"

namespace iso {
namespace {

using Clock = std::chrono::steady_clock;

// A hung pool would otherwise hang the test until ctest's 300 s timeout, and its destructor would hang again
// on the way out: give the work a deadline and abort with a message if it misses it.
template <class F>
void within_seconds(int seconds, F&& work) {
  auto done = std::make_shared<std::promise<void>>();
  std::future<void> finished = done->get_future();
  std::thread([done, &work] {
    try {
      work();
      done->set_value();
    } catch (...) {
      done->set_exception(std::current_exception());
    }
  }).detach();
  if (finished.wait_for(std::chrono::seconds(seconds)) != std::future_status::ready) {
    std::fprintf(stderr, "thread pool work did not finish within %d s (deadlock?)\n", seconds);
    std::abort();
  }
  finished.get();
}

// What one parallel_for saw: how often each index ran, on which threads, and when its first call started and
// its last call ended.
struct JobRecord {
  explicit JobRecord(std::size_t n) : calls(n) {
    for (auto& c : calls) c.store(0);
  }
  std::vector<std::atomic<int>> calls;
  std::mutex mutex;
  std::set<std::thread::id> threads;
  Clock::time_point first = Clock::time_point::max(), last = Clock::time_point::min();

  void record(std::size_t i, Clock::time_point start) {
    calls[i].fetch_add(1);
    const auto end = Clock::now();
    std::lock_guard<std::mutex> lock(mutex);
    threads.insert(std::this_thread::get_id());
    first = std::min(first, start);
    last = std::max(last, end);
  }
  bool every_index_once() const {
    return std::all_of(calls.begin(), calls.end(), [](const std::atomic<int>& c) { return c.load() == 1; });
  }
};

// Work slow enough (1 ms per index) that every pool thread gets some of it.
void slow_job(ThreadPool& pool, JobRecord& rec, std::vector<double>& out) {
  pool.parallel_for(0, out.size(), 1, [&](std::size_t i) {
    const auto start = Clock::now();
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    out[i] = 0.5 * static_cast<double>(i * i);
    rec.record(i, start);
  });
}

TEST(ThreadPool, EveryIndexOnceForAnyRangeAndGrain) {
  ThreadPool pool(4);
  EXPECT_EQ(pool.size(), 4u);
  for (std::size_t grain : {1u, 3u, 64u, 1000u})
    for (auto [begin, end] : {std::pair<std::size_t, std::size_t>{0, 1000}, {17, 530}, {5, 6}}) {
      std::vector<std::atomic<int>> calls(end);
      for (auto& c : calls) c.store(0);
      pool.parallel_for(begin, end, grain, [&](std::size_t i) { calls[i].fetch_add(1); });
      for (std::size_t i = 0; i < end; ++i)
        ASSERT_EQ(calls[i].load(), i >= begin ? 1 : 0) << "index " << i << " of [" << begin << ", " << end << ") grain " << grain;
    }
  int calls = 0;
  pool.parallel_for(10, 10, 1, [&](std::size_t) { ++calls; });
  pool.parallel_for(10, 3, 1, [&](std::size_t) { ++calls; });
  EXPECT_EQ(calls, 0) << "an empty range calls nothing";
}

TEST(ThreadPool, ASingleCallUsesSeveralThreads) {
  ThreadPool pool(4);
  JobRecord rec(64);
  std::vector<double> out(64);
  within_seconds(30, [&] { slow_job(pool, rec, out); });
  EXPECT_TRUE(rec.every_index_once());
  EXPECT_GT(rec.threads.size(), 1u);
}

// Two callers at once: both complete with every index exactly once and right values, each job still spread
// over more than one thread, and the jobs one after the other (the model: never interleaved).
TEST(ThreadPool, TwoCallersAreServedOneAfterTheOtherEachOverThePool) {
  ThreadPool pool(4);
  for (int round = 0; round < 3; ++round) {
    JobRecord rec_a(48), rec_b(48);
    std::vector<double> out_a(48, -1), out_b(48, -1);
    within_seconds(60, [&] {
      std::thread a([&] { slow_job(pool, rec_a, out_a); });
      std::thread b([&] { slow_job(pool, rec_b, out_b); });
      a.join();
      b.join();
    });
    for (std::size_t i = 0; i < 48; ++i) {
      ASSERT_EQ(out_a[i], 0.5 * static_cast<double>(i * i)) << "round " << round << " index " << i;
      ASSERT_EQ(out_b[i], 0.5 * static_cast<double>(i * i)) << "round " << round << " index " << i;
    }
    EXPECT_TRUE(rec_a.every_index_once()) << "round " << round;
    EXPECT_TRUE(rec_b.every_index_once()) << "round " << round;
    EXPECT_GT(rec_a.threads.size(), 1u) << "round " << round;
    EXPECT_GT(rec_b.threads.size(), 1u) << "round " << round;
    const bool a_first = rec_a.last <= rec_b.first, b_first = rec_b.last <= rec_a.first;
    EXPECT_TRUE(a_first || b_first) << "round " << round << ": the two jobs ran interleaved";
  }
}

// A parallel_for from inside a task runs on that task's thread, start to end, and returns (the workers it would
// wait for are busy with the outer loop).
TEST(ThreadPool, NestedCallRunsSeriallyOnTheTaskThread) {
  ThreadPool pool(4);
  std::atomic<int> inner_calls{0}, wrong_thread{0};
  std::vector<std::atomic<int>> outer_calls(16);
  for (auto& c : outer_calls) c.store(0);
  within_seconds(30, [&] {
    pool.parallel_for(0, 16, 1, [&](std::size_t i) {
      outer_calls[i].fetch_add(1);
      const auto me = std::this_thread::get_id();
      pool.parallel_for(0, 50, 1, [&](std::size_t) {
        inner_calls.fetch_add(1);
        if (std::this_thread::get_id() != me) wrong_thread.fetch_add(1);
        std::this_thread::sleep_for(std::chrono::microseconds(50));
      });
    });
  });
  EXPECT_EQ(inner_calls.load(), 16 * 50);
  EXPECT_EQ(wrong_thread.load(), 0);
  for (auto& c : outer_calls) EXPECT_EQ(c.load(), 1);
}

TEST(ThreadPool, AnExceptionReachesTheCallerAndThePoolStaysUsable) {
  ThreadPool pool(4);
  // Thrown on the caller's thread or a worker's, whichever runs index 37.
  try {
    within_seconds(30, [&] {
      pool.parallel_for(0, 1000, 1, [](std::size_t i) {
        if (i == 37) throw std::runtime_error("index 37 failed");
      });
    });
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "index 37 failed");
  }
  // Thrown only on worker threads: it still reaches the caller.
  EXPECT_THROW(within_seconds(30,
                              [&] {
                                const auto submitter = std::this_thread::get_id();
                                pool.parallel_for(0, 64, 1, [&](std::size_t) {
                                  std::this_thread::sleep_for(std::chrono::milliseconds(1));
                                  if (std::this_thread::get_id() != submitter) throw std::logic_error("worker failed");
                                });
                              }),
               std::logic_error);
  // Afterwards a job covers its range exactly once, over several threads, and nothing is rethrown again.
  JobRecord rec(64);
  std::vector<double> out(64);
  within_seconds(30, [&] { slow_job(pool, rec, out); });
  EXPECT_TRUE(rec.every_index_once());
  EXPECT_GT(rec.threads.size(), 1u);
}

TEST(ThreadPool, OneThreadRunsOnTheCaller) {
  ThreadPool pool(1);
  EXPECT_EQ(pool.size(), 1u);
  std::set<std::thread::id> seen;
  pool.parallel_for(0, 100, 1, [&](std::size_t) { seen.insert(std::this_thread::get_id()); });
  EXPECT_EQ(seen, std::set<std::thread::id>{std::this_thread::get_id()});
}

// ------------------------------------------------------------------------------------ the backend, shared

FrameRequest torus_request(int level) {
  FrameRequest req;
  req.isos = {IsoSurface{6.0}};
  req.camera.eye = {60, -45, 40};
  req.camera.target = {23.5, 23.5, 23.5};
  req.camera.up = {0, 0, 1};
  req.camera.width = 80;
  req.camera.height = 60;
  req.level = level;
  req.want_normals = true;
  return req;
}

void expect_same_frame(const Frame& got, const Frame& want, const std::string& what) {
  EXPECT_EQ(got.width, want.width) << what;
  EXPECT_EQ(got.height, want.height) << what;
  EXPECT_TRUE(got.rgb == want.rgb) << what << ": rgb differs";
  EXPECT_TRUE(got.depth == want.depth) << what << ": depth differs";
  EXPECT_TRUE(got.normals == want.normals) << what << ": normals differ";
}

// One CpuRenderer (one pool, one set of frame scratch) used by two threads at once, each thread rendering the
// same request, then each a different one: every frame and its stats equal those of a render alone.
TEST(ThreadPool, SkipRemainingHandsOutNoFurtherIndicesOnEitherPath) {
  for (unsigned threads : {1u, 2u, 4u}) {
    ThreadPool pool(threads);
    std::atomic<int> calls{0};
    pool.parallel_for(0, 100000, 1, [&](std::size_t i) {
      ++calls;
      if (i == 10) ThreadPool::skip_remaining();
    });
    // Index 10 is handed out after about 10 others; each thread may have taken one more meanwhile.
    EXPECT_LE(calls.load(), 11 + 2 * static_cast<int>(threads)) << threads << " threads";
    EXPECT_GE(calls.load(), 11);
    // The next call is whole again.
    calls = 0;
    pool.parallel_for(0, 1000, 1, [&](std::size_t) { ++calls; });
    EXPECT_EQ(calls.load(), 1000) << threads << " threads";
  }
}

TEST(CpuRendererThreads, TwoThreadsOnOneRendererGiveTheSingleThreadedFrames) {
  auto tree = test::build_tree(make_torus(48), 3, 2);
  ThreadPool pool(4);
  CpuRenderer shared(tree, &pool);
  const FrameRequest fine = torus_request(0);
  FrameRequest coarse = torus_request(kAutoLevel);
  coarse.lod_bias = 6;  // coarse enough that tiles leave level 0
  Frame want_fine, want_coarse;
  const FrameStats stats_fine = shared.render(fine, want_fine);
  const FrameStats stats_coarse = shared.render(coarse, want_coarse);
  ASSERT_GT(stats_fine.hit_pixels, 500u);
  ASSERT_FALSE(want_fine.depth == want_coarse.depth) << "the two requests must differ for the test to mean anything";

  for (bool same : {true, false}) {
    constexpr int kFrames = 6;
    std::vector<Frame> frames_a(kFrames), frames_b(kFrames);
    std::vector<FrameStats> stats_a(kFrames), stats_b(kFrames);
    const FrameRequest& req_b = same ? fine : coarse;
    within_seconds(120, [&] {
      std::thread a([&] {
        for (int i = 0; i < kFrames; ++i) stats_a[i] = shared.render(fine, frames_a[i]);
      });
      std::thread b([&] {
        for (int i = 0; i < kFrames; ++i) stats_b[i] = shared.render(req_b, frames_b[i]);
      });
      a.join();
      b.join();
    });
    const Frame& want_b = same ? want_fine : want_coarse;
    const FrameStats& want_stats_b = same ? stats_fine : stats_coarse;
    for (int i = 0; i < kFrames; ++i) {
      const std::string what = std::string(same ? "same" : "different") + " requests, frame " + std::to_string(i);
      expect_same_frame(frames_a[i], want_fine, what + " thread a");
      expect_same_frame(frames_b[i], want_b, what + " thread b");
      EXPECT_EQ(stats_a[i].hit_pixels, stats_fine.hit_pixels) << what;
      EXPECT_EQ(stats_b[i].hit_pixels, want_stats_b.hit_pixels) << what;
      EXPECT_EQ(stats_a[i].tiles_done, stats_a[i].tiles_total) << what;
      EXPECT_EQ(stats_b[i].level_min, want_stats_b.level_min) << what;
      EXPECT_EQ(stats_b[i].level_max, want_stats_b.level_max) << what;
      EXPECT_FALSE(stats_b[i].cancelled) << what;
    }
  }
}

}  // namespace
}  // namespace iso
