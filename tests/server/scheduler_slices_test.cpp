// The scheduler's time slices, shares and classes (scheduler.h), without sockets: a fake backend whose frames are
// made of tiles of a fixed time each, rendered as RenderControl asks (from first_tile, no tile started after
// slice_end), so that one long frame can be interleaved with other sessions' frames.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <future>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

#include "iso/render_tree.h"
#include "iso/server/metrics.h"
#include "iso/server/scheduler.h"
#include "scheduler_jobs.h"
#include "iso/synthetic.h"

namespace iso::server {
namespace {

using namespace std::chrono_literals;

/// Every 16×16 tile takes `per_tile`; slices and stops are honoured as the CPU backend does.
class TiledBackend final : public Backend {
 public:
  explicit TiledBackend(std::chrono::microseconds per_tile) : per_tile_(per_tile) {}

  FrameStats render(const std::shared_ptr<const RenderTree>&, const FrameRequest& r, Frame& out,
                    const RenderControl& control) override {
    std::lock_guard<std::mutex> one_at_a_time(device_);  // like the CPU: one frame over the whole device
    const std::size_t tiles = static_cast<std::size_t>((r.camera.width + 15) / 16) * ((r.camera.height + 15) / 16);
    if (out.width != r.camera.width || out.height != r.camera.height) {
      out.width = r.camera.width;
      out.height = r.camera.height;
      out.rgb.assign(static_cast<std::size_t>(out.width) * out.height * 3, 0);
    }
    FrameStats st;
    st.tiles_total = tiles;
    st.next_tile = control.first_tile;
    const auto t0 = std::chrono::steady_clock::now();
    while (st.next_tile < tiles) {
      if (control.should_stop()) {
        st.cancelled = true;
        break;
      }
      if (st.next_tile > control.first_tile && control.slice_over()) break;
      const auto end = std::chrono::steady_clock::now() + per_tile_;
      while (std::chrono::steady_clock::now() < end) {
      }
      ++st.next_tile;
      ++st.tiles_done;
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++slices_;
    }
    st.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return st;
  }
  std::string name() const override { return "tiled"; }
  std::string device() const override { return "tiled fake"; }
  std::size_t resident_bytes() const override { return 0; }
  int slices() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return slices_;
  }

 private:
  std::chrono::microseconds per_tile_;
  std::mutex device_;
  mutable std::mutex mutex_;
  int slices_ = 0;
};

using test::job;
using test::tiny_tree;

/// Outcomes with the time each arrived.
struct Inbox {
  std::mutex mutex;
  std::condition_variable cv;
  std::vector<std::pair<std::int64_t, Clock::time_point>> got;
  RenderScheduler::Deliver deliver() {
    return [this](RenderOutcome&& o) {
      EXPECT_TRUE(o.ok) << o.message;
      {
        std::lock_guard<std::mutex> lock(mutex);
        got.emplace_back(o.id, Clock::now());
      }
      cv.notify_all();
    };
  }
  std::optional<Clock::time_point> wait_for(std::int64_t id, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex);
    std::optional<Clock::time_point> at;
    cv.wait_for(lock, timeout, [&] {
      for (auto& [i, t] : got)
        if (i == id) at = t;
      return at.has_value();
    });
    return at;
  }
  std::size_t size() {
    std::lock_guard<std::mutex> lock(mutex);
    return got.size();
  }
};

SchedulerOptions sliced(int slice_ms) {
  SchedulerOptions o;
  o.slice_ms = slice_ms;
  o.still_delay_ms = 60000;  // no follow-ups in these tests
  o.min_interactive_ratio = 1.0;
  o.initial_interactive_ratio = 1.0;
  o.max_frame_cost = 0;
  return o;
}

double ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

