// The frame cost estimate and its refusal (admission.h).
#include "iso/server/admission.h"

#include <gtest/gtest.h>

#include <limits>

namespace iso::server {
namespace {

FrameRequest request(int w, int h) {
  FrameRequest r;
  r.camera.width = w;
  r.camera.height = h;
  return r;
}

TEST(Admission, CostIsPixelsTimesSamplesPerRayDoubledInDouble) {
  const std::array<int, 3> dims{49, 49, 49};  // a diagonal of sqrt(3)·48 = 83.1 voxels
  FrameRequest r = request(640, 480);
  FrameCost c = estimate_frame_cost(r, dims);
  EXPECT_DOUBLE_EQ(c.total, 640.0 * 480.0) << "culling on: one sample per ray";
  EXPECT_EQ(c.field, "width");
  r.culling = false;
  c = estimate_frame_cost(r, dims);
  EXPECT_NEAR(c.samples_per_ray, 83.14, 0.01) << "culling off: every cell the ray crosses";
  EXPECT_EQ(c.field, "culling");
  r.roots = RootMethod::march;
  r.march_step_voxels = 1.0 / 64;
  c = estimate_frame_cost(r, dims);
  EXPECT_NEAR(c.samples_per_ray, 83.14 * 64, 1.0);
  EXPECT_EQ(c.field, "march_step");
  r.precision = Precision::f64;
  const FrameCost d = estimate_frame_cost(r, dims);
  EXPECT_DOUBLE_EQ(d.total, 2 * c.total);
  // The request that held a 2-core server for 26.7 s (march 0.001, double, no culling, 640×480) is counted at
  // the finest step a client may ask for, and is over the default limit even so at 1080p.
  r.march_step_voxels = 0.001;
  EXPECT_DOUBLE_EQ(estimate_frame_cost(r, dims).total, d.total);
  FrameRequest big = r;
  big.camera.width = 1920;
  big.camera.height = 1080;
  EXPECT_GT(estimate_frame_cost(big, dims).total, 1e10);
}

// The error-bounded auto level may start a tile log2(lod_bias) levels above its footprint's (at most the tree's
// coarse levels) and refine each ray through them: × (1 + 3 per level). The default bias 1 (the protocol's
// default request), "fastest" (no refinement) and fixed levels × 1.
TEST(Admission, TheAutoLevelCountsTheLevelsItMayRefineThrough) {
  const std::array<int, 3> dims{128, 128, 128};
  FrameRequest r = request(512, 384);
  const double level0 = estimate_frame_cost(r, dims, 5).total;
  r.level = kAutoLevel;
  r.lod_pixels = 1e-9;
  EXPECT_DOUBLE_EQ(estimate_frame_cost(r, dims, 5).total, level0) << "lod_bias 1: the footprint's level";
  r.lod_bias = 2;
  EXPECT_DOUBLE_EQ(estimate_frame_cost(r, dims, 5).total, 4 * level0) << "lod_bias 2: one level";
  r.lod_bias = 4;
  EXPECT_DOUBLE_EQ(estimate_frame_cost(r, dims, 5).total, 7 * level0) << "lod_bias 4: two levels";
  r.lod_bias = 100;
  const FrameCost c = estimate_frame_cost(r, dims, 5);
  EXPECT_DOUBLE_EQ(c.total, 13 * level0) << "lod_bias 100: all four coarse levels";
  EXPECT_NE(describe_refusal(r, c, level0).find("x 13 for the auto level's refinements"), std::string::npos)
      << describe_refusal(r, c, level0);
  EXPECT_DOUBLE_EQ(estimate_frame_cost(r, dims, 1).total, level0) << "a tree of one level: nothing to refine";
  r.lod_pixels = std::numeric_limits<double>::infinity();
  EXPECT_DOUBLE_EQ(estimate_frame_cost(r, dims, 5).total, level0) << "fastest: no refinement";
  r.level = 2;
  r.lod_pixels = 0.5;
  EXPECT_DOUBLE_EQ(estimate_frame_cost(r, dims, 5).total, level0) << "a fixed level";
}

TEST(Admission, TheRefusalNamesTheLimitAndWhatToChange) {
  FrameRequest r = request(4096, 4096);
  r.roots = RootMethod::march;
  r.march_step_voxels = 1.0 / 64;
  r.precision = Precision::f64;
  const FrameCost c = estimate_frame_cost(r, {256, 256, 256});
  const std::string text = describe_refusal(r, c, 1e10);
  EXPECT_NE(text.find("--max-frame-cost"), std::string::npos) << text;
  EXPECT_NE(text.find("4096x4096"), std::string::npos) << text;
  EXPECT_NE(text.find("x 2 for double"), std::string::npos) << text;
  EXPECT_NE(text.find("march_step"), std::string::npos) << text;
}

}  // namespace
}  // namespace iso::server
