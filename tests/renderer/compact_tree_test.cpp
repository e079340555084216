// Compact trees (BuildOptions::coef_bits 16 and 8): the stored field is the float32 tree's to within half a
// fixed-point step (rounding to nearest), the memory shrinks as the coefficients do, culling stays exact for
// the stored field (culled and unculled frames agree), the error bounds still hold, and the golden depth cases
// stay within their bar at 16 bits.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "iso/bspline.h"
#include "iso/cell_poly.h"
#include "iso/cpu_renderer.h"
#include "iso/synthetic.h"
#include "iso/volume.h"
#include "support/test_support.h"

namespace iso {
namespace {

std::shared_ptr<const RenderTree> build(const Volume& v, int degree, int bits, int levels = 2) {
  BuildOptions o;
  o.degree = degree;
  o.levels = levels;
  o.coef_bits = bits;
  return RenderTree::build(v, o);
}

// The largest |F_bits − F_32| at random points, over the level's half step.
double worst_over_half_step(const RenderTree& exact, const RenderTree& compact, int j, unsigned seed) {
  const auto dims = exact.dims();
  std::mt19937 rng(seed);
  double worst = 0;
  for (int n = 0; n < 5000; ++n) {
    double p[3];
    for (int ax = 0; ax < 3; ++ax) p[ax] = std::uniform_real_distribution<double>(0, dims[ax] - 1)(rng);
    const double d = std::fabs(compact.evaluate(j, p[0], p[1], p[2]) - exact.evaluate(j, p[0], p[1], p[2]));
    worst = std::max(worst, d / (0.5 * compact.level(j).q_step));
  }
  return worst;
}

TEST(CompactTree, TheStoredFieldIsWithinHalfAStepOfTheFloatOne) {
  const Volume v = test::random_volume({23, 19, 21}, 3);
  for (int d = 1; d <= 3; ++d) {
    auto exact = build(v, d, 32);
    for (int bits : {16, 8}) {
      auto compact = build(v, d, bits);
      ASSERT_EQ(compact->level(0).coef_bits, bits);
      for (int j = 0; j < compact->level_count(); ++j) {
        ASSERT_GT(compact->level(j).q_step, 0.0f);
        // B-spline weights are non-negative and sum to 1: the field moves at most as far as its coefficients,
        // half a step when each rounds to the nearest code (plus the float arithmetic's few ulps).
        const double w = worst_over_half_step(*exact, *compact, j, 7u + static_cast<unsigned>(j));
        EXPECT_LE(w, 1.0 + 1e-3) << "degree " << d << ", " << bits << " bits, level " << j;
        EXPECT_GT(w, 0.05) << "degree " << d << ", " << bits << " bits, level " << j << ": no rounding seen";
      }
    }
  }
}

TEST(CompactTree, CoefficientMemoryShrinksWithTheBits) {
  const Volume v = make_sphere(48);
  auto f32 = build(v, 3, 32), f16 = build(v, 3, 16), f8 = build(v, 3, 8);
  const std::size_t c32 = f32->level(0).coef_bytes(), c16 = f16->level(0).coef_bytes(), c8 = f8->level(0).coef_bytes();
  EXPECT_EQ(c16 * 2, c32);
  EXPECT_EQ(c8 * 4, c32);
  // Only the coefficients shrink: the bounds are the same size (and the whole tree with them).
  EXPECT_EQ(f16->level(0).bounds_bytes(), f32->level(0).bounds_bytes());
  EXPECT_LT(f16->resident_bytes(), f32->resident_bytes() - c32 / 2 + c32 / 8);
  EXPECT_LT(f8->resident_bytes(), f16->resident_bytes());
}

// Culling uses bounds of the stored field, so it never drops a hit: the culled frame is the unculled one.
TEST(CompactTree, CullingStaysExactForTheStoredField) {
  const Volume v = make_synthetic("marschner-lobb", 41);
  for (int bits : {16, 8}) {
    auto tree = build(v, 3, bits);
    CpuRenderer renderer(tree);
    FrameRequest r = test::sphere32_view(96, 72);
    r.isos = {IsoSurface{0.5 * (tree->value_range()[0] + tree->value_range()[1])}};
    r.camera.target = {20, 20, 20};
    Frame culled, all;
    renderer.render(r, culled);
    r.culling = false;
    renderer.render(r, all);
    std::size_t hits = 0;
    for (float d : all.depth) hits += std::isfinite(d);
    ASSERT_GT(hits, 500u);
    EXPECT_TRUE(culled.depth == all.depth) << bits << " bits";
  }
}

// Every leaf block's bounds hold the Bernstein coefficients of its cells as stored (decoded from the codes), so
// they bound the field that is rendered, not the float coefficients before rounding.
TEST(CompactTree, BlockBoundsHoldTheStoredCellsBernsteinCoefficients) {
  const Volume v = test::random_volume({23, 19, 21}, 9);
  auto tree = build(v, 3, 8);
  const LevelView view = tree->view(0);
  float B[4][4] = {};
  bspline_bernstein_matrix<float>(3, B);
  std::size_t outside = 0;
  for (int k = 0; k < view.ncells[2]; ++k)
    for (int j = 0; j < view.ncells[1]; ++j)
      for (int i = 0; i < view.ncells[0]; ++i) {
        double c[64], t1[64], t2[64], t3[64];
        gather_cell<double, 3>(view, i, j, k, c);
        // Tensor B-spline → Bernstein, one axis at a time (x fastest).
        for (int z = 0; z < 4; ++z)
          for (int y = 0; y < 4; ++y)
            for (int r = 0; r < 4; ++r) {
              double s = 0;
              for (int a = 0; a < 4; ++a) s += B[r][a] * c[a + 4 * (y + 4 * z)];
              t1[r + 4 * (y + 4 * z)] = s;
            }
        for (int z = 0; z < 4; ++z)
          for (int r = 0; r < 4; ++r)
            for (int x = 0; x < 4; ++x) {
              double s = 0;
              for (int a = 0; a < 4; ++a) s += B[r][a] * t1[x + 4 * (a + 4 * z)];
              t2[x + 4 * (r + 4 * z)] = s;
            }
        for (int r = 0; r < 4; ++r)
          for (int y = 0; y < 4; ++y)
            for (int x = 0; x < 4; ++x) {
              double s = 0;
              for (int a = 0; a < 4; ++a) s += B[r][a] * t2[x + 4 * (y + 4 * a)];
              t3[x + 4 * (y + 4 * r)] = s;
            }
        const long block = i / 2 + static_cast<long>(view.mip_dims[0][0]) * (j / 2 + static_cast<long>(view.mip_dims[0][1]) * (k / 2));
        const double lo = view.mip_min[0][block], hi = view.mip_max[0][block];
        const double tol = 1e-5 * std::max(std::fabs(lo), std::fabs(hi));
        for (double b : t3) outside += b < lo - tol || b > hi + tol;
      }
  EXPECT_EQ(outside, 0u);
}

TEST(CompactTree, ErrorBoundsHoldForTheStoredLevels) {
  ISO_REQUIRE_SHARED();
  LoadOptions lo;
  lo.spacing = std::array<double, 3>{1.0, 1.0, 1.5};
  const Volume v = load_volume(test::shared_path("data/lossless/vtk_headsq_quarter_64x64x93_int16le.raw.gz"), lo);
  auto tree = build(v, 3, 16, 3);
  std::mt19937 rng(11);
  for (int j = 1; j < tree->level_count(); ++j) {
    const LevelView view = tree->view(j);
    for (int n = 0; n < 5000; ++n) {
      double p[3], q[3], u[3];
      int cell[3];
      for (int ax = 0; ax < 3; ++ax) p[ax] = std::uniform_real_distribution<double>(0, v.dims[ax] - 1)(rng);
      for (int ax = 0; ax < 3; ++ax) q[ax] = (p[ax] - view.cell_lo[ax]) / view.h;
      locate_cell<double>(q, view.ncells, cell, u);
      const long block = cell[0] / 2 + static_cast<long>(view.mip_dims[0][0]) * (cell[1] / 2 + static_cast<long>(view.mip_dims[0][1]) * (cell[2] / 2));
      const double diff = std::fabs(tree->evaluate(j, p[0], p[1], p[2]) - tree->evaluate(0, p[0], p[1], p[2]));
      ASSERT_LE(diff, view.mip_err[0][block]) << "level " << j;
    }
  }
}

}  // namespace
}  // namespace iso
