// Colouring by a second dataset on the same grid (FrameRequest::second_tree): each hit shows the second field
// at the hit point, on surfaces and caps, and picks report it; grids that differ are refused.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "iso/cpu_renderer.h"
#include "iso/pick.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

constexpr int kN = 40;
constexpr double kC = 0.5 * (kN - 1);

/// The ramp 0.5·i + 2·j − k + 60 over the sphere's grid: reproduced exactly by every degree, so its value at a
/// hit is known in closed form.
double ramp(double i, double j, double k) { return 0.5 * i + 2.0 * j - 1.0 * k + 60.0; }

FrameRequest sphere_view() {
  FrameRequest r;
  r.isos = {IsoSurface{14.0 * 14.0}};
  r.inside = Inside::below;
  r.camera.eye = {kC + 60, kC - 75, kC + 35};
  r.camera.target = {kC, kC, kC};
  r.camera.up = {0, 0, 1};
  r.camera.fovy_deg = 30;
  r.camera.width = 96;
  r.camera.height = 80;
  r.want_depth = true;
  r.want_normals = true;
  return r;
}

TEST(SecondDataset, EachHitShowsTheSecondFieldAtItsPoint) {
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  const auto second = test::build_tree(make_ramp(kN, kN, kN, 0.5, 2.0, -1.0, 60.0), 3, 0);
  CpuRenderer renderer(tree);
  FrameRequest r = sphere_view();
  // A cut through part of the sphere, so that some pixels are caps: they show the second field at the cut, by
  // the same rule; the others are the surface.
  r.clip = {ClipPlane{{1, 0, 0}, kC + 6, true}};
  r.second_tree = second;
  r.color.by = ColorBy::second_dataset;
  r.color.map = Colormap::grey;
  r.color.auto_range = false;
  r.color.lo = 0;
  r.color.hi = 160;
  Frame f;
  renderer.render(r, f);
  // The expected pixel: grey(ramp at e + s·dir) through the headlight shading of raycast.h (two-sided
  // Blinn-Phong: ambient 0.12, diffuse 0.78, specular 0.3, shininess 40, opaque).
  const CameraFrame<double> cam = make_frame<double>(r.camera);
  int hits = 0, caps = 0, worst = 0;
  for (int py = 0; py < r.camera.height; ++py)
    for (int px = 0; px < r.camera.width; ++px) {
      const std::size_t p = static_cast<std::size_t>(py) * r.camera.width + px;
      if (!std::isfinite(f.depth[p])) continue;
      ++hits;
      caps += f.normals[3 * p] == 1.0f ? 1 : 0;  // the plane's normal, exactly
      const Ray<double> ray = pixel_ray(cam, double(px), double(py));
      const Vec3<double> q = ray.origin + ray.dir * double(f.depth[p]);
      const double g = 0.08 + 0.92 * std::clamp((ramp(q.x, q.y, q.z) - 0.0) / 160.0, 0.0, 1.0);
      const double ndl = std::abs(f.normals[3 * p] * ray.dir.x + f.normals[3 * p + 1] * ray.dir.y +
                                  f.normals[3 * p + 2] * ray.dir.z);
      const double c = std::min(1.0, g * (0.12 + 0.78 * ndl) + 0.3 * std::pow(ndl, 40));
      const int expected = static_cast<int>(c * 255 + 0.5);
      for (int ch = 0; ch < 3; ++ch) worst = std::max(worst, std::abs(int(f.rgb[3 * p + ch]) - expected));
    }
  EXPECT_GT(hits, 1000);
  EXPECT_GT(caps, 200);
  EXPECT_GT(hits - caps, 500);
  EXPECT_LE(worst, 1) << "a pixel's colour is not the second field at its hit";
}

TEST(SecondDataset, CapsShowTheSecondFieldToo) {
  // The same volume as its own second dataset: colouring by it must equal colouring by value, caps included
  // (a cap by value shows the field at the cut; by second dataset, the second field there), and the range
  // and map follow the request in both.
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  CpuRenderer renderer(tree);
  FrameRequest by_value = sphere_view();
  by_value.clip = {ClipPlane{{1, -1, 0.5}, 0.2 * kC, true}};
  by_value.color.by = ColorBy::value;
  by_value.color.auto_range = false;
  by_value.color.lo = 0;
  by_value.color.hi = 400;
  FrameRequest by_second = by_value;
  by_second.color.by = ColorBy::second_dataset;
  by_second.second_tree = tree;
  Frame a, b;
  renderer.render(by_value, a);
  renderer.render(by_second, b);
  int worst = 0, caps = 0;
  for (std::size_t p = 0; p < a.depth.size(); ++p) {
    caps += a.normals[3 * p + 2] != 0 && std::abs(a.normals[3 * p] + a.normals[3 * p + 1]) < 1e-6 ? 1 : 0;
    for (int ch = 0; ch < 3; ++ch) worst = std::max(worst, std::abs(int(a.rgb[3 * p + ch]) - int(b.rgb[3 * p + ch])));
  }
  EXPECT_GT(caps, 200);  // the cut's normal (1,−1,0.5)/1.5: x = −y
  // Surface hits: the second field there is the isovalue up to the root's tolerance; caps: the same field.
  EXPECT_LE(worst, 1);
  EXPECT_EQ(a.depth, b.depth);
}

TEST(SecondDataset, PickReportsTheSecondFieldAndGridsMustAgree) {
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  FrameRequest r = sphere_view();
  r.second_tree = test::build_tree(make_ramp(kN, kN, kN, 0.5, 2.0, -1.0, 60.0), 2, 0);
  const PickHit h = pick_pixel(*tree, r, 48, 40);
  ASSERT_TRUE(h.hit);
  ASSERT_TRUE(h.has_second);
  EXPECT_NEAR(h.second_value, ramp(h.voxel[0], h.voxel[1], h.voxel[2]), 1e-4);
  r.second_tree = test::build_tree(make_ramp(kN, kN, kN + 1, 0.5, 2.0, -1.0, 60.0), 3, 0);
  EXPECT_THROW(pick_pixel(*tree, r, 48, 40), std::invalid_argument);
  r.second_tree = nullptr;
  r.color.by = ColorBy::second_dataset;
  EXPECT_THROW(pick_pixel(*tree, r, 48, 40), std::invalid_argument);
}

}  // namespace
}  // namespace iso
