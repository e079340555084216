// Compression by thresholding wavelet details (CONVENTIONS §3): the dropped coefficients are zeroed and every
// level is rebuilt from what was kept.
#include <algorithm>
#include <cmath>
#include <limits>

#include "render_tree_detail.h"

namespace iso::detail {

void threshold_details(std::vector<Dwt3D<float>>& levels, double keep_fraction, double threshold, BuildStats& stats) {
  std::size_t total = 0;
  for (const auto& l : levels)
    for (int b = 1; b < 8; ++b) total += l.band[static_cast<std::size_t>(b)].size();
  stats.detail_coefficients = total;
  // A global magnitude cut that keeps the requested fraction (ties may keep a few more).
  float cut = static_cast<float>(threshold);
  if (keep_fraction < 1.0 && total > 0) {
    std::vector<float> mags;
    mags.reserve(total);
    for (const auto& l : levels)
      for (int b = 1; b < 8; ++b)
        for (float v : l.band[static_cast<std::size_t>(b)].data) mags.push_back(std::fabs(v));
    const std::size_t keep = static_cast<std::size_t>(std::llround(keep_fraction * static_cast<double>(total)));
    if (keep == 0) {
      cut = std::numeric_limits<float>::infinity();
    } else {
      std::nth_element(mags.begin(), mags.begin() + static_cast<std::ptrdiff_t>(total - keep), mags.end());
      cut = std::max(cut, mags[total - keep]);
    }
  }
  std::size_t kept = 0;
  for (auto& l : levels)
    for (int b = 1; b < 8; ++b)
      for (float& v : l.band[static_cast<std::size_t>(b)].data) {
        if (std::fabs(v) < cut || v == 0.0f) v = 0.0f;
        else ++kept;
      }
  stats.kept_details = kept;
  // Ratio over all stored wavelet coefficients: the coarsest approximation is always kept.
  const std::size_t approx = levels.empty() ? 0 : levels.back().band[0].size();
  stats.compression_ratio = static_cast<double>(total + approx) / static_cast<double>(kept + approx);
}

}  // namespace iso::detail
