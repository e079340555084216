// A level's arrays in one buffer (packed_level.h).
#include "iso/packed_level.h"

#include <cstring>
#include <stdexcept>

namespace iso {
namespace {
/// 64 floats: every array starts on a 256-byte boundary (aligned, coalesced loads on a GPU).
std::size_t padded(std::size_t floats) { return (floats + 63) / 64 * 64; }
}  // namespace

PackedLevelLayout packed_layout(const Level& level) {
  if (level.mip_min.size() > static_cast<std::size_t>(kMaxMips) || level.mip_min.size() != level.mip_max.size())
    throw std::invalid_argument("level has " + std::to_string(level.mip_min.size()) + " mips; at most " +
                                std::to_string(kMaxMips) + " fit a view");
  PackedLevelLayout p;
  p.mip_count = static_cast<int>(level.mip_min.size());
  p.coef = 0;
  std::size_t at = padded(level.coef.size());
  for (int m = 0; m < p.mip_count; ++m) {
    p.mip_min[m] = at;
    at += padded(level.mip_min[static_cast<std::size_t>(m)].size());
    p.mip_max[m] = at;
    at += padded(level.mip_max[static_cast<std::size_t>(m)].size());
  }
  p.has_cell_range = !level.cell_range.empty();
  if (p.has_cell_range) {
    p.cell_range = at;
    at += padded((level.cell_range.size() + sizeof(float) - 1) / sizeof(float));
  }
  p.total_floats = at;
  return p;
}

void pack_level(const Level& level, const PackedLevelLayout& p, float* dst) {
  std::memcpy(dst + p.coef, level.coef.data(), level.coef.size() * sizeof(float));
  for (int m = 0; m < p.mip_count; ++m) {
    const auto& lo = level.mip_min[static_cast<std::size_t>(m)];
    const auto& hi = level.mip_max[static_cast<std::size_t>(m)];
    std::memcpy(dst + p.mip_min[m], lo.data(), lo.size() * sizeof(float));
    std::memcpy(dst + p.mip_max[m], hi.data(), hi.size() * sizeof(float));
  }
  if (p.has_cell_range) std::memcpy(dst + p.cell_range, level.cell_range.data(), level.cell_range.size());
}

LevelView packed_view(const LevelView& view, const PackedLevelLayout& p, const float* base) {
  LevelView v = view;
  v.coef = base + p.coef;
  for (int m = 0; m < p.mip_count; ++m) {
    v.mip_min[m] = base + p.mip_min[m];
    v.mip_max[m] = base + p.mip_max[m];
  }
  v.cell_range = p.has_cell_range ? reinterpret_cast<const std::uint8_t*>(base + p.cell_range) : nullptr;
  return v;
}

}  // namespace iso
