#pragma once
/// Two frames and their counters, expected identical bit for bit (gtest EXPECTs naming `what`): for the suites that
/// render one request along two paths that must agree (packets and one ray at a time, the CPU's and the GPU's
/// traversal order).
#include <gtest/gtest.h>

#include <string>

#include "iso/frame.h"

namespace iso::test {

inline void expect_same_frame(const Frame& a, const FrameStats& sa, const Frame& b, const FrameStats& sb,
                              const std::string& what) {
  EXPECT_EQ(a.rgb, b.rgb) << what;
  EXPECT_EQ(a.depth, b.depth) << what;
  EXPECT_EQ(a.normals, b.normals) << what;
  EXPECT_EQ(sa.hit_pixels, sb.hit_pixels) << what;
  EXPECT_EQ(sa.nodes, sb.nodes) << what;
  EXPECT_EQ(sa.cells, sb.cells) << what;
  EXPECT_EQ(sa.polys, sb.polys) << what;
  EXPECT_EQ(sa.roots, sb.roots) << what;
  EXPECT_EQ(sa.level_min, sb.level_min) << what;
  EXPECT_EQ(sa.level_max, sb.level_max) << what;
}

}  // namespace iso::test
