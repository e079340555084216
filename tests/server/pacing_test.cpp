// The interactive pacing's choice (pacing.h) without a scheduler: a simulated device whose cost per pixel and
// reported error are fixed per detail option, frame after frame through plan() and rendered().
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <vector>

#include "iso/server/pacing.h"

namespace iso::server {
namespace {

constexpr int kW = 640, kH = 480;
constexpr double kPixels = double(kW) * kH;
constexpr double kBudget = 40;

/// ms per rendered pixel at which a frame of ratio r costs the budget.
double cost_for_ratio(double r) { return kBudget / (kPixels * r * r); }

struct Device {
  std::map<Detail, double> ms_per_pixel;  ///< an option missing here is as expensive as requested
  std::map<Detail, double> error_px;      ///< p99 in rendered pixels (fastest: unbounded)
  double view = 1;                        ///< every option's cost times this (the view changed)
};

struct Frame {
  PacePlan plan;
  double ratio;  ///< as rendered (width / requested width)
  double render_ms;
};

/// Runs `n` interactive frames of a request allowing `allowed` through the pacer and returns what each rendered.
std::vector<Frame> run(Pacer& pacer, const Device& dev, int n, const DetailSet& allowed) {
  std::vector<Frame> out;
  for (int i = 0; i < n; ++i) {
    const PacePlan p = pacer.plan(allowed, kPixels);
    EXPECT_TRUE(allowed[static_cast<int>(p.detail)]) << "frame " << i << " renders a detail its request forbids";
    const int w = std::max(16, int(std::lround(kW * p.ratio))), h = std::max(16, int(std::lround(kH * p.ratio)));
    PaceSample s;
    s.detail = p.detail;
    s.pixels = double(w) * h;
    auto k = dev.ms_per_pixel.find(p.detail);
    s.render_ms =
        dev.view * s.pixels * (k == dev.ms_per_pixel.end() ? dev.ms_per_pixel.at(Detail::requested) : k->second);
    s.bounded = p.detail != Detail::fastest;
    auto e = dev.error_px.find(p.detail);
    s.error_px = s.bounded && e != dev.error_px.end() ? e->second : 0.0;
    const double ratio = double(w) / kW;
    pacer.rendered(s, ratio, p.explore, allowed, kPixels);
    out.push_back({p, ratio, s.render_ms});
  }
  return out;
}

const DetailSet kAll{true, true, true};
const DetailSet kOnlyRequested{true, false, false};

TEST(Pacing, AllowedDetailsNeverFinerThanTheRequestAndAFixedLevelOnlyItself) {
  PacingOptions o;
  FrameRequest r;
  r.level = 0;  // exact: coarser allowed while interacting, as a lower resolution is
  EXPECT_EQ(allowed_details(r, o), (DetailSet{true, true, true}));
  r.level = kAutoLevel;
  r.lod_pixels = 0.5;
  EXPECT_EQ(allowed_details(r, o), (DetailSet{true, true, true}));
  r.lod_pixels = 2.0;  // already as coarse as auto_2px
  EXPECT_EQ(allowed_details(r, o), (DetailSet{true, false, true}));
  r.lod_pixels = 8.0;
  EXPECT_EQ(allowed_details(r, o), (DetailSet{true, false, true}));
  r.lod_pixels = HUGE_VAL;  // "fastest": nothing coarser
  EXPECT_EQ(allowed_details(r, o), kOnlyRequested);
  r.level = 2;  // a fixed level: the client's explicit choice
  r.lod_pixels = 0.5;
  EXPECT_EQ(allowed_details(r, o), kOnlyRequested);
  r.level = 1;
  EXPECT_EQ(allowed_details(r, o), kOnlyRequested);
  o.detail = false;  // --pace-detail off: resolution only
  r.level = 0;
  EXPECT_EQ(allowed_details(r, o), kOnlyRequested);
}

TEST(Pacing, ApplyDetailRendersTheOptionAndLeavesRequestedAlone) {
  PacingOptions o;
  FrameRequest r;
  r.level = 0;
  r.lod_pixels = 0.5;
  r.lod_bias = 1.5;
  FrameRequest a = r;
  apply_detail(Detail::requested, a, o);
  EXPECT_EQ(a.level, 0);
  EXPECT_EQ(a.lod_pixels, 0.5);
  apply_detail(Detail::auto_2px, a, o);
  EXPECT_EQ(a.level, kAutoLevel);
  EXPECT_EQ(a.lod_pixels, 2.0);
  EXPECT_EQ(a.lod_bias, 1.5);
  apply_detail(Detail::fastest, a, o);
  EXPECT_EQ(a.level, kAutoLevel);
  EXPECT_TRUE(std::isinf(a.lod_pixels));
}

TEST(Pacing, ACoarseOptionTwiceAsCheapWithASmallErrorIsChosenOverRatio07) {
  // Level 0 holds the budget at ratio 0.7 (error 0.5/0.7 = 0.71 px); auto_2px costs half per pixel, so it holds it
  // at 0.99 with its 0.3 px: hypot(0.5, 0.3)/0.99 = 0.59 px. The pacer explores it and then keeps it.
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(0.7)}, {Detail::auto_2px, cost_for_ratio(0.7) / 2},
                      {Detail::fastest, cost_for_ratio(0.7)}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.3}};
  Pacer pacer;
  const auto frames = run(pacer, dev, 60, kAll);
  // Before anything else is measured, the request's own detail, its ratio damped toward 0.7.
  EXPECT_EQ(frames[0].plan.detail, Detail::requested);
  EXPECT_NEAR(frames[7].ratio, 0.7, 0.02);
  EXPECT_EQ(pacer.choice(), Detail::auto_2px);
  const auto ops = pacer.evaluate(kAll, kPixels);
  EXPECT_NEAR(ops[0].target_ratio, 0.7, 0.02);
  EXPECT_NEAR(ops[1].target_ratio, 0.99, 0.02);
  EXPECT_LT(ops[1].error_px, ops[0].error_px);
  // Settled: the last frames render auto_2px near ratio 0.99 (explorations of the request's own detail aside).
  int coarse = 0;
  for (int i = 40; i < 60; ++i)
    if (!frames[i].plan.explore) {
      EXPECT_EQ(frames[i].plan.detail, Detail::auto_2px) << i;
      EXPECT_NEAR(frames[i].ratio, 0.99, 0.02) << i;
      ++coarse;
    }
  EXPECT_GE(coarse, 17);
}

