// The interactive pacing through the RenderScheduler (pacing.h, scheduler.h): a fake backend whose reported
// render time is a fixed cost per pixel for each detail it is asked for (level 0 / a fixed level, auto at 2 px,
// "fastest"), and which reports a fixed error for the auto level, so the pacer's choice is deterministic. What
// the backend was asked for, the frame headers and /metrics must agree with what was rendered.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <string>
#include <vector>

#include "iso/server/metrics.h"
#include "iso/server/pacing.h"
#include "iso/server/scheduler.h"
#include "scheduler_jobs.h"

namespace iso::server {
namespace {

using namespace std::chrono_literals;

constexpr int kW = 640, kH = 480;

class CostBackend final : public Backend {
 public:
  /// ms per rendered pixel at the request's own detail (a fixed level), at auto 2 px and at "fastest".
  CostBackend(double fixed, double auto_2px, double fastest, double auto_error_px)
      : fixed_(fixed), auto_(auto_2px), fastest_(fastest), error_(auto_error_px) {}

  struct Call {
    int level;
    double lod_pixels;
    int width, height;
  };

  FrameStats render(const std::shared_ptr<const RenderTree>&, const FrameRequest& r, Frame& out,
                    const RenderControl&) override {
    const double pixels = double(r.camera.width) * r.camera.height;
    const bool automatic = r.level == kAutoLevel;
    const bool fastest = automatic && std::isinf(r.lod_pixels);
    FrameStats stats;
    stats.render_ms = pixels * (fastest ? fastest_ : automatic ? auto_ : fixed_);
    stats.hit_pixels = static_cast<std::size_t>(pixels / 2);
    if (automatic && !fastest) {
      // Every hit pixel in the (0.25, 0.5] px bin, the largest error error_: p99 = min(0.5, error_).
      stats.lod.bins[8] = stats.hit_pixels;
      stats.lod.max_px = error_;
      stats.lod.level_pixels[1] = stats.hit_pixels;
    } else {
      stats.lod.bins[0] = stats.hit_pixels;
      stats.lod.level_pixels[automatic ? 1 : std::max(0, r.level)] = stats.hit_pixels;
    }
    out.width = r.camera.width;
    out.height = r.camera.height;
    out.rgb.assign(std::size_t(out.width) * out.height * 3, 128);
    std::lock_guard<std::mutex> lock(mutex_);
    calls_.push_back({r.level, r.lod_pixels, r.camera.width, r.camera.height});
    return stats;
  }
  std::string name() const override { return "cost"; }
  std::string device() const override { return "cost: 1 thread"; }
  std::size_t resident_bytes() const override { return 0; }
  int frames_in_flight() const override { return 1; }

  std::vector<Call> calls() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return calls_;
  }

 private:
  double fixed_, auto_, fastest_, error_;
  mutable std::mutex mutex_;
  std::vector<Call> calls_;
};

struct Inbox {
  std::mutex mutex;
  std::condition_variable cv;
  std::vector<RenderOutcome> outcomes;
  RenderScheduler::Deliver deliver() {
    return [this](RenderOutcome&& o) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        outcomes.push_back(std::move(o));
      }
      cv.notify_all();
    };
  }
  bool wait_count(std::size_t n, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex);
    return cv.wait_for(lock, timeout, [&] { return outcomes.size() >= n; });
  }
};

/// ms per pixel at which a frame of `ratio` costs the 40 ms budget.
double cost_for_ratio(double ratio) { return 40.0 / (double(kW) * kH * ratio * ratio); }

/// Submits `n` interactive frames one after another (each once the one before was delivered), then waits for the
/// still follow-up of the last; returns every outcome.
std::vector<RenderOutcome> drag(RenderScheduler& sched, int n, int level, double lod_pixels = kDefaultLodPixels) {
  Inbox inbox;
  const auto s = sched.open_session(inbox.deliver());
  for (int i = 1; i <= n; ++i) {
    RenderJob j = test::job(i, kW, kH, proto::Quality::interactive);
    j.request.frame.level = level;
    j.request.frame.lod_pixels = lod_pixels;
    sched.submit(s, std::move(j));
    EXPECT_TRUE(inbox.wait_count(std::size_t(i), 5s)) << "interactive frame " << i;
  }
  EXPECT_TRUE(inbox.wait_count(std::size_t(n) + 1, 5s)) << "the still follow-up";
  sched.close_session(s);
  std::lock_guard<std::mutex> lock(inbox.mutex);
  return inbox.outcomes;
}

SchedulerOptions options() {
  SchedulerOptions o;
  o.interactive_budget_ms = 40;
  o.still_delay_ms = 50;
  return o;
}

