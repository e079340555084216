#pragma once
/// \file depth_compare.h
/// The one comparison of a rendered depth map against a reference (the golden tests and `isowave bench` both
/// use it): depth errors in voxels along each pixel's ray, their median/p99/max, holes and false hits.

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "iso/camera.h"

namespace iso {

/// The percentile rule of every reported statistic: nearest rank. The q-quantile of n sorted values is the
/// value at rank ceil(q·n) (1-based, clamped to 1..n), so it is always one of the values (the median of an even
/// count is the lower middle one). NaN for an empty list. `sorted` must be ascending.
double nearest_rank(const std::vector<double>& sorted, double q);

struct DepthCompareInput {
  std::span<const float> depth;             ///< the renderer's s per pixel, +inf = no hit
  std::span<const double> reference;        ///< the reference's s per pixel, +inf = no hit
  std::span<const double> voxels_per_unit;  ///< per pixel |dir ⊘ spacing|: world distance along the ray → voxels
  std::span<const std::uint8_t> ignore;     ///< optional (empty = none): nonzero pixels are left out (e.g. marginal)
  /// Optional: true when the renderer's hit at distance s of pixel p lies on the surface. A hit the reference
  /// lacks, or one more than `in_front_voxels` in front of the reference's, is then a thin sheet the reference's
  /// sampling stepped over (right, counted apart), not a false hit or an error.
  std::function<bool(std::size_t pixel, double s)> on_surface;
  double in_front_voxels = 0.05;
};

struct DepthComparison {
  std::size_t reference_hits = 0;  ///< pixels (not ignored) where the reference hit
  std::size_t compared = 0;        ///< both hit (thin sheets excluded): the pixels the errors are over
  std::size_t holes = 0;           ///< the reference hit, the renderer missed
  std::size_t false_hits = 0;      ///< the renderer hit where the reference missed, not on a surface
  std::size_t thin_sheets = 0;     ///< see DepthCompareInput::on_surface
  std::size_t ignored = 0;         ///< pixels left out by the mask
  double median = 0, p99 = 0, max = 0;  ///< voxels, by nearest rank; NaN when nothing was compared
  std::vector<double> errors;      ///< every compared pixel's error in voxels, ascending
  /// Compared pixels whose error exceeds `voxels`.
  std::size_t over(double voxels) const;
};

/// Per pixel of `camera`'s image, |dir ⊘ spacing|: turns a depth difference along the pixel's ray into voxels.
std::vector<double> voxels_per_unit(const Camera& camera, const std::array<double, 3>& spacing);

/// Compares pixel by pixel; the spans must have the same length (throws std::invalid_argument otherwise).
DepthComparison compare_depth_maps(const DepthCompareInput& in);

}  // namespace iso