TEST(Pacing, ACoarseOptionNoCheaperKeepsResolution) {
  // As on the 2-core CPU: the coarse levels cost as much per pixel (auto_2px) or twice as much (fastest) as the
  // request's detail, so lowering the resolution is the only way to hold the budget.
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(0.6)}, {Detail::auto_2px, cost_for_ratio(0.6)},
                      {Detail::fastest, 2 * cost_for_ratio(0.6)}};
  dev.error_px = {{Detail::requested, 0.25}, {Detail::auto_2px, 0.3}};
  Pacer pacer;
  const auto frames = run(pacer, dev, 200, kAll);
  EXPECT_EQ(pacer.choice(), Detail::requested);
  int explored = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].plan.explore) {
      ++explored;
      continue;
    }
    EXPECT_EQ(frames[i].plan.detail, Detail::requested) << i;
    if (i >= 10) {
      EXPECT_NEAR(frames[i].ratio, 0.6, 0.02) << i;
    }
  }
  // Only auto_2px was worth measuring (fastest is unbounded and the request holds the budget), ever less often.
  EXPECT_GE(explored, 1);
  EXPECT_LE(explored, 6);
  EXPECT_FALSE(pacer.estimate(Detail::fastest).measured);
}

TEST(Pacing, AFixedLevelIsNeverChangedOnlyItsResolution) {
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(0.5)}, {Detail::auto_2px, cost_for_ratio(0.5) / 10},
                      {Detail::fastest, cost_for_ratio(0.5) / 10}};
  Pacer pacer;
  FrameRequest r;
  r.level = 2;
  const auto frames = run(pacer, dev, 100, allowed_details(r, PacingOptions{}));
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i].plan.detail, Detail::requested) << i;
    EXPECT_FALSE(frames[i].plan.explore) << i;
  }
  EXPECT_NEAR(frames.back().ratio, 0.5, 0.02);
}

TEST(Pacing, ExplorationIsAtMostOneInEveryNFramesAndBacksOff) {
  // A coarse option that always loses is measured at most once in explore_every frames, then ever less often.
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(0.5)}, {Detail::auto_2px, 2 * cost_for_ratio(0.5)}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.5}};
  PacingOptions o;
  Pacer pacer(o);
  const auto frames = run(pacer, dev, 400, DetailSet{true, true, false});
  std::vector<int> at;
  for (int i = 0; i < int(frames.size()); ++i)
    if (frames[i].plan.explore) at.push_back(i);
  ASSERT_GE(at.size(), 2u);
  EXPECT_GE(at[0], o.explore_every);
  for (std::size_t j = 1; j < at.size(); ++j) {
    EXPECT_GE(at[j] - at[j - 1], o.explore_every);
    EXPECT_LE(at[j] - at[j - 1], o.explore_max_interval + 1);
  }
  EXPECT_GT(at.back() - at[at.size() - 2], at[1] - at[0]);  // backed off
  EXPECT_LE(at.size(), 400u / o.explore_max_interval + 4);
  // The exploration frames render at the explored option's own ratio once it is measured: about its budget.
  for (std::size_t j = 1; j < at.size(); ++j) EXPECT_LT(frames[at[j]].render_ms, 1.3 * kBudget) << at[j];
}

