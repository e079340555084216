#include "iso/volume_stats.h"

#include <array>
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
