// The error-bounded auto level (FrameRequest::lod_pixels, raycast.h's trace_ray_lod) against level 0: no hit of
// level 0 is lost (holes), the hits it keeps at coarse levels are within the pixel budget of level 0's surface
// as the depth maps measure it, the frame's reported error (FrameStats::lod) is within the budget and adds up,
// and a thin structure that the coarse levels alone lose is found.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "iso/cpu_renderer.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Comparison {
  std::size_t reference_hits = 0, holes = 0, false_hits = 0, over_budget = 0, both = 0;
  double worst_px = 0;
};

// Per pixel, the auto frame's surface against level 0's: its depth difference along the ray, times the cosine
// between the ray and level 0's normal (the displacement across the surface), over a pixel at that depth.
Comparison compare(const FrameRequest& r, const Frame& exact, const Frame& lod, double budget_px) {
  Comparison c;
  const CameraFrame<double> cam = make_frame<double>(r.camera);
  const double pixel_per_dist = 2.0 * std::tan(r.camera.fovy_deg * kPi / 360.0) / r.camera.height;
  for (int y = 0; y < r.camera.height; ++y)
    for (int x = 0; x < r.camera.width; ++x) {
      const std::size_t p = static_cast<std::size_t>(y) * r.camera.width + x;
      const bool he = std::isfinite(exact.depth[p]), hl = std::isfinite(lod.depth[p]);
      c.reference_hits += he;
      if (he && !hl) ++c.holes;
      if (!he && hl) ++c.false_hits;
      if (!(he && hl)) continue;
      ++c.both;
      const Ray<double> ray = pixel_ray(cam, double(x), double(y));
      const Vec3<double> n{exact.normals[3 * p], exact.normals[3 * p + 1], exact.normals[3 * p + 2]};
      const double across = std::fabs(lod.depth[p] - exact.depth[p]) * std::fabs(dot(ray.dir, n));
      const double cos_theta = dot(ray.dir, cam.f);
      const double px = across / (exact.depth[p] * pixel_per_dist * cos_theta * cos_theta);
      c.worst_px = std::max(c.worst_px, px);
      if (px > budget_px) ++c.over_budget;
    }
  return c;
}

FrameRequest view_of(int n, double iso, double budget) {
  FrameRequest r;
  r.isos = {IsoSurface{iso}};
  r.camera.fovy_deg = 30;
  r.camera.width = 200;
  r.camera.height = 150;
  const double c = 0.5 * (n - 1);
  r.camera.eye = {c + 1.2 * n, c - 2.2 * n, c + 0.9 * n};
  r.camera.target = {c, c, c};
  r.camera.up = {0, 0, 1};
  r.level = kAutoLevel;
  r.lod_bias = 16;  // start coarse: the budget, not the footprint, decides
  r.lod_pixels = budget;
  r.want_depth = true;
  r.want_normals = true;
  return r;
}

struct Outcome {
  Comparison cmp;
  FrameStats stats;
};

Outcome render_against_level0(const std::shared_ptr<const RenderTree>& tree, FrameRequest r) {
  CpuRenderer renderer(tree);
  FrameRequest exact = r;
  exact.level = 0;
  Frame fe, fl;
  renderer.render(exact, fe);
  Outcome o;
  o.stats = renderer.render(r, fl);
  o.cmp = compare(r, fe, fl, r.lod_pixels);
  return o;
}

std::size_t sum(const std::array<std::uint64_t, 16>& a) {
  std::size_t n = 0;
  for (auto v : a) n += v;
  return n;
}

