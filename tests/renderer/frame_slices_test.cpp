// Frames rendered in slices (backend.h, RenderControl::first_tile and slice_end), as the scheduler interleaves
// frames of different clients: whatever the slices, the frame and its counters must be those of one whole
// render, every slice must make progress, and a stop must still land within a slice.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <vector>
#include <string>

#include "iso/cpu_renderer.h"
#include "iso/synthetic.h"
#include "support/frame_expect.h"
#include "support/test_support.h"

namespace iso {
namespace {

using Clock = std::chrono::steady_clock;

/// The sphere view at the level auto-LOD picks per tile (so slices cross tiles of different levels).
FrameRequest sphere_view(int w, int h) {
  FrameRequest r = test::sphere32_view(w, h);
  r.level = kAutoLevel;
  return r;
}

/// Renders `r` slice after slice, each given `slice` of time (zero: one tile each), into `out`; returns the
/// summed stats and the number of slices.
FrameStats render_in_slices(CpuRenderer& cpu, const FrameRequest& r, Frame& out, Clock::duration slice, int& slices) {
  FrameStats total;
  slices = 0;
  RenderControl control;
  do {
    control.slice_end = Clock::now() + slice;
    const FrameStats s = cpu.render(r, out, control);
    EXPECT_GT(s.next_tile, control.first_tile) << "slice " << slices << " made no progress";
    EXPECT_FALSE(s.cancelled);
    add_slice(total, s);
    control.first_tile = s.next_tile;
    ++slices;
  } while (!total.complete() && slices < 100000);
  return total;
}

TEST(FrameSlices, SlicedFramesEqualTheWholeFrameOnEveryPath) {
  auto tree = test::build_tree(make_sphere(32), 3, 2);
  CpuRenderer cpu(tree);
  for (const auto& [name, packets, order] :
       {std::tuple{"packets", true, TraversalOrder::nearest_in_place},
        std::tuple{"one ray at a time", false, TraversalOrder::nearest_in_place},
        std::tuple{"plain stack", false, TraversalOrder::plain_stack}}) {
    cpu.set_traversal_order(order);
    FrameRequest r = sphere_view(83, 61);  // 6 × 4 tiles, the last column and row partial
    r.packets = packets;
    Frame whole, sliced;
    const FrameStats sw = cpu.render(r, whole);
    ASSERT_TRUE(sw.complete());
    ASSERT_GT(sw.hit_pixels, 300u);
    for (auto slice : {Clock::duration::zero(), Clock::duration(std::chrono::microseconds(200))}) {
      sliced = Frame{};
      // Stale pixels from an unrelated frame of the same size must all be overwritten by the slices.
      FrameRequest other = r;
      other.isos = {IsoSurface{40.0}};
      cpu.render(other, sliced);
      int slices = 0;
      const FrameStats ss = render_in_slices(cpu, r, sliced, slice, slices);
      const std::string what = std::string(name) + ", slices of " +
                               std::to_string(std::chrono::duration<double, std::micro>(slice).count()) + " us";
      test::expect_same_frame(whole, sw, sliced, ss, what);
      EXPECT_EQ(ss.tiles_done, sw.tiles_total) << what;
      if (slice == Clock::duration::zero()) EXPECT_GE(slices, 12) << what << ": a zero slice renders about one tile";
      else EXPECT_GE(slices, 1) << what;
    }
  }
}

TEST(FrameSlices, AStopWithinASliceIsReportedAndTheNextTileIsWhereItStopped) {
  auto tree = test::build_tree(make_sphere(32), 3, 2);
  CpuRenderer cpu(tree);
  FrameRequest r = sphere_view(160, 120);
  Frame f;
  RenderControl control;
  std::atomic<bool> cancel{true};
  control.cancel = &cancel;
  control.first_tile = 7;
  const FrameStats s = cpu.render(r, f, control);
  EXPECT_TRUE(s.cancelled);
  EXPECT_FALSE(s.complete());
  EXPECT_EQ(s.next_tile, 7u) << "a stopped slice renders nothing more";
  EXPECT_EQ(s.tiles_done, 0u);
  cancel = false;
  const FrameStats rest = cpu.render(r, f, control);
  EXPECT_TRUE(rest.complete());
  EXPECT_FALSE(rest.cancelled);
  EXPECT_EQ(rest.tiles_done, rest.tiles_total - 7);
}

// A slice costs the tiles it renders, not the frame's remaining ones: a zero-length slice of a 16 MP frame (65 536
// tiles) renders one tile and returns, however many tiles are left after it.
TEST(FrameSlices, ASliceOfAHugeFrameCostsItsOwnTilesOnly) {
  auto tree = test::build_tree(make_sphere(32), 3, 2);
  CpuRenderer cpu(tree);
  FrameRequest r = sphere_view(4096, 4096);
  r.want_normals = false;
  Frame f;
  RenderControl control;
  control.slice_end = Clock::now();
  cpu.render(r, f, control);  // sizes the frame's 48 MiB once
  std::vector<double> ms;
  for (int i = 0; i < 21; ++i) {
    control.first_tile = static_cast<std::size_t>(i) * 100;  // the top rows: empty space, cheap tiles
    control.slice_end = Clock::now();
    const auto t0 = Clock::now();
    const FrameStats s = cpu.render(r, f, control);
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    EXPECT_GE(s.next_tile, control.first_tile + 1);
    EXPECT_LE(s.next_tile, control.first_tile + 64) << "a zero-length slice rendered far more than a tile per thread";
  }
  std::sort(ms.begin(), ms.end());
  std::printf("a zero-length slice of a 16 MP frame: median %.3f ms\n", ms[ms.size() / 2]);
  EXPECT_LT(ms[ms.size() / 2], 1.0) << "a slice walked the frame's remaining 65 000 tiles";
}

}  // namespace
}  // namespace iso