// A 1 s still of one session must not hold another session's interactive frames for its whole length: each of
// them waits for at most one slice (20 ms) plus its own render (8 ms) — here, under 80 ms with the machine's noise.
TEST(SchedulerSlices, ALongStillDelaysAnotherSessionsFrameByAboutOneSlice) {
  TiledBackend backend(1000us);  // a 512×512 still: 1024 tiles, about 1 s
  Metrics metrics;
  RenderScheduler sched(backend, metrics, sliced(20));
  Inbox heavy, light;
  const auto h = sched.open_session(heavy.deliver());
  const auto l = sched.open_session(light.deliver());
  const auto still_sent = Clock::now();
  sched.submit(h, job(1, 512, 512, proto::Quality::still));
  std::this_thread::sleep_for(50ms);  // the still is on the device
  std::vector<double> latencies;
  for (int i = 0; i < 8; ++i) {
    const auto sent = Clock::now();
    sched.submit(l, job(100 + i, 64, 32, proto::Quality::interactive));  // 8 tiles
    auto at = light.wait_for(100 + i, 3s);
    ASSERT_TRUE(at) << "interactive frame " << i << " never came";
    latencies.push_back(ms(*at - sent));
  }
  auto done = heavy.wait_for(1, 10s);
  sched.stop();
  ASSERT_TRUE(done) << "the still never finished";
  std::sort(latencies.begin(), latencies.end());
  EXPECT_LT(latencies[latencies.size() / 2], 80) << "median wait of an interactive frame behind a 1 s still";
  EXPECT_GT(ms(*done - still_sent), 1000) << "the still was rendered whole (1024 tiles of 1 ms)";
  EXPECT_GT(backend.slices(), 20) << "the still went in slices";
}

// Shares: four sessions of one client (its HTTP requests) together get what one other session gets.
TEST(SchedulerSlices, SessionsOfOneShareTogetherGetOneShare) {
  TiledBackend backend(500us);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, sliced(5));
  std::vector<std::unique_ptr<Inbox>> inboxes;
  std::vector<std::uint64_t> keys;
  for (int i = 0; i < 5; ++i) {
    inboxes.push_back(std::make_unique<Inbox>());
    SessionOptions o;
    o.share = i < 4 ? "http 127.0.0.9" : "";  // sessions 0-3: one client's parallel requests; 4: a session
    keys.push_back(sched.open_session(inboxes.back()->deliver(), o));
  }
  const auto end = Clock::now() + 1500ms;
  std::int64_t id = 1;
  while (Clock::now() < end) {
    for (auto k : keys) sched.submit(k, job(id, 64, 64, proto::Quality::still));  // 16 tiles, 8 ms
    ++id;
    std::this_thread::sleep_for(2ms);  // pacing of the flood, not synchronisation
  }
  sched.stop();
  double shared = 0;
  for (int i = 0; i < 4; ++i) shared += double(inboxes[i]->size());
  const double own = double(inboxes[4]->size());
  ASSERT_GT(own, 30) << "the lone session should get about 90 frames";
  EXPECT_NEAR(shared / own, 1.0, 0.3) << "four sessions of one share got " << shared << " frames, one session " << own;
  for (int i = 0; i < 4; ++i)
    EXPECT_GT(double(inboxes[i]->size()), 0.12 * shared) << "within the share, session " << i << " starved";
}

// Classes: interactive slices go first, but a still that waits still gets a slice after four slices' time of
// interactive frames, so it finishes while two sessions drag without a pause.
TEST(SchedulerSlices, InteractiveGoesFirstAndAStillStillFinishes) {
  TiledBackend backend(1000us);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, sliced(10));
  Inbox still_box, drag_a, drag_b;
  const auto s = sched.open_session(still_box.deliver());
  const auto a = sched.open_session(drag_a.deliver());
  const auto b = sched.open_session(drag_b.deliver());
  std::atomic<bool> dragging{true};
  std::thread drag([&] {
    std::int64_t id = 1000;
    while (dragging) {
      sched.submit(a, job(id, 64, 64, proto::Quality::interactive));  // 16 tiles each
      sched.submit(b, job(id, 64, 64, proto::Quality::interactive));
      ++id;
      std::this_thread::sleep_for(1ms);  // always one pending: the interactive class never runs dry
    }
  });
  std::this_thread::sleep_for(100ms);
  const auto sent = Clock::now();
  sched.submit(s, job(1, 160, 160, proto::Quality::still));  // 100 tiles, 100 ms of device time
  auto done = still_box.wait_for(1, 5s);
  dragging = false;
  drag.join();
  sched.stop();
  ASSERT_TRUE(done) << "a still starved behind interactive frames";
  const double took = ms(*done - sent);
  // 100 ms of its own at about a fifth of the device: ~500 ms; all of it would be 100 ms, none of it forever.
  EXPECT_GT(took, 400) << "the still was not behind the interactive frames";
  EXPECT_LT(took, 2000);
  std::printf("still behind two dragging sessions: %.0f ms\n", took);
  EXPECT_GT(drag_a.size(), 8u);
  EXPECT_GT(drag_b.size(), 8u);
}