TEST(SchedulerPacing, ACheaperCoarseLevelIsRenderedWhileDraggingAndTheStillIsExactAtFullSize) {
  // Level 0 holds the budget at ratio 0.6; auto at 2 px costs a quarter per pixel with 0.3 px of error.
  CostBackend backend(cost_for_ratio(0.6), cost_for_ratio(0.6) / 4, cost_for_ratio(0.6) / 4, 0.3);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  const auto out = drag(sched, 40, 0);
  sched.stop();
  ASSERT_EQ(out.size(), 41u);
  int coarse = 0;
  for (int i = 0; i < 40; ++i) {
    ASSERT_TRUE(out[i].ok) << i;
    const proto::FrameHeader& h = out[i].header;
    EXPECT_EQ(h.quality, proto::Quality::interactive);
    EXPECT_EQ(h.request_width, kW);
    EXPECT_DOUBLE_EQ(h.ratio, double(h.width) / kW);
    ASSERT_TRUE(h.lod.has_value());
    if (h.detail == "auto_2px") {
      ++coarse;
      // The header tells what was rendered: the auto level's bound and its 0.3 px, not level 0's exactness.
      EXPECT_TRUE(h.lod->bounded);
      EXPECT_DOUBLE_EQ(h.lod->max_px, 0.3);
      EXPECT_DOUBLE_EQ(h.lod->p99_px, 0.3);
    } else {
      EXPECT_EQ(h.detail, "requested") << i;  // fastest is unbounded: never needed here
      EXPECT_DOUBLE_EQ(h.lod->max_px, 0.0);
    }
  }
  EXPECT_GE(coarse, 25);
  for (int i = 30; i < 40; ++i) {
    if (out[i].header.detail != "auto_2px") continue;
    EXPECT_GT(out[i].header.ratio, 0.9) << "auto_2px holds the budget near full size: " << i;
  }
  const proto::FrameHeader& still = out[40].header;
  EXPECT_EQ(still.quality, proto::Quality::still);
  EXPECT_EQ(still.id, 40);
  EXPECT_EQ(still.width, kW);
  EXPECT_EQ(still.detail, "requested");
  EXPECT_DOUBLE_EQ(still.lod->max_px, 0.0);
  // The backend was asked for exactly that: coarse frames at auto 2 px, the still at level 0 and full size.
  const auto calls = backend.calls();
  ASSERT_EQ(calls.size(), 41u);
  int asked_coarse = 0;
  for (int i = 0; i < 40; ++i) {
    if (calls[i].level == kAutoLevel) {
      EXPECT_EQ(calls[i].lod_pixels, 2.0) << i;
      ++asked_coarse;
    } else {
      EXPECT_EQ(calls[i].level, 0) << i;
    }
  }
  EXPECT_EQ(asked_coarse, coarse);
  EXPECT_EQ(calls[40].level, 0);
  EXPECT_EQ(calls[40].width, kW);
  EXPECT_EQ(calls[40].height, kH);
  const std::string text = metrics.render_text({});
  EXPECT_NE(text.find("isowave_interactive_frames_by_detail_total{detail=\"auto_2px\"} " + std::to_string(coarse)),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("isowave_interactive_frames_by_detail_total{detail=\"requested\"} " + std::to_string(40 - coarse)),
            std::string::npos);
}

TEST(SchedulerPacing, ACoarseLevelNoCheaperLeavesOnlyTheResolutionToAdapt) {
  // As measured on the 2-core CPU: the auto level costs twice as much per pixel as level 0.
  CostBackend backend(cost_for_ratio(0.6), 2 * cost_for_ratio(0.6), 2 * cost_for_ratio(0.6), 0.3);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  const auto out = drag(sched, 40, 0);
  sched.stop();
  ASSERT_EQ(out.size(), 41u);
  int explored = 0;
  for (int i = 0; i < 40; ++i) {
    const proto::FrameHeader& h = out[i].header;
    if (h.detail != "requested") {
      ++explored;
      continue;
    }
    if (i >= 10) {
      EXPECT_NEAR(h.ratio, 0.6, 0.03) << i;
    }
  }
  EXPECT_LE(explored, 3) << "an option that loses is measured rarely";
  EXPECT_NE(metrics.render_text({}).find("isowave_pacing_exploration_frames_total " + std::to_string(explored)),
            std::string::npos);
}

TEST(SchedulerPacing, AFixedLevelIsRenderedAsAskedAtEveryFrame) {
  CostBackend backend(cost_for_ratio(0.5), cost_for_ratio(0.5) / 10, cost_for_ratio(0.5) / 10, 0.1);
  Metrics metrics;
  RenderScheduler sched(backend, metrics, options());
  const auto out = drag(sched, 30, 2);
  sched.stop();
  for (const auto& o : out) EXPECT_EQ(o.header.detail, "requested");
  for (const auto& c : backend.calls()) EXPECT_EQ(c.level, 2);
}

TEST(SchedulerPacing, PaceDetailOffAdaptsOnlyTheResolution) {
  CostBackend backend(cost_for_ratio(0.5), cost_for_ratio(0.5) / 10, cost_for_ratio(0.5) / 10, 0.1);
  Metrics metrics;
  SchedulerOptions o = options();
  o.pace_detail = false;
  RenderScheduler sched(backend, metrics, o);
  const auto out = drag(sched, 30, 0);
  sched.stop();
  for (const auto& f : out) EXPECT_EQ(f.header.detail, "requested");
  for (const auto& c : backend.calls()) EXPECT_EQ(c.level, 0);
  EXPECT_NEAR(out[29].header.ratio, 0.5, 0.03);
}

}  // namespace
}  // namespace iso::server
