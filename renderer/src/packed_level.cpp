// A level's arrays in one buffer (packed_level.h).
#include "iso/packed_level.h"

#include <stdexcept>
#include <string>

namespace iso {
namespace {
/// 64 floats: every array starts on a 256-byte boundary (aligned, coalesced loads on a GPU).
std::size_t padded(std::size_t floats) { return (floats + 63) / 64 * 64; }
std::size_t count(const std::array<int, 3>& d) {
  return static_cast<std::size_t>(d[0]) * static_cast<std::size_t>(d[1]) * static_cast<std::size_t>(d[2]);
}
}  // namespace

std::vector<std::array<int, 3>> mip_pyramid(const std::array<int, 3>& ncells) {
  std::array<int, 3> dims{};
  for (int ax = 0; ax < 3; ++ax) dims[ax] = (ncells[ax] + 1) / 2;
  std::vector<std::array<int, 3>> mips{dims};
  while (dims[0] > 1 || dims[1] > 1 || dims[2] > 1) {
    dims = {(dims[0] + 1) / 2, (dims[1] + 1) / 2, (dims[2] + 1) / 2};
    mips.push_back(dims);
  }
  if (mips.size() > static_cast<std::size_t>(kMaxMips))
    throw std::length_error("volume too large for the bounds pyramid (" + std::to_string(mips.size()) +
                            " mips; at most " + std::to_string(kMaxMips) + ", 2^14 cells per axis)");
  return mips;
}

PackedLevelLayout packed_layout(const std::array<int, 3>& dims, const std::vector<std::array<int, 3>>& mips,
                                bool cell_ranges, bool error_bounds, int coef_bits, bool compact_bounds) {
  if (mips.empty() || mips.size() > static_cast<std::size_t>(kMaxMips))
    throw std::length_error("a level needs 1 to " + std::to_string(kMaxMips) + " mips, not " +
                            std::to_string(mips.size()));
  PackedLevelLayout p;
  p.mip_count = static_cast<int>(mips.size());
  p.coef = 0;
  p.coef_count = count(dims);
  p.coef_bits = coef_bits;
  // Fixed-point coefficients take 2 or 1 bytes each: their region is counted in whole floats.
  std::size_t at = padded((p.coef_count * static_cast<std::size_t>(coef_bits) + 31) / 32);
  p.compact_bounds = compact_bounds;
  for (int m = 0; m < p.mip_count; ++m) {
    p.mip_count_of[m] = count(mips[static_cast<std::size_t>(m)]);
    if (compact_bounds) {
      // A pair of codes per node: 2 bytes (8-bit leaf codes) or 4 bytes (16-bit).
      p.mip_q[m] = at;
      at += padded(leaf_codes_8bit(p, m) ? (p.mip_count_of[m] + 1) / 2 : p.mip_count_of[m]);
      continue;
    }
    p.mip_min[m] = at;
    at += padded(p.mip_count_of[m]);
    p.mip_max[m] = at;
    at += padded(p.mip_count_of[m]);
  }
  p.has_cell_range = cell_ranges;
  if (cell_ranges) {
    p.cell_range = at;
    p.cell_range_bytes = 8 * p.mip_count_of[0];
    at += padded((p.cell_range_bytes + sizeof(float) - 1) / sizeof(float));
  }
  p.has_error = error_bounds;
  if (error_bounds)
    for (int m = 0; m < p.mip_count; ++m) {
      p.mip_err[m] = at;
      at += padded(p.mip_count_of[m]);
    }
  p.total_floats = at;
  return p;
}

LevelView packed_view(const LevelView& view, const PackedLevelLayout& p, const float* base) {
  LevelView v = view;
  v.coef = p.coef_bits == 32 ? base + p.coef : nullptr;
  v.coef16 = p.coef_bits == 16 ? reinterpret_cast<const std::uint16_t*>(base + p.coef) : nullptr;
  v.coef8 = p.coef_bits == 8 ? reinterpret_cast<const std::uint8_t*>(base + p.coef) : nullptr;
  v.leaf_q8 = nullptr;
  for (int m = 0; m < kMaxMips; ++m) {
    const bool here = m < p.mip_count;
    v.mip_min[m] = here && !p.compact_bounds ? base + p.mip_min[m] : nullptr;
    v.mip_max[m] = here && !p.compact_bounds ? base + p.mip_max[m] : nullptr;
    v.mip_q16[m] = here && p.compact_bounds && !leaf_codes_8bit(p, m) ? reinterpret_cast<const std::uint16_t*>(base + p.mip_q[m]) : nullptr;
  }
  if (p.compact_bounds && p.mip_count > 1) v.leaf_q8 = reinterpret_cast<const std::uint8_t*>(base + p.mip_q[0]);
  v.cell_range = p.has_cell_range ? reinterpret_cast<const std::uint8_t*>(base + p.cell_range) : nullptr;
  for (int m = 0; m < kMaxMips; ++m) v.mip_err[m] = p.has_error && m < p.mip_count ? base + p.mip_err[m] : nullptr;
  return v;
}

}  // namespace iso
