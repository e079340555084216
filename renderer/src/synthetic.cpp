/// \file synthetic.cpp
/// Analytic fields sampled on a grid (synthetic.h). All of them are exact functions of the sample index, so tests
/// can compare a rendered surface with the closed form.

#include "iso/synthetic.h"

#include <cmath>
#include <numbers>
#include <string>

namespace iso {

namespace {

/// An n³ volume with its source description, filled by f(i, j, k).
template <typename F>
Volume sample_grid(int nx, int ny, int nz, const std::string& what, F&& f) {
  Volume v;
  v.dims = {nx, ny, nz};
  check_dims(v.dims, what);
  v.source = what;
  v.samples.resize(v.voxel_count());
  std::size_t at = 0;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) v.samples[at++] = static_cast<float>(f(i, j, k));
  return v;
}

std::string cube_name(const std::string& name, int n) { return "synthetic " + name + " " + std::to_string(n) + "³"; }

/// Index → [−1, 1] (the first sample at −1, the last at +1), as phantom3d and the Marschner–Lobb papers sample.
double unit_coord(int i, int n) { return -1.0 + 2.0 * static_cast<double>(i) / static_cast<double>(n - 1); }

/// One ellipsoid of the phantom: additive intensity, semi-axes, centre, Euler angles (degrees, z-x-z).
struct Ellipsoid {
  double value, a, b, c, x0, y0, z0, phi, theta, psi;
};

/// Kak & Slaney's 3D head with the higher-contrast intensities of Toft (the "Modified Shepp-Logan" of
/// Schabel's phantom3d and of most toolkits). Skull 1, brain 0.2, ventricles 0, small features 0.3.
constexpr Ellipsoid kSheppLogan[] = {
    {1.0, 0.6900, 0.920, 0.810, 0.00, 0.0000, 0.00, 0, 0, 0},
    {-0.8, 0.6624, 0.874, 0.780, 0.00, -0.0184, 0.00, 0, 0, 0},
    {-0.2, 0.1100, 0.310, 0.220, 0.22, 0.0000, 0.00, -18, 0, 10},
    {-0.2, 0.1600, 0.410, 0.280, -0.22, 0.0000, 0.00, 18, 0, 10},
    {0.1, 0.2100, 0.250, 0.410, 0.00, 0.3500, -0.15, 0, 0, 0},
    {0.1, 0.0460, 0.046, 0.050, 0.00, 0.1000, 0.25, 0, 0, 0},
    {0.1, 0.0460, 0.046, 0.050, 0.00, -0.1000, 0.25, 0, 0, 0},
    {0.1, 0.0460, 0.023, 0.050, -0.08, -0.6050, 0.00, 0, 0, 0},
    {0.1, 0.0230, 0.023, 0.020, 0.00, -0.6060, 0.00, 0, 0, 0},
    {0.1, 0.0230, 0.046, 0.020, 0.06, -0.6050, 0.00, 0, 0, 0},
};

}  // namespace

Volume make_sphere(int n) {
  const double c = 0.5 * (n - 1);
  return sample_grid(n, n, n, cube_name("sphere", n), [c](int i, int j, int k) {
    const double x = i - c, y = j - c, z = k - c;
    return x * x + y * y + z * z;
  });
}

Volume make_quadric(int n, double a, double b, double c) {
  const double m = 0.5 * (n - 1);
  return sample_grid(n, n, n, cube_name("quadric", n), [=](int i, int j, int k) {
    const double x = i - m, y = j - m, z = k - m;
    return a * x * x + b * y * y + c * z * z;
  });
}

Volume make_ramp(int nx, int ny, int nz, double a, double b, double c, double e) {
  const std::string what =
      "synthetic ramp " + std::to_string(nx) + "×" + std::to_string(ny) + "×" + std::to_string(nz);
  return sample_grid(nx, ny, nz, what, [=](int i, int j, int k) { return a * i + b * j + c * k + e; });
}

Volume make_torus(int n) {
  const double m = 0.5 * (n - 1);
  const double major = 0.3 * n;
  return sample_grid(n, n, n, cube_name("torus", n), [=](int i, int j, int k) {
    // Distance to the core circle: the in-plane distance to the ring, then Pythagoras with the height.
    const double x = i - m, y = j - m, z = k - m;
    const double ring = std::hypot(x, y) - major;
    return std::sqrt(ring * ring + z * z);
  });
}

