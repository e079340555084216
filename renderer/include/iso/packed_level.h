#pragma once
/// \file packed_level.h
/// One resolution level as one offset-addressed buffer: the coefficients, then each mip's min and max arrays, then
/// the per-cell ranges (bytes), at 256-byte aligned float offsets. A backend that copies levels elsewhere (the
/// CUDA backend, to device memory)
/// packs a level with one pass and one copy, and its view is the level's LevelView with each pointer replaced by
/// base + offset. The CPU tests render through packed views to check the layout the GPU relies on.

#include <cstddef>

#include "iso/level_view.h"
#include "iso/render_tree.h"

namespace iso {

struct PackedLevelLayout {
  std::size_t coef = 0;                 ///< float offsets
  std::size_t mip_min[kMaxMips] = {};
  std::size_t mip_max[kMaxMips] = {};
  std::size_t cell_range = 0;           ///< float offset of the per-cell nibbles (bytes), when the level has them
  bool has_cell_range = false;
  int mip_count = 0;
  std::size_t total_floats = 0;
  std::size_t bytes() const { return total_floats * sizeof(float); }
};

PackedLevelLayout packed_layout(const Level& level);
/// Copies `level` into `dst` (at least layout.total_floats floats) at the layout's offsets.
void pack_level(const Level& level, const PackedLevelLayout& layout, float* dst);
/// `view` (the level's own) with its arrays at `base` + the layout's offsets; `base` may be a device pointer.
LevelView packed_view(const LevelView& view, const PackedLevelLayout& layout, const float* base);

}  // namespace iso
