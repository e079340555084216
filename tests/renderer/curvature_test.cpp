// Curvature of isosurfaces from the spline's gradient and Hessian (surface_color.h) against closed forms:
// spheres of several radii (mean 1/r, Gaussian 1/r²), on an anisotropic grid too, and a torus at its outer and
// inner equator; degree 2 and 3, float and double. The figures (median and p99 relative error) are printed for
// the README; the bars below are what the math allows, with a little room (see the comments).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "iso/cpu_renderer.h"
#include "iso/pick.h"
#include "iso/surface_color.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

/// Curvatures at level 0 of `tree` at a world point, by the per-ray code's own functions in precision T.
template <class T, int D>
bool curvature_at(const RenderTree& tree, const std::array<double, 3>& world, bool below, T& mean, T& gaussian) {
  const LevelView v = tree.view(0);
  const auto sp = tree.spacing();
  int cell[3];
  T u[3];
  for (int ax = 0; ax < 3; ++ax) {
    const double q = (world[static_cast<std::size_t>(ax)] / sp[static_cast<std::size_t>(ax)] - v.cell_lo[ax]) / v.h;
    cell[ax] = std::clamp(static_cast<int>(std::floor(q)), 0, v.ncells[ax] - 1);
    u[ax] = static_cast<T>(q - cell[ax]);
  }
  T c[(D + 1) * (D + 1) * (D + 1)];
  gather_cell<T, D>(v, cell[0], cell[1], cell[2], c);
  const T inv_scale[3] = {T(1 / (v.h * sp[0])), T(1 / (v.h * sp[1])), T(1 / (v.h * sp[2]))};
  return cell_curvature<T, D>(c, u, inv_scale, below, mean, gaussian);
}

struct Errors {
  double mean_median = 0, mean_p99 = 0, gauss_median = 0, gauss_p99 = 0;
};

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

/// Relative errors over `points` (world) against the expected mean/Gaussian curvature at each.
template <class T, int D, class Expected>
Errors measure(const RenderTree& tree, const std::vector<std::array<double, 3>>& points, bool below, Expected expected) {
  std::vector<double> em, eg;
  for (const auto& p : points) {
    T mean = 0, gauss = 0;
    EXPECT_TRUE((curvature_at<T, D>(tree, p, below, mean, gauss)));
    double km = 0, kg = 0;
    expected(p, km, kg);
    em.push_back(std::abs(double(mean) - km) / std::abs(km));
    eg.push_back(std::abs(double(gauss) - kg) / std::abs(kg));
  }
  return {quantile(em, 0.5), quantile(em, 0.99), quantile(eg, 0.5), quantile(eg, 0.99)};
}

/// A ball of radius r (world units) as the distance field |x − c| on a grid with `spacing`: not a polynomial,
/// so the spline's curvature carries the interpolation error, which shrinks as the radius grows in voxels.
Volume distance_ball(double r, std::array<double, 3> spacing, std::array<double, 3>& centre) {
  Volume v;
  for (int ax = 0; ax < 3; ++ax) {
    v.dims[static_cast<std::size_t>(ax)] = static_cast<int>(std::ceil((2 * r + 10) / spacing[static_cast<std::size_t>(ax)]));
    centre[static_cast<std::size_t>(ax)] = 0.5 * (v.dims[static_cast<std::size_t>(ax)] - 1) * spacing[static_cast<std::size_t>(ax)] + 0.31;
  }
  v.spacing = spacing;
  v.samples.resize(v.voxel_count());
  for (int k = 0; k < v.dims[2]; ++k)
    for (int j = 0; j < v.dims[1]; ++j)
      for (int i = 0; i < v.dims[0]; ++i)
        v.at(i, j, k) = static_cast<float>(std::hypot(i * spacing[0] - centre[0], j * spacing[1] - centre[1],
                                                      k * spacing[2] - centre[2]));
  return v;
}

std::vector<std::array<double, 3>> sphere_points(std::array<double, 3> c, double r, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  std::vector<std::array<double, 3>> out;
  while (static_cast<int>(out.size()) < count) {
    const double x = g(rng), y = g(rng), z = g(rng), l = std::hypot(x, y, z);
    if (l < 1e-9) continue;
    out.push_back({c[0] + r * x / l, c[1] + r * y / l, c[2] + r * z / l});
  }
  return out;
}

void report(const char* what, int degree, const char* precision, const Errors& e) {
  std::printf("[curvature] %-34s degree %d %-6s mean: median %.2e p99 %.2e  Gaussian: median %.2e p99 %.2e\n", what,
              degree, precision, e.mean_median, e.mean_p99, e.gauss_median, e.gauss_p99);
}

