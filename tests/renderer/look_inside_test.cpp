// Clip planes, crop box and caps against analytic answers: a sphere cut by a plane (the cap's depth is the
// plane's, its boundary the circle of the right radius, no hole or seam pixel), the grazing plane, packets
// against single rays, picks on caps, and the frames without clipping unchanged.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "iso/cpu_renderer.h"
#include "iso/pick.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

constexpr int kN = 48;
constexpr double kC = 0.5 * (kN - 1);  // make_sphere's centre, voxels (spacing 1)
constexpr double kR = 16.0;            // isosurface q = R² of q = |x − c|²

/// Looking at the sphere along +y from y = −150: the plane y = c + y0 with the near part removed (normal −y,
/// keeping y ≥ c + y0, i.e. −y ≤ −(c + y0)).
FrameRequest cut_view(double y0, Precision precision, bool packets) {
  FrameRequest r;
  r.isos = {IsoSurface{kR * kR}};
  r.inside = Inside::below;  // q = |x − c|² is below R² inside the sphere
  r.camera.eye = {kC + 0.37, -150.0, kC - 0.21};  // off the grid's symmetry planes
  r.camera.target = {kC + 0.37, kC, kC - 0.21};
  r.camera.up = {0, 0, 1};
  r.camera.fovy_deg = 18;
  r.camera.width = 120;
  r.camera.height = 110;
  r.precision = precision;
  r.packets = packets;
  r.want_depth = true;
  r.want_normals = true;
  r.clip = {ClipPlane{{0, -1, 0}, -(kC + y0), true}};
  return r;
}

struct CutCheck {
  int cap_pixels = 0, outside_pixels = 0, bad_inside = 0, bad_outside = 0;
  double worst_rel = 0;
};

/// Per pixel: where the ray meets the plane, inside the analytic circle (radius √(R² − y0²), with a margin of
/// `margin` voxels) the first hit must be the cap: the plane's normal (0, −1, 0) exactly, at the plane's depth
/// (relative `tol`); outside it, no cap. (Depth alone cannot tell: near a grazing plane the sphere's own hits
/// lie within 1e-7 of the plane's depth.) `first(px, py, depth, cap)` reports a pixel's first hit.
template <class FirstHit>
CutCheck check_cut(const FrameRequest& r, double y0, double tol, double margin, int stride, FirstHit first) {
  const CameraFrame<double> cam = make_frame<double>(r.camera);
  const double rho2 = kR * kR - y0 * y0;
  CutCheck out;
  for (int py = 0; py < r.camera.height; py += stride)
    for (int px = 0; px < r.camera.width; px += stride) {
      const Ray<double> ray = pixel_ray(cam, double(px), double(py));
      const double s = (kC + y0 - ray.origin.y) / ray.dir.y;
      const Vec3<double> q = ray.origin + ray.dir * s;
      const double d = std::hypot(q.x - kC, q.z - kC);
      double depth = 0;
      bool cap = false;
      first(px, py, depth, cap);
      const double rel = std::abs(depth - s) / s;
      const bool on_cap = cap && rel <= tol;
      if (rho2 > 0 && d < std::sqrt(rho2) - margin) {
        ++out.cap_pixels;
        if (std::isfinite(rel)) out.worst_rel = std::max(out.worst_rel, rel);
        if (!on_cap) ++out.bad_inside;  // a hole (no hit) or a seam (a surface hit behind)
      } else if (d > std::sqrt(std::max(rho2, 0.0)) + margin && q.x > margin && q.x < kN - 1 - margin &&
                 q.z > margin && q.z < kN - 1 - margin) {  // outside the circle, inside the domain box
        ++out.outside_pixels;
        if (on_cap) ++out.bad_outside;  // a cap drawn outside the solid
      }
    }
  return out;
}

