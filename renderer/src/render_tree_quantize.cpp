// Compact trees (BuildOptions::coef_bits): a level's coefficients as 16- or 8-bit fixed point over the level's
// coefficient range. The build rounds them in place first (each float becomes lo + q·step, exactly what the
// gather decodes), so that the bounds, cell ranges and error bounds computed after are those of the field that
// is rendered; once everything is built, the level's buffer is repacked with the integers in place of the floats.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "iso/thread_pool.h"
#include "render_tree_detail.h"

namespace iso::detail {

void quantize_in_place(Level& level, int bits) {
  if (bits != 16 && bits != 8) throw std::invalid_argument("coefficient bits must be 32, 16 or 8, not " + std::to_string(bits));
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (const float c : level.coef) {
    lo = std::min(lo, c);
    hi = std::max(hi, c);
  }
  const double top = bits == 16 ? 65535.0 : 255.0;
  // A constant level still gets a positive step (every q is 0).
  const double step = hi > lo ? (static_cast<double>(hi) - lo) / top : 1.0;
  level.q_lo = lo;
  level.q_step = static_cast<float>(step);
  level.coef_bits = bits;
  const float qlo = level.q_lo, qstep = level.q_step;
  StoredArray<float> coef = level.coef;
  parallel_for(0, (coef.size() + 65535) / 65536, 1, [&](std::size_t chunk) {
    const std::size_t end = std::min(coef.size(), (chunk + 1) * 65536);
    for (std::size_t i = chunk * 65536; i < end; ++i) {
      // Round to nearest: the stored value is within step/2 of the coefficient (plus the float rounding).
      const double q = std::clamp(std::nearbyint((static_cast<double>(coef[i]) - qlo) / qstep), 0.0, top);
      coef[i] = dequantize(qlo, qstep, static_cast<float>(q));
    }
  });
}

void pack_coefficients(Level& level) {
  if (level.coef_bits == 32 || level.coef.empty()) return;
  const int bits = level.coef_bits;
  const PackedLevelLayout old_layout = level.layout;
  BigVector<float> old = std::move(level.storage);
  const StoredArray<float> old_coef{old.data() + old_layout.coef, old_layout.coef_count};
  // The new layout differs only in the coefficients' region: the arrays after it (each padded on its own) keep
  // their relative offsets, so they move as one block.
  level.allocate(level.dims, level.ncells, old_layout.has_cell_range, old_layout.has_error, bits);
  const PackedLevelLayout& nl = level.layout;
  if (old_layout.total_floats - old_layout.mip_min[0] != nl.total_floats - nl.mip_min[0])
    throw std::logic_error("pack_coefficients: the layouts' tails differ");
  std::memcpy(level.storage.data() + nl.mip_min[0], old.data() + old_layout.mip_min[0],
              (old_layout.total_floats - old_layout.mip_min[0]) * sizeof(float));
  const float qlo = level.q_lo, qstep = level.q_step;
  auto code = [&](std::size_t i) {
    return static_cast<unsigned>(std::lround((static_cast<double>(old_coef[i]) - qlo) / qstep));
  };
  if (bits == 16)
    for (std::size_t i = 0; i < old_coef.size(); ++i) level.coef16[i] = static_cast<std::uint16_t>(code(i));
  else
    for (std::size_t i = 0; i < old_coef.size(); ++i) level.coef8[i] = static_cast<std::uint8_t>(code(i));
}

}  // namespace iso::detail
