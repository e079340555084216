/// The analytic fields of synthetic.h against their closed forms.

#include "iso/synthetic.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>

using ::testing::HasSubstr;

namespace {

std::string error_of(const std::string& name, int n) {
  try {
    iso::make_synthetic(name, n);
  } catch (const iso::VolumeError& e) {
    return e.what();
  }
  ADD_FAILURE() << name << " " << n << " did not throw";
  return "";
}

}  // namespace

TEST(Synthetic, SphereIsSquaredDistanceFromTheCentre) {
  const iso::Volume odd = iso::make_sphere(33);
  EXPECT_EQ(odd.dims, (std::array<int, 3>{33, 33, 33}));
  EXPECT_EQ(odd.source, "synthetic sphere 33³");
  EXPECT_EQ(odd.at(16, 16, 16), 0.0f);
  EXPECT_EQ(odd.at(0, 0, 0), 3.0f * 16 * 16);
  EXPECT_EQ(odd.at(19, 12, 16), 9.0f + 16.0f);
  // Even n: the centre (n−1)/2 falls between samples.
  const iso::Volume even = iso::make_sphere(32);
  EXPECT_EQ(even.at(15, 16, 15), 0.75f);
  EXPECT_EQ(even.value_range()[0], 0.75f);
}

TEST(Synthetic, QuadricAndRamp) {
  const iso::Volume q = iso::make_quadric(9, 1.0, 2.0, 0.5);
  EXPECT_EQ(q.at(4, 4, 4), 0.0f);
  EXPECT_EQ(q.at(6, 3, 0), 1.0f * 4 + 2.0f * 1 + 0.5f * 16);

  const iso::Volume r = iso::make_ramp(5, 4, 3, 1.0, -2.0, 0.25, 7.0);
  EXPECT_EQ(r.dims, (std::array<int, 3>{5, 4, 3}));
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 5; ++i) EXPECT_EQ(r.at(i, j, k), static_cast<float>(i - 2.0 * j + 0.25 * k + 7.0));
}

TEST(Synthetic, TorusZeroSetIsTheCoreCircle) {
  const int n = 41;  // centre 20, major radius 12.3
  const iso::Volume t = iso::make_torus(n);
  EXPECT_NEAR(t.at(20, 20, 20), 0.3 * n, 1e-5);  // the centre is R from every point of the circle
  // Along +x through the centre the minimum sits at the sample nearest 20 + 12.3.
  int best = 20;
  for (int i = 20; i < n; ++i)
    if (t.at(i, 20, 20) < t.at(best, 20, 20)) best = i;
  EXPECT_EQ(best, 32);
  EXPECT_NEAR(t.at(32, 20, 20), 0.3, 1e-5);
  // Rotational symmetry about z: the same along −y.
  EXPECT_NEAR(t.at(20, 8, 20), 0.3, 1e-5);
  // Off the plane: distance √(0.3² + 4²).
  EXPECT_NEAR(t.at(32, 20, 24), std::hypot(0.3, 4.0), 1e-5);
}

TEST(Synthetic, MarschnerLobbRangeAndKnownValues) {
  const iso::Volume ml = iso::make_marschner_lobb(41);
  const auto range = ml.value_range();
  EXPECT_GE(range[0], 0.0f);
  EXPECT_LE(range[1], 1.0f);
  // At the origin r = 0 and z = 0: (1 − 0 + α(1 + cos 12π)) / (2(1 + α)) = 1.5 / 2.5
  EXPECT_NEAR(ml.at(20, 20, 20), 0.6, 1e-6);
  // At z = 1 on the axis: (1 − 1 + 2α) / 2.5 = 0.2; at z = −1: (2 + 2α) / 2.5 = 1
  EXPECT_NEAR(ml.at(20, 20, 40), 0.2, 1e-6);
  EXPECT_NEAR(ml.at(20, 20, 0), 1.0, 1e-6);
  // Symmetric in x and y
  EXPECT_FLOAT_EQ(ml.at(7, 20, 13), ml.at(20, 7, 13));
  EXPECT_FLOAT_EQ(ml.at(7, 11, 13), ml.at(33, 29, 13));
}

TEST(Synthetic, SheppLoganHead) {
  const int n = 65;  // index 32 is the origin; x = (i − 32) / 32
  const iso::Volume p = iso::make_shepp_logan(n);
  auto at = [&](double x, double y, double z) {
    auto idx = [](double c) { return static_cast<int>(std::lround((c + 1.0) * 32.0)); };
    return p.at(idx(x), idx(y), idx(z));
  };
  // Outside the head
  EXPECT_EQ(p.at(0, 0, 0), 0.0f);
  EXPECT_EQ(at(0.0, 0.0, 0.95), 0.0f);
  EXPECT_EQ(at(0.75, 0.0, 0.0), 0.0f);
  // The skull shell, between the outer and the inner ellipsoid, is the brightest: 1
  EXPECT_FLOAT_EQ(at(0.0, 0.90625, 0.0), 1.0f);
  EXPECT_FLOAT_EQ(at(0.0, -0.90625, 0.0), 1.0f);
  // Brain 0.2; inside it the brightest ellipsoid (number 5, centre (0, .35, −.15)) adds 0.1
  EXPECT_FLOAT_EQ(at(0.0, 0.0, 0.0), 0.2f);
  EXPECT_FLOAT_EQ(at(0.0, 0.34375, -0.15625), 0.3f);
  // Values: 0 (outside, ventricles), 0.2, 0.3 and 1, all in [0, 1]
  std::set<float> values(p.samples.begin(), p.samples.end());
  EXPECT_EQ(values, (std::set<float>{0.0f, 0.2f, 0.3f, 1.0f}));
  // Inside the inner skull nothing exceeds 0.3
  float inner_max = 0.0f;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const double x = (i - 32) / 32.0, y = (j - 32) / 32.0 + 0.0184, z = (k - 32) / 32.0;
        if (x * x / (0.6624 * 0.6624) + y * y / (0.874 * 0.874) + z * z / (0.78 * 0.78) < 0.95)
          inner_max = std::max(inner_max, p.at(i, j, k));
      }
  EXPECT_FLOAT_EQ(inner_max, 0.3f);
}

TEST(Synthetic, MakeSyntheticByName) {
  for (const std::string& name : iso::synthetic_names()) {
    const iso::Volume v = iso::make_synthetic(name, 8);
    EXPECT_EQ(v.dims, (std::array<int, 3>{8, 8, 8})) << name;
    EXPECT_EQ(v.samples.size(), 512u) << name;
    EXPECT_THAT(v.source, HasSubstr(name)) << name;
  }
  EXPECT_THAT(error_of("cube", 16), HasSubstr("unknown synthetic field \"cube\" (known: sphere, torus"));
  EXPECT_THAT(error_of("sphere", 3), HasSubstr("outside [4, 1024]"));
  EXPECT_THAT(error_of("sphere", 2000), HasSubstr("outside [4, 1024]"));
  EXPECT_THROW(iso::make_sphere(1), iso::VolumeError);
}