template <int D>
void check_distance_balls() {
  for (double r : {5.0, 10.0, 20.0}) {
    std::array<double, 3> c{};
    const Volume vol = distance_ball(r, {1, 1, 1}, c);
    const auto tree = test::build_tree(vol, D, 0);
    const auto pts = sphere_points(c, r, 2000, 7);
    auto exact = [r](const std::array<double, 3>&, double& km, double& kg) {
      km = 1 / r;
      kg = 1 / (r * r);
    };
    const Errors ef = measure<float, D>(*tree, pts, true, exact);
    const Errors ed = measure<double, D>(*tree, pts, true, exact);
    const std::string what = "distance ball r=" + std::to_string(static_cast<int>(r)) + " voxels";
    report(what.c_str(), D, "float", ef);
    report(what.c_str(), D, "double", ed);
    // The spline's interpolation error, not rounding, sets these (float and double agree to 3 digits): the
    // median falls about as 1/r² (degree 3: 1.8e-3, 7.9e-4, 2.2e-4 at r = 5, 10, 20), the p99 more slowly
    // (6.6e-3, 3.7e-3, 3.1e-3). The starting point was 1e-2 at r = 20, degree 3; the bars are the
    // measured p99 with a third of headroom.
    if (r == 20.0) {
      const double bar = D == 3 ? 4e-3 : 2.4e-2;
      EXPECT_LT(ed.mean_p99, bar);
      EXPECT_LT(ed.gauss_p99, 2 * bar);
      EXPECT_LT(ef.mean_p99, bar);
      EXPECT_LT(ef.gauss_p99, 2 * bar);
    }
    EXPECT_LT(ed.mean_median, D == 3 ? 2.5e-3 : 2.5e-2) << "r " << r;
  }
}

TEST(Curvature, DistanceBallsDegree3) { check_distance_balls<3>(); }
TEST(Curvature, DistanceBallsDegree2) { check_distance_balls<2>(); }

/// The ball |x − c|² < r² (world units) sampled on a grid with `spacing`: a quadric in index space too, which
/// degree ≥ 2 splines reproduce exactly away from the border, so only rounding is left.
Volume quadric_ball(std::array<int, 3> dims, std::array<double, 3> spacing, std::array<double, 3>& centre) {
  Volume v;
  v.dims = dims;
  v.spacing = spacing;
  for (int ax = 0; ax < 3; ++ax) centre[static_cast<std::size_t>(ax)] = 0.5 * (dims[static_cast<std::size_t>(ax)] - 1) * spacing[static_cast<std::size_t>(ax)] + 0.23;
  v.samples.resize(v.voxel_count());
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const double x = i * spacing[0] - centre[0], y = j * spacing[1] - centre[1], z = k * spacing[2] - centre[2];
        v.at(i, j, k) = static_cast<float>(x * x + y * y + z * z);
      }
  return v;
}

TEST(Curvature, QuadricBallIsExactUpToRounding) {
  // What is left is rounding of the float32 coefficients (values ~r² at the surface, so an error of ~r²·6e-8
  // each) seen through the Hessian (terms of 2): a relative error growing as r², measured p99 6.5e-6, 2.5e-5,
  // 9.7e-5 at r = 6, 11, 19 in double and float alike. The bars allow twice that at r = 19.
  std::array<double, 3> c{};
  const auto tree = test::build_tree(quadric_ball({80, 80, 80}, {1, 1, 1}, c), 3, 0);
  for (double r : {6.0, 11.0, 19.0}) {
    const auto pts = sphere_points(c, r, 500, 3);
    auto exact = [r](const std::array<double, 3>&, double& km, double& kg) {
      km = 1 / r;
      kg = 1 / (r * r);
    };
    const Errors ed = measure<double, 3>(*tree, pts, true, exact);
    const Errors ef = measure<float, 3>(*tree, pts, true, exact);
    report(("quadric ball r=" + std::to_string(int(r))).c_str(), 3, "double", ed);
    report(("quadric ball r=" + std::to_string(int(r))).c_str(), 3, "float", ef);
    EXPECT_LT(ed.mean_p99, 2e-4) << r;
    EXPECT_LT(ed.gauss_p99, 4e-4) << r;
    EXPECT_LT(ef.mean_p99, 1e-3) << r;
    EXPECT_LT(ef.gauss_p99, 2e-3) << r;
  }
}

TEST(Curvature, AnisotropicGridGivesWorldCurvature) {
  // Spacing (0.8, 1.3, 2.1): a world ball is an ellipsoid in index space, and only the Hessian's world scaling,
  // off-diagonal terms included, turns its curvature back into 1/r. Exact field (a quadric), so a scaling
  // mistake is not hidden under interpolation error.
  std::array<double, 3> c{};
  const auto tree = test::build_tree(quadric_ball({88, 56, 40}, {0.8, 1.3, 2.1}, c), 3, 0);
  const double r = 22.0;
  const auto pts = sphere_points(c, r, 2000, 11);
  auto exact = [r](const std::array<double, 3>&, double& km, double& kg) {
    km = 1 / r;
    kg = 1 / (r * r);
  };
  const Errors e = measure<double, 3>(*tree, pts, true, exact);
  report("anisotropic quadric r=22 (0.8,1.3,2.1)", 3, "double", e);
  EXPECT_LT(e.mean_p99, 2e-4);  // measured 8.5e-5: rounding, as QuadricBallIsExactUpToRounding
  EXPECT_LT(e.gauss_p99, 4e-4);
}

