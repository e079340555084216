// Compact trees (BuildOptions::coef_bits 16 and 8): the stored field is the float32 tree's to within half a
// fixed-point step (rounding to nearest), the memory shrinks as the coefficients do, culling stays exact for
// the stored field (culled and unculled frames agree), the error bounds still hold, and the golden depth cases
// stay within their bar at 16 bits.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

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
  // The bounds shrink too (compact codes: 2 bytes a leaf block instead of 8, 4 above instead of 8), and the
  // same for both widths; the cell ranges stay 8 bytes a leaf block.
  const std::size_t b32 = f32->level(0).bounds_bytes(), b16 = f16->level(0).bounds_bytes();
  EXPECT_EQ(f8->level(0).bounds_bytes(), b16);
  EXPECT_LT(b16, b32 * 65 / 100);
  EXPECT_GT(b16, b32 / 2);
  EXPECT_LT(f16->resident_bytes(), f32->resident_bytes() - c32 / 2 - b32 / 3);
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

// Every node's bounds, decoded from its compact codes, hold the Bernstein coefficients of its cells as stored
// (decoded from the coefficient codes), with nothing to spare: so they bound the field that is rendered, not the
// float coefficients before rounding, and the codes round outwards (a code rounded inwards cuts a block's range
// by up to a step). Each cell's range (nibbles of its leaf block's decoded bounds) holds its own coefficients.
void expect_bounds_hold_stored_cells(const RenderTree& tree, int level, const char* what) {
  const LevelView view = tree.view(level);
  ASSERT_TRUE(view.mip_min[0] == nullptr && view.mip_q16[view.mip_count - 1] != nullptr) << what << ": not compact";
  float B[4][4] = {};
  bspline_bernstein_matrix<float>(3, B);
  // The true range of every node of every mip, from its cells' Bernstein coefficients.
  std::vector<std::vector<double>> true_lo(view.mip_count), true_hi(view.mip_count);
  for (int m = 0; m < view.mip_count; ++m) {
    const std::size_t n = static_cast<std::size_t>(view.mip_dims[m][0]) * view.mip_dims[m][1] * view.mip_dims[m][2];
    true_lo[m].assign(n, INFINITY);
    true_hi[m].assign(n, -INFINITY);
  }
  std::size_t outside_cells = 0;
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
        const auto [mn, mx] = std::minmax_element(std::begin(t3), std::end(t3));
        for (int m = 0; m < view.mip_count; ++m) {
          const int s = m + 1;  // mip m's node holds 2^(m+1) cells per axis
          const long node = (i >> s) + static_cast<long>(view.mip_dims[m][0]) * ((j >> s) + static_cast<long>(view.mip_dims[m][1]) * (k >> s));
          true_lo[m][node] = std::min(true_lo[m][node], *mn);
          true_hi[m][node] = std::max(true_hi[m][node], *mx);
        }
        // The cell's range as the per-ray code reads it (raycast.h's cell_range_may_hold, without its margin).
        if (view.cell_range != nullptr) {
          float blo, bhi;
          node_bounds(view, 0, i >> 1, j >> 1, k >> 1, cell_range_index(view, i, j, k) >> 3, blo, bhi);
          const int q = view.cell_range[cell_range_index(view, i, j, k)];
          const double step = (static_cast<double>(bhi) - blo) / kCellRangeSteps;
          const double tol = 1e-6 * std::max(std::fabs(blo), std::fabs(bhi));
          outside_cells += *mn < blo + (q & 15) * step - tol || *mx > blo + (q >> 4) * step + tol;
        }
      }
  EXPECT_EQ(outside_cells, 0u) << what;
  for (int m = 0; m < view.mip_count; ++m) {
    std::size_t outside = 0;
    for (std::size_t n = 0; n < true_lo[m].size(); ++n) {
      if (!std::isfinite(true_lo[m][n])) continue;  // a node past the last cell
      float lo, hi;
      node_bounds_at(view, m, static_cast<long>(n), lo, hi);
      outside += true_lo[m][n] < lo || true_hi[m][n] > hi;
    }
    EXPECT_EQ(outside, 0u) << what << ", level " << level << ", mip " << m;
  }
}

TEST(CompactTree, BlockBoundsHoldTheStoredCellsBernsteinCoefficients) {
  const Volume v = test::random_volume({23, 19, 21}, 9);
  for (int bits : {16, 8}) {
    auto tree = build(v, 3, bits);
    for (int j = 0; j < tree->level_count(); ++j) expect_bounds_hold_stored_cells(*tree, j, bits == 16 ? "16 bits" : "8 bits");
  }
  // Values far from zero (a CT's offset): the codes' steps are small against the magnitude.
  Volume offset = test::random_volume({17, 18, 19}, 4);
  for (float& x : offset.samples) x = 1000.0f + 0.01f * x;
  auto tree = build(offset, 3, 16);
  expect_bounds_hold_stored_cells(*tree, 0, "offset volume");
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