// Smooth synthetic fields at degree 3, seen whole, from a start level coarser than the footprint's.
TEST(LodBudget, NoHolesAndHitsWithinTheBudgetOfLevel0) {
  for (const char* name : {"sphere", "torus", "marschner-lobb"}) {
    const Volume v = make_synthetic(name, 64);
    auto tree = test::build_tree(v, 3, 3);
    const auto range = tree->value_range();
    const double iso = 0.5 * (range[0] + range[1]);
    for (double budget : {0.5, 2.0}) {
      const std::string what = std::string(name) + " at " + std::to_string(budget) + " px";
      const Outcome o = render_against_level0(tree, view_of(64, iso, budget));
      ASSERT_GT(o.cmp.reference_hits, 3000u) << what;
      EXPECT_EQ(o.cmp.holes, 0u) << what << ": level 0 hits that the auto level lost";
      // What differs by more than the budget is at silhouettes (a grazing coarse hit beside level 0's edge), a
      // band about as wide as the budget: measured 0-0.12% of the hit pixels at 0.5 px, 0.6-0.8% at 2 px.
      EXPECT_LE(o.cmp.over_budget + o.cmp.false_hits, o.cmp.reference_hits * std::max(1.0, budget) / 200) << what;
      // The report: every hit pixel counted once by level and by error, none beyond the budget.
      EXPECT_EQ(sum(o.stats.lod.level_pixels), o.stats.hit_pixels) << what;
      EXPECT_EQ(sum(o.stats.lod.bins), o.stats.hit_pixels) << what;
      EXPECT_LE(o.stats.lod.max_px, budget) << what;
      EXPECT_LE(o.stats.lod.quantile_px(0.99), o.stats.lod.max_px) << what;
    }
  }
  // The smooth sphere keeps most of its hits at coarse levels within half a pixel.
  auto tree = test::build_tree(make_synthetic("sphere", 64), 3, 3);
  const Outcome o = render_against_level0(tree, view_of(64, 0.5 * (tree->value_range()[0] + tree->value_range()[1]), 0.5));
  EXPECT_GT(o.stats.lod.level_pixels[1] + o.stats.lod.level_pixels[2], o.stats.hit_pixels / 3);
  EXPECT_GT(o.stats.lod.max_px, 0.0);
}

// A plate one voxel thick: the coarse levels smooth it below the isovalue, so their own frames lose it, but the
// widened traversal sends each ray through it down to the level that has it.
TEST(LodBudget, AThinPlateTheCoarseLevelsLoseIsFound) {
  const int n = 48;
  Volume v;
  v.dims = {n, n, n};
  v.samples.assign(v.voxel_count(), 0.0f);
  for (int z = 4; z < n - 4; ++z)
    for (int y = 4; y < n - 4; ++y) v.samples[static_cast<std::size_t>(24) + static_cast<std::size_t>(n) * (y + static_cast<std::size_t>(n) * z)] = 100.0f;
  auto tree = test::build_tree(v, 3, 3);
  FrameRequest r = view_of(n, 50.0, 0.5);
  r.camera.eye = {23.5 + 90, 23.5 - 40, 23.5 + 20};  // at the plate's face, obliquely
  CpuRenderer renderer(tree);
  FrameRequest coarse = r;
  coarse.level = 2;
  Frame fc;
  renderer.render(coarse, fc);
  const Outcome o = render_against_level0(tree, r);
  const Comparison lost = compare(r, [&] {
    Frame f0;
    FrameRequest e = r;
    e.level = 0;
    renderer.render(e, f0);
    return f0;
  }(), fc, 0.5);
  ASSERT_GT(o.cmp.reference_hits, 2000u);
  EXPECT_GT(lost.holes, o.cmp.reference_hits / 2) << "level 2 alone should lose most of the plate";
  EXPECT_EQ(o.cmp.holes, 0u);
  EXPECT_EQ(sum(o.stats.lod.level_pixels), o.stats.hit_pixels);
}

// "fastest" (lod_pixels +inf) is the start level as it is: the same frame as that fixed level.
TEST(LodBudget, FastestIsTheStartLevelAsItIs) {
  auto tree = test::build_tree(make_synthetic("torus", 64), 3, 3);
  FrameRequest r = view_of(64, 0.5 * (tree->value_range()[0] + tree->value_range()[1]), HUGE_VAL);
  r.camera.orthographic = true;
  r.camera.ortho_height = 150;  // one voxel per pixel: bias 16 → level 3 in every tile
  CpuRenderer renderer(tree);
  Frame fa, ff;
  const FrameStats sa = renderer.render(r, fa);
  ASSERT_EQ(sa.level_min, 3);
  ASSERT_EQ(sa.level_max, 3);
  FrameRequest fixed = r;
  fixed.level = 3;
  renderer.render(fixed, ff);
  EXPECT_TRUE(fa.depth == ff.depth);
  EXPECT_EQ(sa.lod.level_pixels[3], sa.hit_pixels);
}

}  // namespace
}  // namespace iso