Volume make_marschner_lobb(int n) {
  // ρ(x,y,z) = (1 − sin(πz/2) + α(1 + cos(2π fM cos(πr/2)))) / (2(1 + α)),  r = √(x² + y²)
  constexpr double kFm = 6.0, kAlpha = 0.25, kPi = std::numbers::pi;
  return sample_grid(n, n, n, cube_name("marschner-lobb", n), [n](int i, int j, int k) {
    const double x = unit_coord(i, n), y = unit_coord(j, n), z = unit_coord(k, n);
    const double r = std::sqrt(x * x + y * y);
    const double rho_r = std::cos(2.0 * kPi * kFm * std::cos(kPi * r / 2.0));
    return (1.0 - std::sin(kPi * z / 2.0) + kAlpha * (1.0 + rho_r)) / (2.0 * (1.0 + kAlpha));
  });
}

Volume make_shepp_logan(int n) {
  // Precompute each ellipsoid's rotation (phantom3d's z-x-z Euler matrix). As in phantom3d, the point is rotated
  // first and the centre subtracted in the rotated frame; only ellipsoids 3 and 4 are rotated.
  struct Prepared {
    double value, inv_a2, inv_b2, inv_c2, x0, y0, z0;
    double m[3][3];
  };
  Prepared prepared[std::size(kSheppLogan)];
  for (std::size_t e = 0; e < std::size(kSheppLogan); ++e) {
    const Ellipsoid& s = kSheppLogan[e];
    const double deg = std::numbers::pi / 180.0;
    const double cphi = std::cos(s.phi * deg), sphi = std::sin(s.phi * deg);
    const double cth = std::cos(s.theta * deg), sth = std::sin(s.theta * deg);
    const double cpsi = std::cos(s.psi * deg), spsi = std::sin(s.psi * deg);
    prepared[e] = {s.value, 1.0 / (s.a * s.a), 1.0 / (s.b * s.b), 1.0 / (s.c * s.c), s.x0, s.y0, s.z0,
                   {{cpsi * cphi - cth * sphi * spsi, cpsi * sphi + cth * cphi * spsi, spsi * sth},
                    {-spsi * cphi - cth * sphi * cpsi, -spsi * sphi + cth * cphi * cpsi, cpsi * sth},
                    {sth * sphi, -sth * cphi, cth}}};
  }
  return sample_grid(n, n, n, cube_name("shepp-logan", n), [&prepared, n](int i, int j, int k) {
    const double x = unit_coord(i, n), y = unit_coord(j, n), z = unit_coord(k, n);
    double value = 0.0;
    for (const Prepared& p : prepared) {
      const double u = p.m[0][0] * x + p.m[0][1] * y + p.m[0][2] * z - p.x0;
      const double v = p.m[1][0] * x + p.m[1][1] * y + p.m[1][2] * z - p.y0;
      const double w = p.m[2][0] * x + p.m[2][1] * y + p.m[2][2] * z - p.z0;
      if (u * u * p.inv_a2 + v * v * p.inv_b2 + w * w * p.inv_c2 <= 1.0) value += p.value;
    }
    // Sums such as 1 − 0.8 − 0.2 should be exactly 0, not −1e−17: snap the rounding residue of the additions.
    return std::abs(value) < 1e-9 ? 0.0 : value;
  });
}

std::vector<std::string> synthetic_names() { return {"sphere", "torus", "marschner-lobb", "shepp-logan", "ramp"}; }

Volume make_synthetic(const std::string& name, int n) {
  if (n < 4 || n > 1024)
    throw VolumeError("synth:" + name + ":" + std::to_string(n) + ": size " + std::to_string(n) +
                      " is outside [4, 1024]");
  if (name == "sphere") return make_sphere(n);
  if (name == "torus") return make_torus(n);
  if (name == "marschner-lobb") return make_marschner_lobb(n);
  if (name == "shepp-logan") return make_shepp_logan(n);
  if (name == "ramp") return make_ramp(n, n, n, 1.0, 0.5, 0.25, 0.0);
  std::string names;
  for (const std::string& s : synthetic_names()) names += (names.empty() ? "" : ", ") + s;
  throw VolumeError("synth:" + name + ": unknown synthetic field \"" + name + "\" (known: " + names + ")");
}

}  // namespace iso
