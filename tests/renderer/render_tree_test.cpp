// The render tree's numerical properties: interpolation, polynomial reproduction at every level, conservative
// bounds, memory accounting and compression.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "iso/cell_poly.h"
#include "iso/dispatch_degree.h"
#include "iso/render_tree.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

TEST(RenderTree, InterpolatesTheSamplesAtEveryDegree) {
  const Volume v = test::random_volume({13, 9, 11}, 7);
  for (int d = 1; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 0);
    double worst = 0;
    for (int k = 0; k < v.dims[2]; ++k)
      for (int j = 0; j < v.dims[1]; ++j)
        for (int i = 0; i < v.dims[0]; ++i) worst = std::max(worst, std::fabs(tree->evaluate(0, i, j, k) - v.at(i, j, k)));
    EXPECT_LE(worst, 1e-3) << "degree " << d;  // float32 coefficients of values up to 100
    EXPECT_LE(tree->stats().error.max_abs, 1e-3) << "degree " << d;
  }
}

TEST(RenderTree, ApproximatingModeUsesTheSamplesAsCoefficients) {
  const Volume v = test::random_volume({8, 8, 8}, 3);
  auto tree = test::build_tree(v, 3, 0, SplineMode::approximate);
  // At a sample the cubic B-spline gives (c[i−1] + 4c[i] + c[i+1]) / 6 per axis.
  const int i = 3, j = 4, k = 5;
  double expect = 0;
  const double w[3] = {1.0 / 6, 4.0 / 6, 1.0 / 6};
  for (int c = -1; c <= 1; ++c)
    for (int b = -1; b <= 1; ++b)
      for (int a = -1; a <= 1; ++a) expect += w[a + 1] * w[b + 1] * w[c + 1] * v.at(i + a, j + b, k + c);
  EXPECT_NEAR(tree->evaluate(0, i, j, k), expect, 1e-4);
}

// A linear ramp is reproduced exactly by every level away from the borders (CONVENTIONS §3).
TEST(RenderTree, EveryLevelReproducesALinearRamp) {
  const Volume v = make_ramp(112, 104, 100, 0.5, -0.25, 0.75, 3.0);
  for (int d = 1; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 3);
    std::mt19937 rng(11);
    for (int j = 0; j < tree->level_count(); ++j) {
      // Stay away from the borders, where the mirror rule bends the ramp: the prefilter's ringing decays like
      // 0.27^distance (6 voxels for 1e-4) and level j sees about 5·2^j voxels through its filters.
      const double margin = 5.0 * (1 << j) + 6;
      std::uniform_real_distribution<double> ux(margin, 111 - margin), uy(margin, 103 - margin), uz(margin, 99 - margin);
      double worst = 0;
      for (int n = 0; n < 200; ++n) {
        const double x = ux(rng), y = uy(rng), z = uz(rng);
        const double expect = 0.5 * x - 0.25 * y + 0.75 * z + 3.0;
        worst = std::max(worst, std::fabs(tree->evaluate(j, x, y, z) - expect));
      }
      EXPECT_LE(worst, 1e-4) << "degree " << d << " level " << j;
    }
  }
}

// Degree ≥ 2 splines reproduce quadrics: the sphere field |x − c|² is exact at level 0 in the interior.
TEST(RenderTree, QuadraticAndCubicReproduceASphereField) {
  const Volume v = make_sphere(40);
  const double c = 19.5;
  for (int d = 2; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 0);
    std::mt19937 rng(5);
    // The mirror border bends the quadric; its effect decays like 0.27^distance, so stay 8 voxels inside.
    std::uniform_real_distribution<double> u(8.0, 31.0);
    double worst = 0;
    for (int n = 0; n < 300; ++n) {
      const double x = u(rng), y = u(rng), z = u(rng);
      const double expect = (x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c);
      worst = std::max(worst, std::fabs(tree->evaluate(0, x, y, z) - expect) / 1200.0);
    }
    EXPECT_LE(worst, 1e-5) << "degree " << d << " (relative to the field's range)";
  }
}

