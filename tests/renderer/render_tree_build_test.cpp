// The build's streamed and in-place passes against direct computations: level 0 (prefiltered in place inside its
// border-extended grid), the leaf bounds (computed per tile of layers × strip of rows) and the error report
// (streamed over chunks of planes). Sizes are odd and span several tiles, strips and chunks, so that every
// boundary between pieces of work is crossed.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include "iso/bspline.h"
#include "iso/cell_poly.h"
#include "iso/cpu_renderer.h"
#include "iso/dispatch_degree.h"
#include "iso/render_tree.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

int mirror(int i, int n) {
  const int period = 2 * (n - 1);
  i %= period;
  if (i < 0) i += period;
  return i <= n - 1 ? i : period - i;
}

// Calls fn(i, j, k, q, lo, hi) for every cell of level `j`: q its leaf block, [lo, hi] the range of its tensor
// Bernstein coefficients computed here in double from the gathered cell (the reference the build is held to).
template <class Fn>
void for_each_cell_bernstein_range(const RenderTree& tree, int j, Fn&& fn) {
  const Level& l = tree.level(j);
  const LevelView view = tree.view(j);
  const auto& nb = l.mip_dims[0];
  dispatch_degree(tree.degree(), [&](auto deg) {
    constexpr int D = decltype(deg)::value;
    constexpr int N = (D + 1) * (D + 1) * (D + 1);
    for (int k = 0; k < l.ncells[2]; ++k)
      for (int jj = 0; jj < l.ncells[1]; ++jj)
        for (int i = 0; i < l.ncells[0]; ++i) {
          double c[N], b[N];
          gather_cell<double, D>(view, i, jj, k, c);
          cell_bernstein<double, D>(c, b);
          const std::size_t q = static_cast<std::size_t>(i / 2) + static_cast<std::size_t>(nb[0]) * (jj / 2 + static_cast<std::size_t>(nb[1]) * (k / 2));
          fn(i, jj, k, q, *std::min_element(b, b + N), *std::max_element(b, b + N));
        }
  });
}

// Stored level 0 is exactly the dense prefilter's coefficients at the mirrored index, interior and border.
TEST(RenderTreeBuild, LevelZeroIsThePrefilteredSamplesWithAMirroredBorder) {
  const Volume v = test::random_volume({13, 10, 7}, 17);
  for (SplineMode mode : {SplineMode::interpolate, SplineMode::approximate})
    for (int d = 1; d <= 3; ++d) {
      Array3<float> expect(v.dims);
      std::copy(v.samples.begin(), v.samples.end(), expect.data.begin());
      if (mode == SplineMode::interpolate) prefilter_inplace(expect, d);
      auto tree = test::build_tree(v, d, 1, mode);
      const Level& l = tree->level(0);
      int mismatches = 0;
      for (int k = 0; k < l.dims[2]; ++k)
        for (int j = 0; j < l.dims[1]; ++j)
          for (int i = 0; i < l.dims[0]; ++i) {
            // Stored element e holds coefficient e + s_lo, with s_lo = cell_lo − (d − 1)/2 at level 0.
            const int s[3] = {i, j, k};
            int src[3];
            for (int ax = 0; ax < 3; ++ax)
              src[ax] = mirror(s[ax] + static_cast<int>(std::lround(l.cell_lo[ax] - 0.5 * (d - 1))), v.dims[ax]);
            const float got = l.coef[static_cast<std::size_t>(i) + static_cast<std::size_t>(l.dims[0]) * (j + static_cast<std::size_t>(l.dims[1]) * k)];
            if (got != expect.at(src[0], src[1], src[2])) ++mismatches;
          }
      EXPECT_EQ(mismatches, 0) << "degree " << d << (mode == SplineMode::interpolate ? " interpolate" : " approximate");
    }
}

// Each leaf block's bounds are its cells' Bernstein range (computed here in double from the gathered cells),
// widened by no more than the build's rounding slack.
TEST(RenderTreeBuild, LeafBoundsAreEachBlocksBernsteinRange) {
  const Volume v = test::random_volume({23, 37, 41}, 29);  // 2+ strips of 8 rows, 2+ tiles of 16 layers
  for (int d = 1; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 1);
    for (int j = 0; j < tree->level_count(); ++j) {
      const Level& l = tree->level(j);
      std::vector<double> mn(l.mip_min[0].size(), 1e300), mx(l.mip_min[0].size(), -1e300);
      for_each_cell_bernstein_range(*tree, j, [&](int, int, int, std::size_t q, double lo, double hi) {
        mn[q] = std::min(mn[q], lo);
        mx[q] = std::max(mx[q], hi);
      });
      int loose = 0, violated = 0;
      for (std::size_t q = 0; q < mn.size(); ++q) {
        const double tol = 1e-5 * std::max(std::fabs(mn[q]), std::fabs(mx[q]));  // float transforms + 8-ulp slack
        if (l.mip_min[0][q] > mn[q] + tol || l.mip_max[0][q] < mx[q] - tol) ++violated;
        if (l.mip_min[0][q] < mn[q] - tol || l.mip_max[0][q] > mx[q] + tol) ++loose;
      }
      EXPECT_EQ(violated, 0) << "degree " << d << " level " << j << ": bounds tighter than the cells' range";
      EXPECT_EQ(loose, 0) << "degree " << d << " level " << j << ": bounds looser than the cells' range";
    }
  }
}

