// Compact trees (BuildOptions::coef_bits): a level's coefficients as 16- or 8-bit fixed point over the level's
// coefficient range. The build rounds them in place first (each float becomes lo + q·step, exactly what the
// gather decodes), so that the bounds, cell ranges and error bounds computed after are those of the field that
// is rendered; once everything is built, the level's buffer is repacked with the integers in place of the floats,
// and its bounds with compact codes rounded outwards (LevelView::mip_q16, leaf_q8) in place of the float mips.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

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

namespace {

// A compact bound pair's codes for [lo, hi] over [base_lo, base_top] in `steps` steps, rounded outwards: the
// decoded range (decode_bound_pair, the per-ray code's) holds [lo, hi] with `margin` to spare, more than a
// device's rounding of the decoding differs from this host's (FMA contraction: an ulp or two of the magnitude).
// Code 0 and code `steps` decode to base_lo and base_top exactly, which hold every node's range.
struct CodePair {
  unsigned qmin, qmax;
};
CodePair outward_codes(float lo, float hi, float base_lo, float base_top, unsigned steps, float margin) {
  const float width = base_top - base_lo;
  CodePair c{0, steps};
  if (!(width > 0)) return c;  // a flat range: the codes' ends are the range itself
  const double scale = static_cast<double>(steps) / width;
  c.qmin = static_cast<unsigned>(std::clamp(std::floor((static_cast<double>(lo) - base_lo) * scale), 0.0, double(steps)));
  c.qmax = static_cast<unsigned>(std::clamp(std::ceil((static_cast<double>(hi) - base_lo) * scale), 0.0, double(steps)));
  const float fsteps = static_cast<float>(steps);
  float dlo, dhi;
  for (;;) {
    decode_bound_pair(base_lo, base_top, fsteps, static_cast<float>(c.qmin), static_cast<float>(c.qmax), dlo, dhi);
    if (c.qmin == 0 || dlo <= lo - margin) break;
    --c.qmin;
  }
  for (;;) {
    decode_bound_pair(base_lo, base_top, fsteps, static_cast<float>(c.qmin), static_cast<float>(c.qmax), dlo, dhi);
    if (c.qmax == steps || dhi >= hi + margin) break;
    ++c.qmax;
  }
  return c;
}

}  // namespace

void pack_compact(Level& level, int degree) {
  if (level.coef_bits == 32 || level.coef.empty()) return;
  const int bits = level.coef_bits;
  const int mips = level.layout.mip_count;
  const std::size_t leaves = level.layout.mip_count_of[0];
  // The level's bounds range is its root's: every node's range lies inside it.
  const float b_lo = level.mip_min[static_cast<std::size_t>(mips - 1)][0];
  const float b_top = level.mip_max[static_cast<std::size_t>(mips - 1)][0];
  const float margin = 16.0f * std::numeric_limits<float>::epsilon() * std::max(std::fabs(b_lo), std::fabs(b_top));
  // The 16-bit codes of every mip but an 8-bit leaf mip, and the leaf mip's decoded bounds.
  std::vector<std::vector<std::uint16_t>> q16(static_cast<std::size_t>(mips));
  std::vector<std::uint8_t> q8;
  std::vector<float> leaf_lo(leaves), leaf_hi(leaves);
  for (int m = mips - 1; m >= 0; --m) {
    const StoredArray<float> mn = level.mip_min[static_cast<std::size_t>(m)], mx = level.mip_max[static_cast<std::size_t>(m)];
    if (leaf_codes_8bit(level.layout, m)) continue;
    auto& out = q16[static_cast<std::size_t>(m)];
    out.resize(2 * mn.size());
    for (std::size_t n = 0; n < mn.size(); ++n) {
      const CodePair c = outward_codes(mn[n], mx[n], b_lo, b_top, 65535, margin);
      out[2 * n] = static_cast<std::uint16_t>(c.qmin);
      out[2 * n + 1] = static_cast<std::uint16_t>(c.qmax);
      if (m == 0) decode_bound_pair(b_lo, b_top, 65535.0f, float(c.qmin), float(c.qmax), leaf_lo[n], leaf_hi[n]);
    }
  }
  if (mips > 1) {
    const auto& ld = level.mip_dims[0];
    const auto& pd = level.mip_dims[1];
    q8.resize(2 * leaves);
    parallel_for(0, static_cast<std::size_t>(ld[2]), 1, [&](std::size_t kz) {
      const int k = static_cast<int>(kz);
      for (int j = 0; j < ld[1]; ++j)
        for (int i = 0; i < ld[0]; ++i) {
          const std::size_t n = static_cast<std::size_t>(i) + static_cast<std::size_t>(ld[0]) * (j + static_cast<std::size_t>(ld[1]) * k);
          const std::size_t parent = static_cast<std::size_t>(i / 2) + static_cast<std::size_t>(pd[0]) * (j / 2 + static_cast<std::size_t>(pd[1]) * (k / 2));
          float plo, phi;
          decode_bound_pair(b_lo, b_top, 65535.0f, q16[1][2 * parent], q16[1][2 * parent + 1], plo, phi);
          const CodePair c = outward_codes(level.mip_min[0][n], level.mip_max[0][n], plo, phi, 255, margin);
          q8[2 * n] = static_cast<std::uint8_t>(c.qmin);
          q8[2 * n + 1] = static_cast<std::uint8_t>(c.qmax);
          decode_bound_pair(plo, phi, 255.0f, float(c.qmin), float(c.qmax), leaf_lo[n], leaf_hi[n]);
        }
    });
  }
  // The cell ranges again, in nibbles of the decoded leaf bounds (what the per-ray code decodes them against),
  // from the cells' own ranges: no second rounding.
  build_cell_ranges_against(level, degree, {leaf_lo.data(), leaves}, {leaf_hi.data(), leaves});

  const PackedLevelLayout old_layout = level.layout;
  BigVector<float> old = std::move(level.storage);
  const StoredArray<float> old_coef{old.data() + old_layout.coef, old_layout.coef_count};
  level.allocate(level.dims, level.ncells, old_layout.has_cell_range, old_layout.has_error, bits, /*compact_bounds=*/true);
  const PackedLevelLayout& nl = level.layout;
  const float qlo = level.q_lo, qstep = level.q_step;
  auto code = [&](std::size_t i) {
    return static_cast<unsigned>(std::lround((static_cast<double>(old_coef[i]) - qlo) / qstep));
  };
  if (bits == 16)
    for (std::size_t i = 0; i < old_coef.size(); ++i) level.coef16[i] = static_cast<std::uint16_t>(code(i));
  else
    for (std::size_t i = 0; i < old_coef.size(); ++i) level.coef8[i] = static_cast<std::uint8_t>(code(i));
  for (int m = 0; m < mips; ++m) {
    const auto& q = q16[static_cast<std::size_t>(m)];
    if (!q.empty()) std::copy(q.begin(), q.end(), level.mip_q16[static_cast<std::size_t>(m)].begin());
  }
  if (!q8.empty()) std::copy(q8.begin(), q8.end(), level.leaf_q8.begin());
  level.b_lo = b_lo;
  level.b_top = b_top;
  if (old_layout.has_cell_range)
    std::memcpy(level.cell_range.data(), reinterpret_cast<const std::uint8_t*>(old.data() + old_layout.cell_range),
                old_layout.cell_range_bytes);
  if (old_layout.has_error)
    for (int m = 0; m < mips; ++m)
      std::memcpy(level.mip_err[static_cast<std::size_t>(m)].data(), old.data() + old_layout.mip_err[m],
                  nl.mip_count_of[m] * sizeof(float));
}

}  // namespace iso::detail
