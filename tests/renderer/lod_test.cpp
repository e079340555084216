// Automatic level of detail's start level: CpuRenderer::auto_level picks the coarsest level whose cell (2^j of the
// finest spacing) stays below lod_bias × the pixel footprint, clamped to the tree's levels; a kAutoLevel frame
// applies it per tile and reports the levels it used in FrameStats. These frames are "fastest" (lod_pixels +inf:
// the start level as it is, no refinement); the error-bounded auto level has its own tests (lod_budget_test.cpp).
//
// The distances below sit in the middle of a level's band (ratio 2^(j + ½)), never on a boundary, so the
// expected levels do not hinge on the last bit of a tangent.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "iso/cpu_renderer.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A 33³ sphere field, box [0, 32]³ in voxels, with 4 levels (0..3).
std::shared_ptr<const RenderTree> sphere_tree(std::array<double, 3> spacing = {1, 1, 1}) {
  Volume v = make_sphere(33);
  v.spacing = spacing;
  return test::build_tree(v, 3, 3);
}

FrameRequest perspective(double fovy_deg, int width, int height, double lod_bias = 1.0) {
  FrameRequest r;
  r.isos = {IsoSurface{100.0}};
  r.camera.fovy_deg = fovy_deg;
  r.camera.width = width;
  r.camera.height = height;
  r.camera.eye = {16, -100, 16};
  r.camera.target = {16, 16, 16};
  r.camera.up = {0, 0, 1};
  r.level = kAutoLevel;
  r.lod_bias = lod_bias;
  r.lod_pixels = HUGE_VAL;  // fastest: the footprint's level as it is
  return r;
}

// The distance at which a perspective pixel spans `voxels` finest-spacing cells (before the bias).
double distance_for_footprint(const FrameRequest& r, double voxels, double spacing = 1.0) {
  return voxels * spacing * r.camera.height / (2.0 * std::tan(r.camera.fovy_deg * kPi / 360.0));
}

TEST(AutoLevel, PerspectiveFollowsLog2OfTheFootprintOverTheSpacing) {
  auto tree = sphere_tree();
  ASSERT_EQ(tree->level_count(), 4);
  const FrameRequest r = perspective(40, 160, 120);
  for (int j = 0; j < 3; ++j) {
    const double mid = distance_for_footprint(r, std::exp2(j + 0.5));
    EXPECT_EQ(CpuRenderer::auto_level(*tree, r, mid), j) << "footprint 2^" << j + 0.5 << " voxels";
  }
  // Below one voxel per pixel: the finest level, down to the camera touching the surface.
  EXPECT_EQ(CpuRenderer::auto_level(*tree, r, distance_for_footprint(r, 0.7)), 0);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, r, 0.0), 0);
  // Farther never picks a finer level.
  int previous = 0;
  for (double d = 1; d < 1e6; d *= 1.3) {
    const int level = CpuRenderer::auto_level(*tree, r, d);
    EXPECT_GE(level, previous) << "distance " << d;
    previous = level;
  }
  EXPECT_EQ(previous, 3);
}

TEST(AutoLevel, ClampsToTheTreesLevels) {
  auto tree = sphere_tree();
  const FrameRequest r = perspective(40, 160, 120);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, r, distance_for_footprint(r, std::exp2(3.5))), 3);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, r, distance_for_footprint(r, std::exp2(9.5))), 3);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, r, 1e300), 3);
  auto single = test::build_tree(make_sphere(33), 3, 0);
  ASSERT_EQ(single->level_count(), 1);
  EXPECT_EQ(CpuRenderer::auto_level(*single, r, distance_for_footprint(r, std::exp2(2.5))), 0);
}

// lod_bias multiplies the footprint: bias 2 at distance d is bias 1 at 2d, and bias ½ one level finer.
TEST(AutoLevel, LodBiasScalesTheFootprint) {
  auto tree = sphere_tree();
  const FrameRequest base = perspective(40, 160, 120);
  const double d = distance_for_footprint(base, std::exp2(1.5));  // level 1 at bias 1
  EXPECT_EQ(CpuRenderer::auto_level(*tree, base, d), 1);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, perspective(40, 160, 120, 2.0), d), 2);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, perspective(40, 160, 120, 0.5), d), 0);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, perspective(40, 160, 120, 4.0), d), 3);
  EXPECT_EQ(CpuRenderer::auto_level(*tree, perspective(40, 160, 120, 2.0), d),
            CpuRenderer::auto_level(*tree, base, 2 * d));
}

