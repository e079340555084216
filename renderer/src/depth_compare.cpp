// Depth-map comparison shared by the golden tests and the bench (depth_compare.h).
#include "iso/depth_compare.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace iso {

double nearest_rank(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}

std::size_t DepthComparison::over(double voxels) const {
  return static_cast<std::size_t>(errors.end() - std::upper_bound(errors.begin(), errors.end(), voxels));
}

std::vector<double> voxels_per_unit(const Camera& camera, const std::array<double, 3>& spacing) {
  const CameraFrame<double> fr = make_frame<double>(camera);
  std::vector<double> out(static_cast<std::size_t>(camera.width) * static_cast<std::size_t>(camera.height));
  for (int py = 0; py < camera.height; ++py)
    for (int px = 0; px < camera.width; ++px) {
      const Vec3<double> d = pixel_ray(fr, static_cast<double>(px), static_cast<double>(py)).dir;
      out[static_cast<std::size_t>(py) * static_cast<std::size_t>(camera.width) + static_cast<std::size_t>(px)] =
          length(Vec3<double>{d.x / spacing[0], d.y / spacing[1], d.z / spacing[2]});
    }
  return out;
}

DepthComparison compare_depth_maps(const DepthCompareInput& in) {
  const std::size_t n = in.depth.size();
  if (in.reference.size() != n || in.voxels_per_unit.size() != n || (!in.ignore.empty() && in.ignore.size() != n))
    throw std::invalid_argument("compare_depth_maps: depth, reference, voxels_per_unit and ignore differ in size");
  DepthComparison r;
  r.errors.reserve(n);
  for (std::size_t p = 0; p < n; ++p) {
    if (!in.ignore.empty() && in.ignore[p] != 0) {
      ++r.ignored;
      continue;
    }
    const double want = in.reference[p], got = in.depth[p];
    const bool ref_hit = std::isfinite(want), hit = std::isfinite(got);
    if (ref_hit) ++r.reference_hits;
    if (ref_hit && !hit) {
      ++r.holes;
    } else if (!ref_hit && hit) {
      if (in.on_surface && in.on_surface(p, got)) ++r.thin_sheets;
      else ++r.false_hits;
    } else if (ref_hit) {
      const double err = std::fabs(got - want) * in.voxels_per_unit[p];
      if (got < want && err > in.in_front_voxels && in.on_surface && in.on_surface(p, got)) {
        ++r.thin_sheets;
        continue;
      }
      r.errors.push_back(err);
    }
  }
  std::sort(r.errors.begin(), r.errors.end());
  r.compared = r.errors.size();
  r.median = nearest_rank(r.errors, 0.5);
  r.p99 = nearest_rank(r.errors, 0.99);
  r.max = r.errors.empty() ? std::numeric_limits<double>::quiet_NaN() : r.errors.back();
  return r;
}

}  // namespace iso