TEST(Pacing, TwoOptionsWorthExploringStillGetAtMostOneFrameInN) {
  // Nothing bounded holds the budget: auto_2px and fastest are both worth measuring, and then the request's own
  // detail again; never two exploration frames within explore_every frames.
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, 4 * cost_for_ratio(0.25)}, {Detail::auto_2px, 4 * cost_for_ratio(0.25)},
                      {Detail::fastest, 3 * cost_for_ratio(0.25)}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.4}};
  PacingOptions o;
  Pacer pacer(o);
  const auto frames = run(pacer, dev, 200, kAll);
  std::vector<int> at;
  std::map<Detail, int> explored;
  for (int i = 0; i < int(frames.size()); ++i)
    if (frames[i].plan.explore) {
      at.push_back(i);
      ++explored[frames[i].plan.detail];
    }
  EXPECT_GE(explored[Detail::auto_2px], 1);
  EXPECT_GE(explored[Detail::fastest], 1);
  for (std::size_t j = 1; j < at.size(); ++j) EXPECT_GE(at[j] - at[j - 1], o.explore_every) << at[j];
}

TEST(Pacing, ABoundedOptionReplacesFastestOnceItHoldsTheBudget) {
  // A costly view: only "fastest" holds the budget. Then a view 16x cheaper: the request's detail holds it at
  // ratio 0.6, and a bounded error beats an unbounded one however fast "fastest" is.
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, 16 * cost_for_ratio(0.6)}, {Detail::fastest, 0.25 * cost_for_ratio(0.6)}};
  dev.error_px = {{Detail::requested, 0.0}};
  const DetailSet allowed{true, false, true};
  Pacer pacer;
  run(pacer, dev, 60, allowed);
  ASSERT_EQ(pacer.choice(), Detail::fastest);
  dev.view = 1.0 / 16;
  const auto frames = run(pacer, dev, 20, allowed);
  EXPECT_EQ(pacer.choice(), Detail::requested);
  for (std::size_t i = 2; i < frames.size(); ++i)
    if (!frames[i].plan.explore) {
      EXPECT_EQ(frames[i].plan.detail, Detail::requested) << i;
    }
}

TEST(Pacing, NothingIsExploredWhileTheRequestHoldsTheBudgetAtFullSize) {
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(1.5)}};
  Pacer pacer;
  const auto frames = run(pacer, dev, 100, kAll);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i].plan.detail, Detail::requested) << i;
    EXPECT_FALSE(frames[i].plan.explore) << i;
  }
  EXPECT_DOUBLE_EQ(frames.back().ratio, 1.0);
}

TEST(Pacing, FastestOnlyWhenNoBoundedOptionHoldsTheBudget) {
  // Even the smallest ratio (0.25) takes 4x the budget at the request's detail and at auto_2px: "fastest", 20x
  // cheaper, is explored and rendered, though its error is unbounded.
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, 4 * cost_for_ratio(0.25)}, {Detail::auto_2px, 4 * cost_for_ratio(0.25)},
                      {Detail::fastest, cost_for_ratio(0.25) / 5}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.4}};
  Pacer pacer;
  run(pacer, dev, 80, kAll);
  EXPECT_EQ(pacer.choice(), Detail::fastest);
  const PacePlan next = pacer.plan(kAll, kPixels);
  if (!next.explore) {
    EXPECT_EQ(next.detail, Detail::fastest);
  }
  EXPECT_NEAR(pacer.last_ratio(), 0.25 * std::sqrt(5.0), 0.02);
  // Where the request's detail holds the budget, "fastest" is neither chosen nor ever measured.
  Device held = dev;
  held.ms_per_pixel[Detail::requested] = cost_for_ratio(0.3);
  held.ms_per_pixel[Detail::auto_2px] = cost_for_ratio(0.3);
  Pacer other;
  const auto frames = run(other, held, 200, kAll);
  for (const auto& f : frames) EXPECT_NE(f.plan.detail, Detail::fastest);
  EXPECT_EQ(other.choice(), Detail::requested);
}

