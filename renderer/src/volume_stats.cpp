#include "iso/volume_stats.h"

#include <algorithm>
#include <array>
#include <stdexcept>
#include <string>
#include <vector>

namespace iso {

double suggest_isovalue(const Volume& v) {
  const auto range = v.value_range();
  const double lo = range[0], hi = range[1];
  if (!(hi > lo)) return lo;
  constexpr int kBins = 256;
  std::array<double, kBins> hist{};
  const double scale = (kBins - 1) / (hi - lo);
  for (float s : v.samples) hist[static_cast<std::size_t>((s - lo) * scale)] += 1.0;
  double total = 0, sum_all = 0;
  for (int b = 0; b < kBins; ++b) {
    total += hist[static_cast<std::size_t>(b)];
    sum_all += b * hist[static_cast<std::size_t>(b)];
  }
  // Maximise the between-class variance w0·w1·(μ0 − μ1)².
  double w0 = 0, sum0 = 0, best = -1;
  int best_bin = kBins / 2;
  for (int b = 0; b < kBins - 1; ++b) {
    w0 += hist[static_cast<std::size_t>(b)];
    sum0 += b * hist[static_cast<std::size_t>(b)];
    const double w1 = total - w0;
    if (w0 <= 0 || w1 <= 0) continue;
    const double m0 = sum0 / w0, m1 = (sum_all - sum0) / w1;
    const double between = w0 * w1 * (m0 - m1) * (m0 - m1);
    if (between > best) {
      best = between;
      best_bin = b;
    }
  }
  return lo + (best_bin + 0.5) / scale;
}

}  // namespace iso

namespace iso {

Volume downsample_average(const Volume& v, int factor) {
  if (factor < 1) throw std::invalid_argument("downsample factor must be ≥ 1");
  if (factor == 1) return v;
  Volume out;
  for (int ax = 0; ax < 3; ++ax) {
    out.dims[ax] = (v.dims[ax] + factor - 1) / factor;
    out.spacing[ax] = v.spacing[ax] * factor;
  }
  if (out.dims[0] < 2 || out.dims[1] < 2 || out.dims[2] < 2)
    throw std::invalid_argument("downsampling by " + std::to_string(factor) + " leaves fewer than 2 samples on an axis");
  out.source = v.source + " averaged " + std::to_string(factor) + "³";
  out.unit = v.unit;
  out.modality = v.modality;
  out.description = v.description;
  out.warnings = v.warnings;
  if (v.orientation) {
    // Sample i of the average sits at the centre of its block: (i·F + (F−1)/2) original samples along each axis.
    out.orientation = v.orientation;
    for (int ax = 0; ax < 3; ++ax) {
      const double shift = 0.5 * (factor - 1) * v.spacing[ax];
      for (int c = 0; c < 3; ++c) out.orientation->origin[c] += shift * v.orientation->axes[ax][c];
    }
  }
  out.samples.assign(out.voxel_count(), 0.0f);
  for (int k = 0; k < out.dims[2]; ++k)
    for (int j = 0; j < out.dims[1]; ++j)
      for (int i = 0; i < out.dims[0]; ++i) {
        double sum = 0;
        int count = 0;
        for (int c = k * factor; c < std::min(v.dims[2], (k + 1) * factor); ++c)
          for (int b = j * factor; b < std::min(v.dims[1], (j + 1) * factor); ++b)
            for (int a = i * factor; a < std::min(v.dims[0], (i + 1) * factor); ++a) {
              sum += v.at(a, b, c);
              ++count;
            }
        out.at(i, j, k) = static_cast<float>(sum / count);
      }
  return out;
}

}  // namespace iso