// Random points of a cell never fall outside the bounds of its block or of any pyramid node above it.
TEST(RenderTree, BoundsAreConservativeAtEveryLevel) {
  const Volume v = make_marschner_lobb(33);
  for (int d = 1; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 3);
    std::mt19937 rng(21 + d);
    for (int j = 0; j < tree->level_count(); ++j) {
      const Level& l = tree->level(j);
      std::uniform_int_distribution<int> ci(0, l.ncells[0] - 1), cj(0, l.ncells[1] - 1), ck(0, l.ncells[2] - 1);
      std::uniform_real_distribution<double> u(0.0, 1.0);
      int violations = 0;
      for (int n = 0; n < 2000; ++n) {
        const int i = ci(rng), jj = cj(rng), k = ck(rng);
        const double x = l.cell_lo[0] + (i + u(rng)) * l.h, y = l.cell_lo[1] + (jj + u(rng)) * l.h,
                     z = l.cell_lo[2] + (k + u(rng)) * l.h;
        const double f = tree->evaluate(j, x, y, z);
        int bi = i / 2, bj = jj / 2, bk = k / 2;
        for (std::size_t m = 0; m < l.mip_min.size(); ++m) {
          const auto& md = l.mip_dims[m];
          const std::size_t idx = static_cast<std::size_t>(bi) + static_cast<std::size_t>(md[0]) * (bj + static_cast<std::size_t>(md[1]) * bk);
          const double slack = 1e-5 * (1.0 + std::fabs(f));
          if (f < l.mip_min[m][idx] - slack || f > l.mip_max[m][idx] + slack) ++violations;
          bi /= 2;
          bj /= 2;
          bk /= 2;
        }
      }
      EXPECT_EQ(violations, 0) << "degree " << d << " level " << j;
    }
  }
}

TEST(RenderTree, LevelsHalveAndMemoryIsAccounted) {
  const Volume v = make_sphere(64);
  BuildOptions opt;
  opt.degree = 3;
  auto tree = RenderTree::build(v, opt);
  ASSERT_GE(tree->level_count(), 3);
  std::size_t sum = 0;
  for (int j = 0; j < tree->level_count(); ++j) {
    const Level& l = tree->level(j);
    EXPECT_DOUBLE_EQ(l.h, static_cast<double>(1 << j));
    // The cells cover the whole domain [0, 63].
    for (int ax = 0; ax < 3; ++ax) {
      EXPECT_LE(l.cell_lo[ax], 0.0);
      EXPECT_GE(l.cell_lo[ax] + l.ncells[ax] * l.h, 63.0);
    }
    // One buffer per level: its arrays, each padded to a 256-byte boundary, and nothing else.
    const std::size_t arrays = l.coef.size() * 4 + l.bounds_bytes();
    EXPECT_GE(l.stored_bytes(), arrays);
    EXPECT_LT(l.stored_bytes() - arrays, 256 * (2 + 2 * l.mip_min.size())) << "level " << j;
    sum += l.stored_bytes();
  }
  EXPECT_EQ(tree->resident_bytes(), sum);
}

TEST(RenderTree, CompressionReportsRatioAndError) {
  // A smooth field (the sphere quadric, scaled to [0,1]) compresses well: 10% of the details keep it within 1%.
  Volume v = make_sphere(40);
  const auto range = v.value_range();
  for (auto& s : v.samples) s = (s - range[0]) / (range[1] - range[0]);
  BuildOptions opt;
  opt.degree = 3;
  opt.levels = 2;
  opt.keep_fraction = 0.1;
  auto tree = RenderTree::build(v, opt);
  const auto& st = tree->stats();
  EXPECT_TRUE(st.compressed);
  EXPECT_GT(st.compression_ratio, 3.0);
  EXPECT_GT(st.error.rmse, 0.0);
  EXPECT_LT(st.error.rmse, 0.01);
  EXPECT_GT(st.error.psnr_db, 40.0);
  // Keeping everything reproduces the uncompressed tree.
  opt.keep_fraction = 1.0;
  opt.threshold = 1e-30;
  auto full = RenderTree::build(v, opt);
  EXPECT_LT(full->stats().error.max_abs, 1e-4);
}

TEST(RenderTree, RejectsBadOptions) {
  const Volume v = make_sphere(16);
  BuildOptions opt;
  opt.degree = 4;
  EXPECT_THROW(RenderTree::build(v, opt), std::invalid_argument);
  opt.degree = 3;
  opt.keep_fraction = 0.0;
  EXPECT_THROW(RenderTree::build(v, opt), std::invalid_argument);
  opt.keep_fraction = 1.0;
  Volume flat = v;
  flat.dims = {16, 16, 1};
  flat.samples.resize(256);
  EXPECT_THROW(RenderTree::build(flat, opt), std::invalid_argument);
}