/// check_cut on a float frame's depth and normals.
CutCheck check_frame(const FrameRequest& r, const Frame& f, double y0, double tol, double margin) {
  return check_cut(r, y0, tol, margin, 1, [&](int px, int py, double& depth, bool& cap) {
    const std::size_t p = static_cast<std::size_t>(py) * static_cast<std::size_t>(r.camera.width) + static_cast<std::size_t>(px);
    depth = f.depth[p];
    cap = f.normals[3 * p] == 0.0f && f.normals[3 * p + 1] == -1.0f && f.normals[3 * p + 2] == 0.0f;
  });
}

/// check_cut on double-precision rays (the pick's, every `stride`-th pixel): the frame's depth buffer is float.
CutCheck check_picks(const RenderTree& tree, const FrameRequest& r, double y0, double tol, double margin, int stride) {
  return check_cut(r, y0, tol, margin, stride, [&](int px, int py, double& depth, bool& cap) {
    const PickHit h = pick_pixel(tree, r, px, py);
    depth = h.hit ? h.depth : std::numeric_limits<double>::infinity();
    cap = h.hit && h.cap;
  });
}

class SphereCut : public ::testing::TestWithParam<int> {};  // degree

TEST_P(SphereCut, CapIsThePlaneInsideTheCircleOnlyFloatAndDouble) {
  const auto tree = test::build_tree(make_sphere(kN), GetParam(), 1);
  CpuRenderer renderer(tree);
  for (double y0 : {0.0, 7.3, -11.0}) {
    SCOPED_TRACE("y0 " + std::to_string(y0));
    // Float frames: depth within 1e-5 relative. The margin (a hundredth of a voxel) is where the two sides meet
    // and the spline's own rounding decides.
    const FrameRequest r = cut_view(y0, Precision::f32, true);
    Frame f;
    renderer.render(r, f);
    const CutCheck c = check_frame(r, f, y0, 1e-5, 1e-2);
    EXPECT_GT(c.cap_pixels, 1000);
    EXPECT_GT(c.outside_pixels, 1000);
    EXPECT_EQ(c.bad_inside, 0) << "worst relative depth error " << c.worst_rel;
    EXPECT_EQ(c.bad_outside, 0);
    // Double rays: within 1e-10 relative.
    const CutCheck d = check_picks(*tree, cut_view(y0, Precision::f64, true), y0, 1e-10, 1e-2, 3);
    EXPECT_GT(d.cap_pixels, 100);
    EXPECT_EQ(d.bad_inside, 0) << "worst relative depth error " << d.worst_rel;
    EXPECT_EQ(d.bad_outside, 0);
  }
}