template <int D>
void check_torus() {
  constexpr int n = 96;
  const double m = 0.5 * (n - 1), major = 0.3 * n, a = 9.0;
  const auto tree = test::build_tree(make_torus(n), D, 0);
  for (bool outer : {true, false}) {
    std::vector<std::array<double, 3>> pts;
    for (int i = 0; i < 720; ++i) {
      const double phi = 2 * M_PI * (i + 0.37) / 720, rad = outer ? major + a : major - a;
      pts.push_back({m + rad * std::cos(phi), m + rad * std::sin(phi), m});
    }
    auto exact = [&](const std::array<double, 3>&, double& km, double& kg) {
      // Principal curvatures: 1/a around the tube; ±1/(R ± a) around the axis (a saddle on the inner equator).
      const double k2 = outer ? 1 / (major + a) : -1 / (major - a);
      km = 0.5 * (1 / a + k2);
      kg = k2 / a;
    };
    const Errors ef = measure<float, D>(*tree, pts, true, exact);
    const Errors ed = measure<double, D>(*tree, pts, true, exact);
    const char* what = outer ? "torus R=28.8 a=9 outer equator" : "torus R=28.8 a=9 inner equator";
    report(what, D, "float", ef);
    report(what, D, "double", ed);
    const double bar = D == 3 ? 1e-2 : 3e-2;
    EXPECT_LT(ed.mean_p99, bar) << what;
    EXPECT_LT(ed.gauss_p99, bar) << what;
    EXPECT_LT(ef.mean_p99, bar) << what;
    EXPECT_LT(ef.gauss_p99, bar) << what;
  }
}

TEST(Curvature, TorusEquatorsDegree3) { check_torus<3>(); }
TEST(Curvature, TorusEquatorsDegree2) { check_torus<2>(); }

TEST(Curvature, PickReportsTheSurfacesCurvature) {
  std::array<double, 3> c{};
  const Volume vol = distance_ball(20.0, {1, 1, 1}, c);
  const auto tree = test::build_tree(vol, 3, 0);
  FrameRequest r;
  r.isos = {IsoSurface{20.0}};
  r.inside = Inside::below;
  r.camera.eye = {c[0], c[1] - 120, c[2]};
  r.camera.target = {c[0], c[1], c[2]};
  r.camera.up = {0, 0, 1};
  r.camera.width = r.camera.height = 64;
  const PickHit h = pick_pixel(*tree, r, 31, 30);
  ASSERT_TRUE(h.hit);
  ASSERT_TRUE(h.has_curvature);
  EXPECT_NEAR(h.mean_curvature, 1 / 20.0, 2e-3 / 20.0);
  EXPECT_NEAR(h.gaussian_curvature, 1 / 400.0, 4e-3 / 400.0);
  r.inside = Inside::above;  // the same surface seen as the boundary of the outside: concave
  const PickHit o = pick_pixel(*tree, r, 31, 30);
  EXPECT_NEAR(o.mean_curvature, -1 / 20.0, 2e-3 / 20.0);
  EXPECT_NEAR(o.gaussian_curvature, 1 / 400.0, 4e-3 / 400.0);
}

TEST(Curvature, ColourByCurvatureShowsOneColourOnASphere) {
  // A frame coloured by mean curvature over [0, 2/r]: the whole sphere maps to the middle of the map. The
  // hits' colours then differ from the fixed colour's and vary only by shading (hue constant).
  std::array<double, 3> c{};
  const Volume vol = distance_ball(16.0, {1, 1, 1}, c);
  const auto tree = test::build_tree(vol, 3, 0);
  CpuRenderer renderer(tree);
  FrameRequest r;
  r.isos = {IsoSurface{16.0, {1, 1, 1}, 1}};
  r.inside = Inside::below;
  r.camera.eye = {c[0] + 70, c[1] - 90, c[2] + 40};
  r.camera.target = {c[0], c[1], c[2]};
  r.camera.up = {0, 0, 1};
  r.camera.width = r.camera.height = 96;
  r.color.by = ColorBy::mean_curvature;
  r.color.map = Colormap::coolwarm;
  r.color.auto_range = false;
  r.color.lo = 0;
  r.color.hi = 2 / 16.0;
  Frame f;
  renderer.render(r, f);
  float mid[3];
  colormap_rgb<float>(kMapCoolwarm, 0.5f, mid);  // grey 0.865: a flat hue
  int hits = 0;
  for (std::size_t p = 0; p < f.depth.size(); ++p) {
    if (!std::isfinite(f.depth[p])) continue;
    ++hits;
    const int rr = f.rgb[3 * p], gg = f.rgb[3 * p + 1], bb = f.rgb[3 * p + 2];
    // The middle of cool-warm is neutral grey: red, green and blue within rounding of each other (the white
    // specular term adds to all three alike). A wrong curvature lands on a blue or red part of the map.
    EXPECT_LE(std::max({rr, gg, bb}) - std::min({rr, gg, bb}), 3) << "pixel " << p;
    if (std::max({rr, gg, bb}) - std::min({rr, gg, bb}) > 3) break;
  }
  EXPECT_GT(hits, 800);
}

}  // namespace
}  // namespace iso
