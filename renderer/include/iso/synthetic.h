#pragma once
/// \file synthetic.h
/// Analytic test fields sampled on a grid: for tests, benchmarks and the default dataset.
/// Every generator places the field in index space so that the volume's centre is the object's centre.

#include <string>
#include <vector>

#include "iso/volume.h"

namespace iso {

/// A sphere as the quadric q(x) = |x − c|² (c the volume centre, in voxels): a degree ≥ 2 spline reproduces it
/// exactly (up to the border), so its isosurface q = r² is a sphere of radius r voxels.
Volume make_sphere(int n);
/// A general axis-aligned quadric a·x² + b·y² + c·z² about the centre (also reproduced by degree ≥ 2).
Volume make_quadric(int n, double a, double b, double c);
/// A linear ramp a·i + b·j + c·k + e (reproduced exactly at every level).
Volume make_ramp(int nx, int ny, int nz, double a, double b, double c, double e);
/// A torus about the z axis through the centre: value = distance to the core circle (major radius 0.3n,
/// minor surfaces at small values), in voxels.
Volume make_torus(int n);
/// Marschner–Lobb test signal (1994) on [−1,1]³ sampled n³, fM = 6, α = 0.25; values in [0,1]; the classic
/// isovalue is 0.5.
Volume make_marschner_lobb(int n);
/// 3D Shepp–Logan head phantom (Kak & Slaney's ellipsoids, with the modified contrasts used by most toolkits),
/// values in [0,1], n³.
Volume make_shepp_logan(int n);

/// Names accepted by make_synthetic: "sphere", "torus", "marschner-lobb", "shepp-logan", "ramp".
std::vector<std::string> synthetic_names();
/// "sphere" with size n; throws VolumeError on an unknown name or n outside [4, 1024].
Volume make_synthetic(const std::string& name, int n);

}  // namespace iso