TEST_P(SphereCut, GrazingPlaneDrawsOnlyTheTinyDiskOrNothing) {
  const auto tree = test::build_tree(make_sphere(kN), GetParam(), 1);
  CpuRenderer renderer(tree);
  for (double y0 : {kR - 1e-6, kR + 1e-6, -(kR - 1e-6)}) {
    const FrameRequest r = cut_view(y0, Precision::f32, true);
    Frame f;
    renderer.render(r, f);
    const CutCheck c = check_frame(r, f, y0, 1e-5, 1e-2);
    SCOPED_TRACE("y0 " + std::to_string(y0));
    EXPECT_EQ(c.bad_inside, 0);
    EXPECT_EQ(c.bad_outside, 0);
    if (y0 > 0) {
      // Tangent (or past it) on the far side: nothing of the sphere is kept but a sliver of 0.006 voxels.
      int hits = 0;
      for (float d : f.depth) hits += std::isfinite(d) ? 1 : 0;
      EXPECT_LE(hits, 1);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Degrees, SphereCut, ::testing::Values(2, 3));

TEST(SphereCutPaths, PacketsAndSingleRaysAgreeBitForBit) {
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  CpuRenderer renderer(tree);
  FrameRequest a = cut_view(3.0, Precision::f32, true), b = cut_view(3.0, Precision::f32, false);
  a.crop = b.crop = CropBox{true, {kC - 12, 0, 0}, {kC + 9.5, 60, 60}, true};
  a.clip.push_back(ClipPlane{{1, 1, 1}, 1.2 * kC * std::sqrt(3.0), false});
  b.clip = a.clip;
  a.color.by = b.color.by = ColorBy::mean_curvature;
  Frame fa, fb;
  renderer.render(a, fa);
  renderer.render(b, fb);
  EXPECT_EQ(fa.rgb, fb.rgb);
  EXPECT_EQ(fa.depth, fb.depth);
  EXPECT_EQ(fa.normals, fb.normals);
}

TEST(SphereCutPaths, CropFaceCapsLikeAPlane) {
  // The crop box's face y = c + y0 removes what the plane did: the same cap.
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  CpuRenderer renderer(tree);
  const double y0 = 5.0;
  FrameRequest r = cut_view(y0, Precision::f32, true);
  r.clip.clear();
  r.crop = CropBox{true, {-1, kC + y0, -1}, {kN, kN, kN}, true};
  Frame f;
  renderer.render(r, f);
  const CutCheck c = check_frame(r, f, y0, 1e-5, 1e-2);
  EXPECT_GT(c.cap_pixels, 1000);
  EXPECT_EQ(c.bad_inside, 0);
  EXPECT_EQ(c.bad_outside, 0);
  // Caps off: the sphere is hollow, the ray goes on to the far inner wall.
  r.crop.cap = false;
  renderer.render(r, f);
  const CutCheck hollow = check_frame(r, f, y0, 1e-5, 1e-2);
  EXPECT_EQ(hollow.bad_inside, hollow.cap_pixels);
}

TEST(SphereCutPaths, InsideAboveCapsTheOtherSide) {
  // With the solid declared above R² (the outside of the sphere), the cut caps where the ray enters outside the
  // ball, never inside it.
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  CpuRenderer renderer(tree);
  FrameRequest r = cut_view(0.0, Precision::f32, true);
  r.inside = Inside::above;
  Frame f;
  renderer.render(r, f);
  const CutCheck c = check_frame(r, f, 0.0, 1e-5, 1e-2);
  EXPECT_EQ(c.bad_inside, c.cap_pixels);  // no cap inside the circle
  EXPECT_GT(c.outside_pixels, 1000);
  EXPECT_EQ(c.bad_outside, c.outside_pixels) << "every pixel outside the circle (in the box) is on the cap";
}

TEST(SphereCutPaths, PickOnACapReportsThePlane) {
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  const FrameRequest r = cut_view(2.0, Precision::f32, true);
  const PickHit h = pick_pixel(*tree, r, r.camera.width / 2, r.camera.height / 2);
  ASSERT_TRUE(h.hit);
  EXPECT_TRUE(h.cap);
  EXPECT_FALSE(h.has_curvature);
  EXPECT_NEAR(h.world[1], kC + 2.0, 1e-9);
  EXPECT_DOUBLE_EQ(h.normal[1], -1.0);
  EXPECT_LT(h.value, kR * kR);
  FrameRequest open = r;
  open.clip.clear();
  const PickHit s = pick_pixel(*tree, open, r.camera.width / 2, r.camera.height / 2);
  ASSERT_TRUE(s.hit);
  EXPECT_FALSE(s.cap);
  EXPECT_TRUE(s.has_curvature);
}

TEST(SphereCutPaths, ClippingOffLeavesTheFrameAsItWas) {
  // An empty plane list and a disabled crop box take no branch of the clip code: the same frame as a request
  // that never heard of them, and a crop box equal to the domain draws no cap on its faces.
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  CpuRenderer renderer(tree);
  FrameRequest plain = cut_view(0.0, Precision::f32, true);
  plain.clip.clear();
  FrameRequest boxed = plain;
  boxed.crop = CropBox{true, {0, 0, 0}, {kN - 1.0, kN - 1.0, kN - 1.0}, true};
  Frame a, b;
  renderer.render(plain, a);
  renderer.render(boxed, b);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(a.depth, b.depth);
}

TEST(SphereCutPaths, TranslucentCapsCompositeOverWhatLiesBehind) {
  // Skin over bone, as nested spheres: an outer surface at r = 16 (opacity 0.35) around an opaque inner one at
  // r = 8. A cut through the centre: where it meets the inner ball, the innermost enclosing surface is the
  // opaque one and the cap is opaque; in the annulus, the cap takes the outer surface's 0.35 and what lies
  // behind it shows through: front-to-back compositing makes that pixel 0.35·(the opaque cap) + 0.65·(the
  // same ray with the cap off), within 8-bit rounding.
  const auto tree = test::build_tree(make_sphere(kN), 3, 1);
  CpuRenderer renderer(tree);
  FrameRequest r = cut_view(0.0, Precision::f32, true);
  r.isos = {IsoSurface{kR * kR, {0.9, 0.75, 0.65}, 0.35}, IsoSurface{8.0 * 8.0, {1, 1, 1}, 1.0}};
  FrameRequest opaque = r, open = r;
  opaque.isos[0].opacity = 1.0;
  open.clip[0].cap = false;
  Frame f, fo, fn;
  renderer.render(r, f);
  renderer.render(opaque, fo);
  renderer.render(open, fn);
  const CameraFrame<double> cam = make_frame<double>(r.camera);
  int annulus = 0, disk = 0, worst = 0;
  for (int py = 0; py < r.camera.height; ++py)
    for (int px = 0; px < r.camera.width; ++px) {
      const Ray<double> ray = pixel_ray(cam, double(px), double(py));
      const Vec3<double> q = ray.origin + ray.dir * ((kC - ray.origin.y) / ray.dir.y);
      const double d = std::hypot(q.x - kC, q.z - kC);
      const std::size_t p = static_cast<std::size_t>(py) * r.camera.width + px;
      if (d < 7.9) {
        ++disk;  // opaque cap: the outer surface's opacity plays no part
        for (int ch = 0; ch < 3; ++ch) worst = std::max(worst, std::abs(int(f.rgb[3 * p + ch]) - int(fo.rgb[3 * p + ch])));
      } else if (d > 8.1 && d < kR - 0.1) {
        ++annulus;
        EXPECT_EQ(f.depth[p], fo.depth[p]);  // the first hit is the translucent cap, at the plane
        for (int ch = 0; ch < 3; ++ch) {
          const double expected = 0.35 * fo.rgb[3 * p + ch] + 0.65 * fn.rgb[3 * p + ch];
          worst = std::max(worst, static_cast<int>(std::ceil(std::abs(f.rgb[3 * p + ch] - expected) - 1e-9)));
        }
      }
    }
  EXPECT_GT(disk, 300);
  EXPECT_GT(annulus, 1000);
  EXPECT_LE(worst, 1);
}

TEST(LookInsideValidation, BadPlanesBoxesAndColouringsAreRefused) {
  const auto tree = test::build_tree(make_sphere(16), 1, 0);
  FrameRequest r = test::sphere32_view(8, 8);
  r.clip = {ClipPlane{{0, 0, 0}, 1, true}};
  EXPECT_THROW(validate_request(r, *tree), std::invalid_argument);
  r.clip = std::vector<ClipPlane>(7, ClipPlane{});
  EXPECT_THROW(validate_request(r, *tree), std::invalid_argument);
  r.clip.clear();
  r.crop = CropBox{true, {5, 0, 0}, {4, 1, 1}, true};
  EXPECT_THROW(validate_request(r, *tree), std::invalid_argument);
  r.crop.enabled = false;
  r.color.by = ColorBy::mean_curvature;
  try {
    validate_request(r, *tree);
    FAIL() << "curvature at degree 1 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("degree 2 or 3"), std::string::npos) << e.what();
  }
  r.color.by = ColorBy::value;
  r.color.auto_range = false;
  r.color.lo = r.color.hi = 3;
  EXPECT_THROW(validate_request(r, *tree), std::invalid_argument);
}

}  // namespace
}  // namespace iso
