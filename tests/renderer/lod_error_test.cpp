// The coarse levels' error bounds against level 0 (LevelView::mip_err, render_tree_error.cpp): at random points
// of the domain, |F_j − F_0| never exceeds the bound of the leaf block (nor of any pyramid node) holding the
// point, on noise (the hardest field) and a real scan, at every degree; and the bounds are not vacuous: the
// largest difference seen reaches a fair share of the largest bound.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "iso/cell_poly.h"
#include "iso/synthetic.h"
#include "iso/volume.h"
#include "support/test_support.h"

namespace iso {
namespace {

struct BoundCheck {
  double worst_ratio = 0;  ///< the largest |F_j − F_0| / bound seen (must stay ≤ 1)
  double seen_max = 0;     ///< the largest |F_j − F_0| seen
};

// The leaf block of level `v` holding level-0 index point p, and its ancestors' node indices.
BoundCheck check_level(const RenderTree& tree, int j, int points, unsigned seed) {
  const LevelView v = tree.view(j);
  const auto dims = tree.dims();
  std::mt19937 rng(seed);
  BoundCheck out;
  for (int n = 0; n < points; ++n) {
    double p[3];
    for (int ax = 0; ax < 3; ++ax) p[ax] = std::uniform_real_distribution<double>(0, dims[ax] - 1)(rng);
    const double diff = std::fabs(tree.evaluate(j, p[0], p[1], p[2]) - tree.evaluate(0, p[0], p[1], p[2]));
    const double q[3] = {(p[0] - v.cell_lo[0]) / v.h, (p[1] - v.cell_lo[1]) / v.h, (p[2] - v.cell_lo[2]) / v.h};
    int cell[3];
    double u[3];
    locate_cell<double>(q, v.ncells, cell, u);
    int node[3] = {cell[0] / 2, cell[1] / 2, cell[2] / 2};
    for (int m = 0; m < v.mip_count; ++m) {
      const long idx = node[0] + static_cast<long>(v.mip_dims[m][0]) * (node[1] + static_cast<long>(v.mip_dims[m][1]) * node[2]);
      const double bound = v.mip_err[m][idx];
      out.worst_ratio = std::max(out.worst_ratio, bound > 0 ? diff / bound : (diff > 0 ? HUGE_VAL : 0.0));
      for (int& c : node) c /= 2;
    }
    out.seen_max = std::max(out.seen_max, diff);
  }
  return out;
}

void expect_bounds_hold(const RenderTree& tree, const std::string& what) {
  ASSERT_GE(tree.level_count(), 2) << what;
  EXPECT_EQ(tree.view(0).mip_err[0], nullptr) << what << ": level 0 is exact and carries no bounds";
  for (int j = 1; j < tree.level_count(); ++j) {
    const BoundCheck c = check_level(tree, j, 20000, 17u + static_cast<unsigned>(j));
    const double max_bound = tree.level(j).max_error;
    EXPECT_LE(c.worst_ratio, 1.0) << what << " level " << j << ": a difference beyond its block's bound";
    // Not vacuous: random points come within a fair share of the largest bound (the bound sums the steps' and
    // takes each block's worst cell, so some slack is expected). Seen / bound when written: degrees 1 and 3
    // 0.35-0.73, degree 2 (the loosest hull) 0.16-0.33, lower at coarser levels.
    EXPECT_GE(c.seen_max, 0.15 * max_bound) << what << " level " << j << ": bound " << max_bound << " but at most "
                                           << c.seen_max << " seen";
    if (j > 1) {
      EXPECT_GE(max_bound, 0.5 * tree.level(j - 1).max_error) << what << ": a coarser level is no closer";
    }
  }
}

TEST(LodErrorBounds, HoldOnNoiseAtEveryDegree) {
  const Volume v = test::random_volume({21, 18, 24}, 5);
  for (int d = 1; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 2);
    expect_bounds_hold(*tree, "noise degree " + std::to_string(d));
  }
}

TEST(LodErrorBounds, HoldOnASmoothFieldAndAreSmallThere) {
  auto tree = test::build_tree(make_sphere(40), 3, 3);
  expect_bounds_hold(*tree, "sphere");
  // A smooth field is well approximated: level 1's bound is a small part of the value range.
  const auto range = tree->value_range();
  EXPECT_LT(tree->level(1).max_error, 0.1 * (range[1] - range[0]));
}

TEST(LodErrorBounds, HoldOnARealScanWithAnisotropicSpacing) {
  ISO_REQUIRE_SHARED();
  LoadOptions lo;
  lo.spacing = std::array<double, 3>{1.0, 1.0, 1.5};
  Volume v = load_volume(test::shared_path("data/lossless/vtk_headsq_quarter_64x64x93_int16le.raw.gz"), lo);
  for (int d = 2; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 3);
    expect_bounds_hold(*tree, "headsq degree " + std::to_string(d));
  }
}

}  // namespace
}  // namespace iso