// The footprint scales with the field of view and shrinks with the image height; the cell with the finest axis
// of an anisotropic spacing.
TEST(AutoLevel, FieldOfViewImageHeightAndAnisotropicSpacing) {
  auto tree = sphere_tree();
  const FrameRequest r = perspective(40, 160, 120);
  const double d = distance_for_footprint(r, std::exp2(1.5));
  EXPECT_EQ(CpuRenderer::auto_level(*tree, perspective(40, 320, 240), d), 0) << "twice the pixels, half the footprint";
  EXPECT_EQ(CpuRenderer::auto_level(*tree, perspective(40, 80, 60), d), 2) << "half the pixels, twice the footprint";
  const double wide = 2.0 * std::atan(2.0 * std::tan(20.0 * kPi / 180.0)) * 180.0 / kPi;  // tan(fovy/2) doubled
  EXPECT_EQ(CpuRenderer::auto_level(*tree, perspective(wide, 160, 120), d), 2);

  auto aniso = sphere_tree({0.5, 2.0, 3.0});  // the finest axis, 0.5, sets the cell size
  EXPECT_EQ(CpuRenderer::auto_level(*aniso, r, d), 2);
  EXPECT_EQ(CpuRenderer::auto_level(*aniso, r, distance_for_footprint(r, std::exp2(1.5), 0.5)), 1);
}

// Orthographic: the footprint is ortho_height / height whatever the distance.
TEST(AutoLevel, OrthographicUsesOrthoHeightOverImageHeight) {
  auto tree = sphere_tree();
  FrameRequest r = perspective(40, 64, 64);
  r.camera.orthographic = true;
  for (int j = 0; j < 4; ++j) {
    r.camera.ortho_height = std::exp2(j + 0.5) * 64;
    for (double distance : {0.0, 1.0, 50.0, 1e6})
      EXPECT_EQ(CpuRenderer::auto_level(*tree, r, distance), j) << "ortho_height " << r.camera.ortho_height << " distance " << distance;
  }
  r.camera.ortho_height = 0.5 * 64;
  EXPECT_EQ(CpuRenderer::auto_level(*tree, r, 10.0), 0);
  r.lod_bias = 8;  // 0.5 voxel × 8 = 4 cells: level 2
  EXPECT_EQ(CpuRenderer::auto_level(*tree, r, 10.0), 2);
}

TEST(AutoLevel, TheBoundOverloadUsesTheBoundTree) {
  auto tree = sphere_tree();
  CpuRenderer renderer(tree);
  const FrameRequest r = perspective(40, 160, 120);
  const double d = distance_for_footprint(r, std::exp2(2.5));
  EXPECT_EQ(renderer.auto_level(r, d), 2);
  CpuRenderer unbound;
  EXPECT_THROW((void)unbound.auto_level(r, d), std::logic_error);
}

// ----------------------------------------------------------------------------------------------- in a frame

// An orthographic view straight at the y = 0 face, narrower than the face, so that every ray enters the box:
// every tile then takes the same level, and the frame equals the fixed-level frame at that level.
FrameRequest face_on_ortho(double lod_bias, double eye_y) {
  FrameRequest r;
  r.isos = {IsoSurface{100.0}};
  r.camera.orthographic = true;
  r.camera.ortho_height = 24;  // 24 / 64 = 0.375 voxel per pixel
  r.camera.width = 64;
  r.camera.height = 64;
  r.camera.eye = {16, eye_y, 16};
  r.camera.target = {16, 16, 16};
  r.camera.up = {0, 0, 1};
  r.level = kAutoLevel;
  r.lod_bias = lod_bias;
  r.lod_pixels = HUGE_VAL;  // fastest: the footprint's level as it is
  return r;
}