// The deadline counts the frame's own render time, not its waits between slices.
TEST(SchedulerSlices, TheDeadlineCountsRenderTimeNotTheWaitsBetweenSlices) {
  TiledBackend backend(1000us);
  Metrics metrics;
  SchedulerOptions o = sliced(5);
  // Between the frame's render time (49 tiles of 1 ms: ~50 ms, up to 4x that when a loaded machine preempts the
  // spinning tiles) and its wall time sharing the device with eight other sessions (~450 ms). With four others
  // the wall time came out at 197.5-199.9 ms on the 2-core VM (idle, the build before issue 21 too: the setup,
  // not the scheduler), too close to the deadline to show anything.
  o.max_frame_ms = 200;
  RenderScheduler sched(backend, metrics, o);
  std::mutex m;
  std::condition_variable cv;
  std::vector<RenderOutcome> outcomes;
  const auto s = sched.open_session([&](RenderOutcome&& out) {
    std::lock_guard<std::mutex> lock(m);
    outcomes.push_back(std::move(out));
    cv.notify_all();
  });
  std::vector<Inbox> others(8);
  std::vector<std::uint64_t> busy;
  for (auto& inbox : others) busy.push_back(sched.open_session(inbox.deliver()));
  std::atomic<bool> flooding{true};
  std::thread flood([&] {
    for (std::int64_t id = 500; flooding; ++id) {
      for (auto b : busy) sched.submit(b, job(id, 64, 64, proto::Quality::still));  // 16 tiles: slices as long as ours
      std::this_thread::sleep_for(1ms);
    }
  });
  // 49 tiles (~50 ms of render) interleaved with the others: done, although it takes > 200 ms of wall time.
  const auto sent = Clock::now();
  sched.submit(s, job(1, 112, 112, proto::Quality::still));
  std::unique_lock<std::mutex> lock(m);
  ASSERT_TRUE(cv.wait_for(lock, 5s, [&] { return !outcomes.empty(); }));
  const double wall = ms(Clock::now() - sent);
  flooding = false;
  flood.join();
  EXPECT_TRUE(outcomes[0].ok) << outcomes[0].message;
  EXPECT_GT(wall, 200) << "the frame should have shared the device and taken longer than its deadline in wall time";
  outcomes.clear();
  // 400 tiles (400 ms): stopped at 200 ms of rendering, and told so.
  lock.unlock();
  sched.submit(s, job(2, 320, 320, proto::Quality::still));
  lock.lock();
  ASSERT_TRUE(cv.wait_for(lock, 5s, [&] { return !outcomes.empty(); }));
  EXPECT_FALSE(outcomes[0].ok);
  EXPECT_EQ(outcomes[0].code, proto::ErrorCode::too_large);
  EXPECT_NE(outcomes[0].message.find("--max-frame-ms"), std::string::npos) << outcomes[0].message;
  lock.unlock();
  sched.stop();
}

// One stage per session: idle → rendering → encoding → sending (paced) → idle, and nothing renders meanwhile.
TEST(SchedulerSlices, APacedSessionGoesThroughEveryStageOnce) {
  TiledBackend backend(2000us);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, sliced(5));
  std::promise<void> delivered;
  std::atomic<int> deliveries{0};
  // Job 2 is delivered too, once frame_sent lets it render: only the first delivery sets the promise.
  const auto s = sched.open_session([&](RenderOutcome&&) {
    if (deliveries.fetch_add(1) == 0) delivered.set_value();
  }, SessionOptions{true, {}});
  EXPECT_EQ(sched.stage(s), Stage::idle);
  sched.submit(s, job(1, 160, 160, proto::Quality::still));  // 100 tiles: 200 ms
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(sched.stage(s), Stage::rendering);
  ASSERT_EQ(delivered.get_future().wait_for(3s), std::future_status::ready);
  EXPECT_EQ(sched.stage(s), Stage::sending) << "delivered, not yet written";
  sched.submit(s, job(2, 16, 16, proto::Quality::still));
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(sched.stage(s), Stage::sending) << "nothing renders before the frame was written";
  EXPECT_EQ(sched.queue_depth(), 1u);
  sched.frame_sent(s);
  sched.stop();
}

}  // namespace
}  // namespace iso::server
