// RenderScheduler without sockets: a fake backend that takes a fixed time per frame, records what it was asked
// for and honours RenderControl's cancel flag. The job's id travels in its isovalue so the backend can tell jobs
// apart.
#include <gtest/gtest.h>

#include <algorithm>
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

class FakeBackend final : public Backend {
 public:
  explicit FakeBackend(std::chrono::milliseconds per_frame, int frames_in_flight = 1)
      : per_frame_(per_frame), in_flight_(frames_in_flight) {}

  struct Call {
    std::int64_t id;
    int width, height;
    bool cancelled;
    /// The request's looking-inside fields as the backend saw them (the scheduler must pass them through).
    std::size_t clip_planes = 0;
    bool crop = false;
    ColorBy color_by = ColorBy::fixed;
  };

  FrameStats render(const std::shared_ptr<const RenderTree>&, const FrameRequest& request, Frame& out,
                    const RenderControl& control) override {
    const auto id = request.isos.empty() ? -1 : static_cast<std::int64_t>(request.isos[0].value);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      started_.push_back(id);
      ++rendering_now_;
      max_rendering_ = std::max(max_rendering_, rendering_now_);
      const auto width = request.camera.width;
      if (++rendering_of_width_[width] > max_of_one_width_) max_of_one_width_ = rendering_of_width_[width];
    }
    cv_.notify_all();
    FrameStats stats;
    // Frames under 40 pixels wide are quick (5 ms) whatever per_frame says, so one test can mix both.
    const auto end = std::chrono::steady_clock::now() + (request.camera.width < 40 ? 5ms : per_frame_);
    while (std::chrono::steady_clock::now() < end) {
      if (control.should_stop()) {
        stats.cancelled = true;
        break;
      }
      std::this_thread::sleep_for(1ms);  // the fake's "work", in slices so a cancel is seen at once
    }
    out.width = request.camera.width;
    out.height = request.camera.height;
    out.rgb.assign(std::size_t(out.width) * out.height * 3, 128);
    stats.render_ms = std::chrono::duration<double, std::milli>(per_frame_).count();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      calls_.push_back({id, request.camera.width, request.camera.height, stats.cancelled, request.clip.size(),
                        request.crop.enabled, request.color.by});
      --rendering_now_;
      --rendering_of_width_[request.camera.width];
    }
    cv_.notify_all();
    return stats;
  }
  std::string name() const override { return "fake"; }
  std::string device() const override { return "fake: 1 thread"; }
  std::size_t resident_bytes() const override { return 0; }
  int frames_in_flight() const override { return in_flight_; }

  /// The most renders that ran at once, overall and of one frame width (the tests give each session its own).
  int max_concurrent() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return max_rendering_;
  }
  int max_concurrent_of_one_width() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return max_of_one_width_;
  }

  std::vector<Call> calls() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return calls_;
  }
  /// Waits until `times` renders of `id` have started.
  bool wait_started(std::int64_t id, std::chrono::milliseconds timeout, int times = 1) {
    std::unique_lock<std::mutex> lock(mutex_);
    return cv_.wait_for(lock, timeout, [&] { return std::count(started_.begin(), started_.end(), id) >= times; });
  }
  /// Waits until a render of `id` has returned; true and the call when it did.
  std::optional<Call> wait_returned(std::int64_t id, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    std::optional<Call> found;
    cv_.wait_for(lock, timeout, [&] {
      for (const auto& c : calls_)
        if (c.id == id) found = c;
      return found.has_value();
    });
    return found;
  }

 private:
  std::chrono::milliseconds per_frame_;
  int in_flight_ = 1;
  int rendering_now_ = 0, max_rendering_ = 0, max_of_one_width_ = 0;
  std::map<int, int> rendering_of_width_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<std::int64_t> started_;
  std::vector<Call> calls_;
};

using test::job;
using test::tiny_tree;

/// What a session received, with a bounded wait for a given id.
struct Inbox {
  std::mutex mutex;
  std::condition_variable cv;
  std::vector<RenderOutcome> outcomes;
  std::vector<Clock::time_point> times;

