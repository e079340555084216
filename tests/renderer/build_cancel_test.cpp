// A tree build stops when its cancel flag is set (BuildOptions::cancel): at once when it is set before, and
// within one plane's work when it is set midway, from another thread — the server's shutdown does that.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "iso/render_tree.h"
#include "iso/synthetic.h"
#include "iso/thread_pool.h"

namespace iso {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

TEST(BuildCancel, AFlagSetBeforehandStopsTheBuildAtOnce) {
  std::atomic<bool> cancel{true};
  BuildOptions o;
  o.cancel = &cancel;
  EXPECT_THROW(RenderTree::build(make_sphere(32), o), Cancelled);
}

TEST(BuildCancel, AFlagSetMidwayStopsTheBuildWithinAPlane) {
  const Volume v = make_sphere(160);
  BuildOptions o;
  o.degree = 3;
  // An uncancelled build first: its longest stretch between two progress reports, where only the per-plane
  // check inside the loops can see the flag.
  std::vector<std::pair<std::string, double>> reports;
  auto t0 = Clock::now();
  o.progress = [&](const std::string& stage, double) { reports.emplace_back(stage, ms_since(t0)); };
  RenderTree::build(v, o);
  std::size_t longest = 0;
  for (std::size_t i = 1; i + 1 < reports.size(); ++i)
    if (reports[i + 1].second - reports[i].second > reports[longest + 1].second - reports[longest].second) longest = i;
  const double gap_ms = reports[longest + 1].second - reports[longest].second;
  ASSERT_GT(gap_ms, 20) << "the volume is too small to stop a build between two reports";
  // The same build, cancelled 2 ms into that stretch from another thread.
  std::atomic<bool> cancel{false}, reached{false};
  o.cancel = &cancel;
  std::size_t seen = 0;
  o.progress = [&](const std::string&, double) {
    if (seen++ == longest) reached = true;
  };
  std::thread setter([&] {
    while (!reached) std::this_thread::yield();
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    cancel = true;
  });
  double cancelled_at = 0;
  t0 = Clock::now();
  try {
    RenderTree::build(v, o);
    ADD_FAILURE() << "the build was not stopped";
  } catch (const Cancelled&) {
    cancelled_at = ms_since(t0);
  }
  setter.join();
  const double stretch_start = reports[longest].second;
  std::printf("build: stretch '%s' %.0f ms from %.0f ms; stopped at %.0f ms\n", reports[longest].first.c_str(),
              gap_ms, stretch_start, cancelled_at);
  EXPECT_LT(cancelled_at, stretch_start + 2 + 0.5 * gap_ms) << "the build ran on to the next stage's report";
  // The pool is usable afterwards.
  o.cancel = nullptr;
  o.progress = nullptr;
  EXPECT_NO_THROW(RenderTree::build(make_sphere(16), o));
}

}  // namespace
}  // namespace iso