TEST(Pacing, TheRatioKeepsItsDampingAndBoundsAcrossASwitch) {
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(0.3)}, {Detail::auto_2px, cost_for_ratio(0.3) / 8}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.2}};
  PacingOptions o;
  Pacer pacer(o);
  const auto frames = run(pacer, dev, 60, DetailSet{true, true, false});
  double last = o.initial_ratio;
  bool switched = false;
  for (const auto& f : frames) {
    EXPECT_GE(f.ratio, o.min_ratio - 1e-9);
    EXPECT_LE(f.ratio, 1.0);
    if (f.plan.explore) continue;  // one frame aside: the choice's ratio goes on from the frame before
    // 1/width of rounding aside, each step within [0.7, 1.25] of the last frame's ratio.
    EXPECT_GE(f.ratio, o.step_down * last - 2.0 / kW);
    EXPECT_LE(f.ratio, o.step_up * last + 2.0 / kW);
    last = f.ratio;
    switched = switched || (f.plan.detail == Detail::auto_2px && !f.plan.explore);
  }
  EXPECT_TRUE(switched);
  EXPECT_EQ(pacer.choice(), Detail::auto_2px);
  EXPECT_NEAR(pacer.last_ratio(), 0.3 * std::sqrt(8.0), 0.02);
}

TEST(Pacing, AnOptionOnlySlightlyBetterDoesNotReplaceTheChoice) {
  // auto_2px is 5% better in error (hysteresis 10%): the request's detail stays.
  const double k0 = cost_for_ratio(0.5);
  // auto_2px's error 0.3 px: it needs ratio r with hypot(0.5,0.3)/r = 0.95 · 0.5/0.5, r = 0.614.
  const double r1 = std::hypot(0.5, 0.3) / 0.95;
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, k0}, {Detail::auto_2px, cost_for_ratio(r1)}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.3}};
  Pacer pacer;
  run(pacer, dev, 100, DetailSet{true, true, false});
  EXPECT_TRUE(pacer.estimate(Detail::auto_2px).measured);
  EXPECT_EQ(pacer.choice(), Detail::requested);
}

TEST(Pacing, ACostlierViewDoesNotMakeAnOptionMeasuredEarlierLookCheap) {
  // auto_2px costs 1.5x the request's detail per pixel at every view. Measured at a cheap view, it must not look
  // cheaper than the request's detail once the view costs 4x as much (it was measured at that cheap view).
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(1.2)}, {Detail::auto_2px, 1.5 * cost_for_ratio(1.2)}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.3}};
  Pacer pacer;
  // Ratio 1 holds the budget at first: nothing is explored. Then a costlier view: the budget binds.
  run(pacer, dev, 20, DetailSet{true, true, false});
  dev.view = 2;
  run(pacer, dev, 40, DetailSet{true, true, false});
  ASSERT_TRUE(pacer.estimate(Detail::auto_2px).measured);
  EXPECT_NEAR(pacer.estimate(Detail::auto_2px).relative_cost, 1.5, 0.01);
  dev.view = 8;
  const auto frames = run(pacer, dev, 60, DetailSet{true, true, false});
  for (std::size_t i = 0; i < frames.size(); ++i)
    if (!frames[i].plan.explore) {
      EXPECT_EQ(frames[i].plan.detail, Detail::requested) << i;
    }
  EXPECT_EQ(pacer.choice(), Detail::requested);
  EXPECT_NEAR(pacer.last_ratio(), 1.2 / std::sqrt(8.0), 0.02);
}

TEST(Pacing, ForgetStartsTheEstimatesAgainButKeepsTheRatio) {
  Device dev;
  dev.ms_per_pixel = {{Detail::requested, cost_for_ratio(0.7)}, {Detail::auto_2px, cost_for_ratio(0.7) / 4}};
  dev.error_px = {{Detail::requested, 0.0}, {Detail::auto_2px, 0.2}};
  Pacer pacer;
  run(pacer, dev, 40, kAll);
  ASSERT_EQ(pacer.choice(), Detail::auto_2px);
  const double ratio = pacer.last_ratio();
  pacer.forget();
  EXPECT_EQ(pacer.choice(), Detail::requested);
  EXPECT_FALSE(pacer.estimate(Detail::auto_2px).measured);
  const PacePlan p = pacer.plan(kAll, kPixels);
  EXPECT_EQ(p.detail, Detail::requested);
  EXPECT_FALSE(p.explore);
  EXPECT_DOUBLE_EQ(p.ratio, ratio);
}

}  // namespace
}  // namespace iso::server
