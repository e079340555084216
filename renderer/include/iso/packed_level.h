#pragma once
/// \file packed_level.h
/// How one resolution level lies in its one buffer: the coefficients, then each mip's min and max arrays (or a
/// compact tree's code pairs), then the per-cell ranges (bytes), then the error bounds, each at a 256-byte aligned offset. The render tree stores every level this way
/// (Level::storage), so a backend that keeps levels elsewhere (the CUDA backend, in device memory) copies a level
/// with one copy, and its view there is the level's LevelView with each pointer replaced by base + offset.

#include <array>
#include <cstddef>
#include <vector>

#include "iso/level_view.h"

namespace iso {

struct PackedLevelLayout {
  std::size_t coef = 0;                 ///< float offsets
  int coef_bits = 32;                   ///< 32: floats; 16 or 8: fixed point (LevelView::coef16, coef8)
  std::size_t mip_min[kMaxMips] = {};
  std::size_t mip_max[kMaxMips] = {};
  std::size_t cell_range = 0;           ///< float offset of the per-cell nibbles (bytes), when the level has them
  bool has_cell_range = false;
  std::size_t mip_err[kMaxMips] = {};   ///< float offsets of the error bounds (LevelView::mip_err), when present
  bool has_error = false;
  /// Compact bounds (LevelView::mip_q16, leaf_q8) in place of the float mips: mip_q[m] is the float offset of
  /// mip m's code pairs (8-bit for the leaf mip when it has a parent, 16-bit otherwise); mip_min/max unused.
  bool compact_bounds = false;
  std::size_t mip_q[kMaxMips] = {};
  int mip_count = 0;
  std::size_t coef_count = 0;           ///< coefficients, and elements in each array (the padding excluded)
  std::size_t mip_count_of[kMaxMips] = {};
  std::size_t cell_range_bytes = 0;
  std::size_t total_floats = 0;
  std::size_t bytes() const { return total_floats * sizeof(float); }
};

/// The mip pyramid of a level with `ncells` cells: mip 0 holds the leaf blocks of 2×2×2 cells, each next mip
/// halves every axis (rounding up) down to one block. Throws std::length_error past kMaxMips.
std::vector<std::array<int, 3>> mip_pyramid(const std::array<int, 3>& ncells);

/// The layout of a level with coefficient grid `dims` and the given mips; `cell_ranges` adds 8 bytes per leaf
/// block (LevelView::cell_range), `error_bounds` one float per node of every mip (LevelView::mip_err).
PackedLevelLayout packed_layout(const std::array<int, 3>& dims, const std::vector<std::array<int, 3>>& mips,
                                bool cell_ranges, bool error_bounds = false, int coef_bits = 32,
                                bool compact_bounds = false);

/// Whether mip m of a compact layout holds 8-bit codes (the leaf mip of a pyramid of more than one mip).
inline bool leaf_codes_8bit(const PackedLevelLayout& p, int m) { return m == 0 && p.mip_count > 1; }

/// `view` (a level's own) with its arrays at `base` + the layout's offsets; `base` may be a device pointer.
LevelView packed_view(const LevelView& view, const PackedLevelLayout& layout, const float* base);

}  // namespace iso