  RenderScheduler::Deliver deliver() {
    return [this](RenderOutcome&& o) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        outcomes.push_back(std::move(o));
        times.push_back(Clock::now());
      }
      cv.notify_all();
    };
  }
  /// Waits for the `n`-th outcome (1-based) whose id is `id`.
  bool wait_for(std::int64_t id, std::chrono::milliseconds timeout, int n = 1) {
    std::unique_lock<std::mutex> lock(mutex);
    return cv.wait_for(lock, timeout, [&] {
      return std::count_if(outcomes.begin(), outcomes.end(), [&](const RenderOutcome& o) { return o.id == id; }) >= n;
    });
  }
  std::size_t size() {
    std::lock_guard<std::mutex> lock(mutex);
    return outcomes.size();
  }
};

SchedulerOptions options() {
  SchedulerOptions o;
  o.still_delay_ms = 150;
  o.interactive_budget_ms = 40;
  return o;
}

TEST(Scheduler, LatestWinsDropsReplacedJobsAndDeliversTheLastInOrder) {
  FakeBackend backend(30ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  for (int id = 1; id <= 20; ++id) sched.submit(s, job(id));
  ASSERT_TRUE(inbox.wait_for(20, 5s)) << "the last job (id 20) was never delivered";
  sched.stop();
  std::lock_guard<std::mutex> lock(inbox.mutex);
  ASSERT_FALSE(inbox.outcomes.empty());
  EXPECT_LE(inbox.outcomes.size(), 4u) << "20 jobs submitted at once should give 2-3 frames, not one per job";
  EXPECT_LE(backend.calls().size(), 4u);
  EXPECT_EQ(inbox.outcomes.back().id, 20);
  for (std::size_t i = 0; i < inbox.outcomes.size(); ++i) {
    EXPECT_TRUE(inbox.outcomes[i].ok) << inbox.outcomes[i].message;
    if (i > 0) {
      EXPECT_GT(inbox.outcomes[i].id, inbox.outcomes[i - 1].id) << "frames must come in increasing id order";
    }
  }
}

TEST(Scheduler, RoundRobinSharesTheDeviceEvenly) {
  FakeBackend backend(4ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  constexpr int kSessions = 4;
  std::vector<std::unique_ptr<Inbox>> inboxes;
  std::vector<std::uint64_t> keys;
  for (int i = 0; i < kSessions; ++i) {
    inboxes.push_back(std::make_unique<Inbox>());
    keys.push_back(sched.open_session(inboxes.back()->deliver()));
  }
  // Every session floods: a new job every millisecond, so each always has one pending.
  const auto end = Clock::now() + 1200ms;
  std::int64_t id = 1;
  while (Clock::now() < end) {
    for (auto k : keys) sched.submit(k, job(id));
    ++id;
    std::this_thread::sleep_for(1ms);  // pacing of the flood, not synchronisation
  }
  sched.stop();
  std::vector<double> counts;
  for (auto& in : inboxes) counts.push_back(double(in->size()));
  double mean = 0;
  for (double c : counts) mean += c / kSessions;
  ASSERT_GT(mean, 20) << "the fake backend should have rendered ~70 frames per session";
  for (int i = 0; i < kSessions; ++i)
    EXPECT_NEAR(counts[i], mean, 0.25 * mean) << "session " << i << " got " << counts[i] << " frames, mean " << mean;
}

TEST(Scheduler, FramesInFlightComeFromDifferentSessionsAndOneSessionNeverHasTwo) {
  for (const int in_flight : {1, 3}) {
    FakeBackend backend(60ms, in_flight);
    Metrics metrics;
    RenderScheduler sched(backend, metrics, options());
    // Four sessions, each flooding with its own frame width, so the fake can tell their renders apart.
    std::vector<std::unique_ptr<Inbox>> inboxes;
    std::vector<std::uint64_t> keys;
    for (int i = 0; i < 4; ++i) {
      inboxes.push_back(std::make_unique<Inbox>());
      keys.push_back(sched.open_session(inboxes.back()->deliver()));
    }
    std::int64_t id = 1;
    for (int round = 0; round < 10; ++round, ++id) {
      for (std::size_t i = 0; i < keys.size(); ++i) sched.submit(keys[i], job(id, 64 + static_cast<int>(i)));
      std::this_thread::sleep_for(20ms);  // pacing of the flood, not synchronisation
    }
    for (auto& in : inboxes) ASSERT_TRUE(in->wait_for(id - 1, 5s)) << "a session's last job was never delivered";
    sched.stop();
    EXPECT_EQ(backend.max_concurrent(), in_flight) << "the backend asked for " << in_flight << " frames at once";
    EXPECT_EQ(backend.max_concurrent_of_one_width(), 1) << "one session had two frames on the device at once";
  }
}

TEST(Scheduler, InteractiveIsSmallerThenAStillOfTheSameIdFollows) {
  FakeBackend backend(5ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  const auto submitted = Clock::now();
  sched.submit(s, job(5, 200, 100, proto::Quality::interactive));
  ASSERT_TRUE(inbox.wait_for(5, 3s, 2)) << "expected an interactive frame and its still follow-up";
  sched.stop();
  std::lock_guard<std::mutex> lock(inbox.mutex);
  ASSERT_EQ(inbox.outcomes.size(), 2u);
  const auto& fast = inbox.outcomes[0].header;
  const auto& still = inbox.outcomes[1].header;
  EXPECT_EQ(fast.quality, proto::Quality::interactive);
  EXPECT_LT(fast.ratio, 1.0);
  EXPECT_LT(fast.width, 200);
  EXPECT_LT(fast.height, 100);
  EXPECT_EQ(fast.request_width, 200);
  EXPECT_EQ(still.quality, proto::Quality::still);
  EXPECT_EQ(still.id, 5);
  EXPECT_EQ(still.width, 200);
  EXPECT_EQ(still.height, 100);
  EXPECT_DOUBLE_EQ(still.ratio, 1.0);
  const double after_ms = std::chrono::duration<double, std::milli>(inbox.times[1] - submitted).count();
  EXPECT_GE(after_ms, 140) << "the still follow-up came before still_delay_ms";
  EXPECT_LT(after_ms, 1000) << "the still follow-up came far later than still_delay_ms";
  // The backend saw the reduced size first, then the full size.
  auto calls = backend.calls();
  ASSERT_EQ(calls.size(), 2u);
  EXPECT_LT(calls[0].width, 200);
  EXPECT_EQ(calls[1].width, 200);
}

// Clip planes, crop box and colouring travel with the job into the interactive frame and its still follow-up
// (a copy of the interactive job), and both headers carry the legend of the tree they were rendered with.
TEST(Scheduler, TheStillFollowUpKeepsTheCutsAndBothFramesCarryTheLegend) {
  FakeBackend backend(5ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  RenderJob j = job(6, 200, 100, proto::Quality::interactive);
  j.request.frame.clip.push_back(ClipPlane{{1, 0, 0}, 7.5, true});
  j.request.frame.crop.enabled = true;
  j.request.frame.crop.hi = {15, 15, 15};
  j.request.frame.color.by = ColorBy::value;
  sched.submit(s, std::move(j));
  ASSERT_TRUE(inbox.wait_for(6, 3s, 2)) << "expected an interactive frame and its still follow-up";
  sched.submit(s, job(8));  // a plain frame after them: no legend
  ASSERT_TRUE(inbox.wait_for(8, 3s));
  sched.stop();
  const auto calls = backend.calls();
  ASSERT_EQ(calls.size(), 3u);
  for (int i = 0; i < 2; ++i) {
    SCOPED_TRACE(i == 0 ? "interactive" : "still follow-up");
    EXPECT_EQ(calls[i].clip_planes, 1u);
    EXPECT_TRUE(calls[i].crop);
    EXPECT_EQ(calls[i].color_by, ColorBy::value);
  }
  EXPECT_EQ(calls[2].clip_planes, 0u);
  std::lock_guard<std::mutex> lock(inbox.mutex);
  ASSERT_EQ(inbox.outcomes.size(), 3u);
  const auto range = tiny_tree().get()->value_range();
  for (int i = 0; i < 2; ++i) {
    const auto& legend = inbox.outcomes[i].header.legend;
    ASSERT_TRUE(legend.has_value()) << i;
    EXPECT_EQ(legend->by, ColorBy::value);
    EXPECT_TRUE(legend->caps);
    EXPECT_EQ(legend->lo, range[0]);  // the auto range: the value range of the frame's tree
    EXPECT_EQ(legend->hi, range[1]);
  }
  EXPECT_EQ(inbox.outcomes[1].header.quality, proto::Quality::still);
  EXPECT_FALSE(inbox.outcomes[2].header.legend.has_value());
}

// The follow-up still counts its delay from the interactive frame's delivery: a slow interactive frame (200 ms
// here) must not be followed at once by the full-size still, which the next drag request would wait behind.
TEST(Scheduler, TheStillFollowUpIsDueItsDelayAfterTheInteractiveFrameWasDelivered) {
  FakeBackend backend(200ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());  // still_delay_ms 150
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  sched.submit(s, job(7, 200, 100, proto::Quality::interactive));
  ASSERT_TRUE(inbox.wait_for(7, 3s, 1));
  const auto delivered = Clock::now();
  ASSERT_TRUE(inbox.wait_for(7, 3s, 2)) << "no still follow-up";
  sched.stop();
  std::lock_guard<std::mutex> lock(inbox.mutex);
  // The follow-up renders for 200 ms; it may start no earlier than 150 ms after the interactive frame arrived.
  const double gap_ms = std::chrono::duration<double, std::milli>(inbox.times[1] - delivered).count();
  EXPECT_GE(gap_ms, 150 + 200 - 20) << "the still started before still_delay_ms had passed since the delivery";
}

// A newer request stops a follow-up still that is rendering: the next drag does not wait for it.
TEST(Scheduler, ANewerRequestCancelsTheFollowUpStillOnTheDevice) {
  FakeBackend backend(600ms);  // frames under 40 pixels wide take 5 ms: the interactive ones here
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  sched.submit(s, job(8, 64, 48, proto::Quality::interactive));  // rendered at 32×24, then the still at 64×48
  ASSERT_TRUE(inbox.wait_for(8, 2s, 1));
  ASSERT_TRUE(backend.wait_started(8, 2s, 2)) << "the follow-up (the second render of id 8) did not start";
  std::this_thread::sleep_for(100ms);  // well into its 600 ms
  const auto asked = Clock::now();
  sched.submit(s, job(9, 64, 48, proto::Quality::interactive));
  ASSERT_TRUE(inbox.wait_for(9, 2s, 1));
  const double waited_ms = std::chrono::duration<double, std::milli>(Clock::now() - asked).count();
  sched.stop();
  EXPECT_LT(waited_ms, 300) << "the drag waited for the follow-up still to finish";
  bool follow_up_cancelled = false;
  for (const auto& c : backend.calls()) follow_up_cancelled |= c.id == 8 && c.width == 64 && c.cancelled;
  EXPECT_TRUE(follow_up_cancelled) << "the follow-up still was not stopped";
}

TEST(Scheduler, CloseSessionCancelsTheFrameInFlightAndDeliversNothing) {
  FakeBackend backend(2000ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  sched.submit(s, job(1));
  ASSERT_TRUE(backend.wait_started(1, 2s));
  sched.submit(s, job(2));  // pending behind it
  const auto t0 = Clock::now();
  sched.close_session(s);
  auto call = backend.wait_returned(1, 1500ms);
  ASSERT_TRUE(call) << "the frame in flight was not stopped by close_session";
  EXPECT_TRUE(call->cancelled);
  EXPECT_LT(Clock::now() - t0, 500ms);
  sched.stop();  // joins the render and encoder threads: anything still to deliver would have been by now
  EXPECT_EQ(inbox.size(), 0u);
  for (const auto& c : backend.calls()) EXPECT_NE(c.id, 2) << "the pending job of a closed session was rendered";
}

TEST(Scheduler, CancelDropsThePendingJobAndStopsTheOneInFlight) {
  FakeBackend backend(2000ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  sched.submit(s, job(1));
  ASSERT_TRUE(backend.wait_started(1, 2s));
  sched.submit(s, job(2));
  sched.cancel(s);
  auto call = backend.wait_returned(1, 1500ms);
  ASSERT_TRUE(call) << "cancel did not stop the frame in flight";
  EXPECT_TRUE(call->cancelled);
  // The session goes on: a later (quick) job is rendered and delivered, the dropped one never is.
  sched.submit(s, job(3, 32, 24));
  ASSERT_TRUE(inbox.wait_for(3, 2s)) << "a job after cancel was not delivered";
  sched.stop();
  std::vector<std::int64_t> rendered;
  for (const auto& c : backend.calls()) rendered.push_back(c.id);
  EXPECT_EQ(rendered, (std::vector<std::int64_t>{1, 3})) << "the cancelled pending job 2 was rendered";
  std::lock_guard<std::mutex> lock(inbox.mutex);
  ASSERT_EQ(inbox.outcomes.size(), 1u) << "the cancelled frame in flight must not be delivered";
  EXPECT_EQ(inbox.outcomes[0].id, 3);
}

// A session's frame is in flight from its render until it is delivered: a client that sends without waiting
// gets no second render while its first frame waits for the encoder, so the encode queue holds one frame per
// session (16 MP frames take tens of ms to encode; the fake renders them in a millisecond).
TEST(Scheduler, ASessionRendersNothingNewWhileItsFrameIsEncoded) {
  FakeBackend backend(1ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  sched.submit(s, job(1, 4096, 4096));
  ASSERT_TRUE(backend.wait_returned(1, 5s));
  sched.submit(s, job(2, 4096, 4096));  // at once, while frame 1 is in the encoder
  ASSERT_TRUE(backend.wait_started(2, 10s));
  const auto render2 = Clock::now();
  ASSERT_TRUE(inbox.wait_for(2, 10s));
  sched.stop();
  std::lock_guard<std::mutex> lock(inbox.mutex);
  ASSERT_GE(inbox.outcomes.size(), 2u);
  EXPECT_EQ(inbox.outcomes[0].id, 1);
  EXPECT_LE(inbox.times[0], render2) << "job 2 was rendered while frame 1 was still being encoded";
}

// Picks wait for an encoder thread in a bounded queue: past kMaxPendingPicks a pick is refused (the caller answers
// busy), and the queue takes picks again once they have run.
TEST(Scheduler, PicksWaitInABoundedQueue) {
  FakeBackend backend(1ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());  // one encoder thread
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::promise<void> blocking;
  sched.post_cpu_task([released, &blocking] {
    blocking.set_value();
    released.wait();
  });
  blocking.get_future().wait();  // the encoder thread is held
  std::atomic<int> ran{0};
  int accepted = 0;
  for (int i = 0; i < RenderScheduler::kMaxPendingPicks + 5; ++i) accepted += sched.post_pick([&ran] { ++ran; });
  EXPECT_EQ(accepted, RenderScheduler::kMaxPendingPicks);
  release.set_value();
  for (int i = 0; i < 200 && ran < accepted; ++i) std::this_thread::sleep_for(5ms);
  EXPECT_EQ(ran.load(), accepted);
  EXPECT_TRUE(sched.post_pick([&ran] { ++ran; })) << "the queue must take picks again once they have run";
  sched.stop();
}

TEST(Scheduler, PacedSessionRendersNothingNewUntilItsFrameWasSent) {
  FakeBackend backend(5ms);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  Inbox stuck, other;
  const auto s = sched.open_session(stuck.deliver(), /*paced=*/true);
  const auto o = sched.open_session(other.deliver(), /*paced=*/true);
  sched.submit(s, job(1, 32, 24));
  ASSERT_TRUE(stuck.wait_for(1, 2s));
  // Its frame 1 is never reported sent (a client that stopped reading): newer jobs wait, latest wins, while a
  // second paced session whose frames are sent goes on.
  for (int id = 2; id <= 6; ++id) sched.submit(s, job(id, 32, 24));
  for (int id = 100; id < 110; ++id) {
    sched.submit(o, job(id, 32, 24));
    ASSERT_TRUE(other.wait_for(id, 2s)) << "the other session stalled at id " << id;
    sched.frame_sent(o);
  }
  EXPECT_EQ(stuck.size(), 1u) << "a session whose frame was not sent got another render";
  EXPECT_EQ(sched.counters(s).dropped, 4u) << "jobs 2..5 were replaced while waiting";
  for (const auto& c : backend.calls()) EXPECT_TRUE(c.id == 1 || c.id >= 100) << "rendered id " << c.id;
  // Once the frame is out, the newest job (6) is rendered, and only it.
  sched.frame_sent(s);
  ASSERT_TRUE(stuck.wait_for(6, 2s)) << "the waiting job was not rendered after frame_sent";
  sched.stop();
  std::lock_guard<std::mutex> lock(stuck.mutex);
  ASSERT_EQ(stuck.outcomes.size(), 2u);
  EXPECT_EQ(stuck.outcomes[1].id, 6);
}

}  // namespace
}  // namespace iso::server