// The cell polynomial along a segment agrees with point evaluation of the field.
TEST(CellPolynomial, RayBernsteinMatchesPointEvaluation) {
  const Volume v = make_marschner_lobb(20);
  for (int d = 1; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 0);
    const LevelView view = tree->view(0);
    std::mt19937 rng(d);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    double c[64];
    for (int n = 0; n < 50; ++n) {
      const int i = 5 + n % 7, j = 6, k = 4 + n % 3;
      const double u0[3] = {u(rng), u(rng), u(rng)}, u1[3] = {u(rng), u(rng), u(rng)};
      double b[10];
      dispatch_degree(d, [&](auto deg) {
        gather_cell<double, decltype(deg)::value>(view, i, j, k, c);
        ray_bernstein<double, decltype(deg)::value>(c, u0, u1, b);
      });
      for (double s : {0.0, 0.3, 0.77, 1.0}) {
        double p[3];
        for (int ax = 0; ax < 3; ++ax) p[ax] = view.cell_lo[ax] + (std::array<int, 3>{i, j, k}[static_cast<std::size_t>(ax)] + u0[ax] + s * (u1[ax] - u0[ax])) * view.h;
        const double expect = tree->evaluate(0, p[0], p[1], p[2]);
        // de Casteljau of b at s
        double tmp[10];
        for (int q = 0; q <= 3 * d; ++q) tmp[q] = b[q];
        for (int r = 1; r <= 3 * d; ++r)
          for (int q = 0; q <= 3 * d - r; ++q) tmp[q] = (1 - s) * tmp[q] + s * tmp[q + 1];
        EXPECT_NEAR(tmp[0], expect, 1e-5) << "degree " << d;
      }
    }
  }
}

}  // namespace
}  // namespace iso

namespace iso {
namespace {

// The cell's trivariate polynomial, in Bernstein and in power form over local coordinates, equals the field.
TEST(CellPolynomial, BernsteinAndPowerFormsMatchTheField) {
  const Volume v = make_marschner_lobb(16);
  for (int d = 1; d <= 3; ++d) {
    auto tree = test::build_tree(v, d, 0);
    const LevelView view = tree->view(0);
    const int R = d + 1;
    double c[64], bern[64], power[64];
    const int i = 5, j = 7, k = 6;
    dispatch_degree(d, [&](auto deg) {
      constexpr int D = decltype(deg)::value;
      gather_cell<double, D>(view, i, j, k, c);
      cell_bernstein<double, D>(c, bern);
      cell_power<double, D>(c, power);
    });
    auto bernstein_basis = [&](int r, double t) {
      double b = 1;
      for (int q = 1; q <= r; ++q) b = b * (d - r + q) / q;
      return b * std::pow(t, r) * std::pow(1 - t, d - r);
    };
    for (const auto& u : {std::array<double, 3>{0.1, 0.5, 0.9}, std::array<double, 3>{0.0, 1.0, 0.3},
                          std::array<double, 3>{0.77, 0.2, 0.45}}) {
      double fb = 0, fp = 0;
      for (int r3 = 0; r3 < R; ++r3)
        for (int r2 = 0; r2 < R; ++r2)
          for (int r1 = 0; r1 < R; ++r1) {
            const int n = r1 + R * (r2 + R * r3);
            fb += bern[n] * bernstein_basis(r1, u[0]) * bernstein_basis(r2, u[1]) * bernstein_basis(r3, u[2]);
            fp += power[n] * std::pow(u[0], r1) * std::pow(u[1], r2) * std::pow(u[2], r3);
          }
      const double expect = tree->evaluate(0, view.cell_lo[0] + i + u[0], view.cell_lo[1] + j + u[1], view.cell_lo[2] + k + u[2]);
      EXPECT_NEAR(fb, expect, 1e-6) << "degree " << d;
      EXPECT_NEAR(fp, expect, 1e-6) << "degree " << d;
    }
    // The Bernstein coefficients lie within the control coefficients' range (they are convex combinations).
    double lo = c[0], hi = c[0];
    for (int n = 0; n < R * R * R; ++n) {
      lo = std::min(lo, c[n]);
      hi = std::max(hi, c[n]);
    }
    for (int n = 0; n < R * R * R; ++n) {
      EXPECT_GE(bern[n], lo - 1e-9);
      EXPECT_LE(bern[n], hi + 1e-9);
    }
  }
}

}  // namespace
}  // namespace iso