// Each cell's stored range (nibbles of its block's) holds the cell's exact Bernstein range, and is much tighter
// than its block's on a noisy field: most cells of a passing block drop out before the ray polynomial.
TEST(RenderTreeBuild, CellRangesHoldEachCellsBernsteinRangeAndAreTighterThanTheBlock) {
  const Volume v = test::random_volume({23, 37, 41}, 31);
  EXPECT_EQ(test::build_tree(v, 1, 0)->level(0).cell_range.size(), 0u);  // degree 1: coefficients are Bernstein
  for (int d = 2; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 1);
    for (int j = 0; j < tree->level_count(); ++j) {
      const Level& l = tree->level(j);
      ASSERT_EQ(l.cell_range.size(), 8 * l.mip_min[0].size());
      long violated = 0, tighter = 0, cells = 0;
      for_each_cell_bernstein_range(*tree, j, [&](int i, int jj, int k, std::size_t q, double lo, double hi) {
        const double blo = l.mip_min[0][q], bhi = l.mip_max[0][q], step = (bhi - blo) / kCellRangeSteps;
        // By block, x fastest inside (LevelView::cell_range), written out here rather than by cell_range_index.
        const int code = l.cell_range[8 * q + static_cast<std::size_t>((i & 1) + 2 * (jj & 1) + 4 * (k & 1))];
        const double qlo = blo + (code & 15) * step, qhi = blo + (code >> 4) * step;
        const double tol = 1e-5 * std::max(std::fabs(blo), std::fabs(bhi));  // float transforms
        if (qlo > lo + tol || qhi < hi - tol) ++violated;
        if (qhi - qlo < 0.75 * (bhi - blo)) ++tighter;
        ++cells;
      });
      EXPECT_EQ(violated, 0) << "degree " << d << " level " << j;
      EXPECT_GT(tighter, cells / 4) << "degree " << d << " level " << j;  // 0 if every code were the whole block
    }
  }
}

// The cell ranges only cull: frames with and without them are byte-identical (colour and depth, with
// transparent surfaces behind each other), while fewer ray polynomials are built and the tree costs the ranges'
// bytes more. On a noisy field, where control-coefficient bounds are loose and culling matters most.
TEST(RenderTreeBuild, CellRangesChangeTheWorkButNotTheFrame) {
  Volume v = make_marschner_lobb(48);
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.0f, 0.03f);
  for (auto& s : v.samples) s += noise(rng);
  for (int d = 2; d <= 3; ++d) {
    BuildOptions opt;
    opt.degree = d;
    opt.levels = 1;
    auto with = RenderTree::build(v, opt);
    opt.cell_ranges = false;
    auto without = RenderTree::build(v, opt);
    std::size_t range_bytes = 0;
    for (int j = 0; j < with->level_count(); ++j) {
      EXPECT_TRUE(without->level(j).cell_range.empty());
      range_bytes += with->level(j).cell_range.size();
    }
    EXPECT_GT(range_bytes, 0u);
    EXPECT_EQ(with->resident_bytes(), without->resident_bytes() + range_bytes);
    for (int level = 0; level < with->level_count(); ++level)
      for (Precision precision : {Precision::f32, Precision::f64}) {
        FrameRequest r;
        r.camera.eye = {62, -20, 45};
        r.camera.target = {23.5, 23.5, 23.5};
        r.camera.width = 96;
        r.camera.height = 72;
        r.isos = {IsoSurface{0.35, {0.9, 0.5, 0.4}, 0.5}, IsoSurface{0.6, {0.4, 0.8, 0.9}, 1.0}};
        r.level = level;
        r.precision = precision;
        Frame a, b;
        CpuRenderer ra(with), rb(without);
        const FrameStats sa = ra.render(r, a), sb = rb.render(r, b);
        const std::string what = "degree " + std::to_string(d) + " level " + std::to_string(level) +
                                 (precision == Precision::f32 ? " float" : " double");
        EXPECT_GT(sa.hit_pixels, 1000u) << what;
        EXPECT_EQ(a.rgb, b.rgb) << what;
        ASSERT_EQ(a.depth.size(), b.depth.size());
        EXPECT_EQ(std::memcmp(a.depth.data(), b.depth.data(), a.depth.size() * sizeof(float)), 0) << what;
        EXPECT_LT(sa.polys, sb.polys) << what;
      }
  }
}

// The reported error is the field at the sample points against the samples, over every plane (approximating
// splines do not interpolate, so the error is far from zero and every plane contributes).
TEST(RenderTreeBuild, ReportedErrorIsTheFieldAtTheSamples) {
  const Volume v = test::random_volume({11, 9, 29}, 5);  // several chunks of 8 planes
  for (int d = 2; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 0, SplineMode::approximate);
    double sq = 0, worst = 0;
    for (int k = 0; k < v.dims[2]; ++k)
      for (int j = 0; j < v.dims[1]; ++j)
        for (int i = 0; i < v.dims[0]; ++i) {
          const double e = tree->evaluate(0, i, j, k) - v.at(i, j, k);
          sq += e * e;
          worst = std::max(worst, std::fabs(e));
        }
    const double rmse = std::sqrt(sq / static_cast<double>(v.voxel_count()));
    ASSERT_GT(rmse, 1.0);
    EXPECT_NEAR(tree->stats().error.rmse, rmse, 1e-5 * rmse) << "degree " << d;
    EXPECT_NEAR(tree->stats().error.max_abs, worst, 1e-5 * worst) << "degree " << d;
  }
}

}  // namespace
}  // namespace iso