TEST(AutoLevelFrame, OrthographicFrameUsesOneLevelAndMatchesThatFixedLevel) {
  auto tree = sphere_tree();
  CpuRenderer renderer(tree);
  // A pixel spans 0.375 voxel: the bias that makes bias × 0.375 = 2^(j + ½) cells puts every tile at level j.
  for (int j = 0; j < 4; ++j) {
    const double bias = std::exp2(j + 0.5) / 0.375;
    for (double eye_y : {-40.0, -4000.0}) {  // the distance does not matter
      FrameRequest automatic = face_on_ortho(bias, eye_y);
      Frame fa;
      const FrameStats sa = renderer.render(automatic, fa);
      EXPECT_EQ(sa.level_min, j) << "bias " << bias << " eye y " << eye_y;
      EXPECT_EQ(sa.level_max, j) << "bias " << bias << " eye y " << eye_y;
      EXPECT_EQ(sa.tiles_done, 16u);
      FrameRequest fixed = automatic;
      fixed.level = j;
      Frame ff;
      const FrameStats sf = renderer.render(fixed, ff);
      EXPECT_EQ(sf.level_min, j);
      EXPECT_EQ(sf.level_max, j);
      EXPECT_GT(sf.hit_pixels, 1000u);
      EXPECT_TRUE(fa.depth == ff.depth) << "level " << j;
      EXPECT_TRUE(fa.rgb == ff.rgb) << "level " << j;
    }
  }
  // Far beyond the coarsest level: clamped.
  Frame f;
  const FrameStats st = renderer.render(face_on_ortho(1e6, -40), f);
  EXPECT_EQ(st.level_min, 3);
  EXPECT_EQ(st.level_max, 3);
}

// Tiles whose corner and middle rays all miss the box (here: all but the middle ones of a view four times wider
// than the box) take the level of the eye's distance to the box, not level 0. Orthographic: every tile's level is
// the same, from the pixel size alone.
TEST(AutoLevelFrame, TilesWhoseSampleRaysMissTheBoxKeepTheAutoLevel) {
  auto tree = sphere_tree();
  CpuRenderer renderer(tree);
  for (int j = 1; j < 4; ++j) {
    FrameRequest r = face_on_ortho(1.0, -40);
    r.camera.ortho_height = 96;  // 1.5 voxels per pixel: most tiles see no box at all
    r.lod_bias = std::exp2(j + 0.5) / 1.5;
    Frame f;
    const FrameStats st = renderer.render(r, f);
    EXPECT_GT(st.hit_pixels, 0u);
    EXPECT_EQ(st.level_min, j) << "a tile that misses the box fell back to another level";
    EXPECT_EQ(st.level_max, j);
  }
}

// Perspective: a far camera picks a coarser level than a near one. With lod_bias 8 the far camera at about
// 117 voxels from the centre has a footprint of 2^2.5 cells (level 2 over the whole box, ±28 voxels deep), while
// the near one, 40 voxels away, stays at levels 0–1.
TEST(AutoLevelFrame, AFarCameraPicksACoarserLevelThanANearOne) {
  auto tree = sphere_tree();
  CpuRenderer renderer(tree);
  FrameRequest far = perspective(40, 160, 120, 8.0);
  const double far_distance = distance_for_footprint(far, std::exp2(2.5) / 8.0);
  far.camera.eye = {16, 16 - far_distance, 16};
  FrameRequest near = far;
  near.camera.eye = {16, 16 - 40.0, 16};
  const double box_radius = 16 * std::sqrt(3.0);
  ASSERT_EQ(CpuRenderer::auto_level(*tree, far, far_distance - box_radius), 2);
  ASSERT_EQ(CpuRenderer::auto_level(*tree, far, far_distance + box_radius), 2);
  ASSERT_LE(CpuRenderer::auto_level(*tree, near, 40 + box_radius), 1);

  Frame ff, fn;
  const FrameStats sf = renderer.render(far, ff);
  const FrameStats sn = renderer.render(near, fn);
  EXPECT_GT(sf.hit_pixels, 0u);
  EXPECT_GT(sn.hit_pixels, 0u);
  EXPECT_EQ(sf.level_max, 2);
  EXPECT_LE(sn.level_max, 1);
  EXPECT_EQ(sn.level_min, 0);
  EXPECT_GT(sf.level_max, sn.level_max);
}

}  // namespace
}  // namespace iso
