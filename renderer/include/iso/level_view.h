#pragma once
/// \file level_view.h
/// The plain, pointer-only view of one resolution level that the per-ray code reads. The same struct is filled
/// with host pointers (CPU backend) or device pointers (CUDA backend, later); it owns nothing.

#include <cstdint>

#include "iso/hd.h"

namespace iso {

/// Most min/max pyramid levels a view can carry: mip m covers 2^(m+1) cells, so 2^kMaxMips cells per axis.
constexpr int kMaxMips = 14;

/// Per-cell ranges are stored in steps of 1/kCellRangeSteps of their leaf block's range (one nibble each).
constexpr int kCellRangeSteps = 15;

/// One resolution level: a B-spline coefficient grid and a min/max pyramid of conservative bounds.
///
/// Cell (i, j, k) is the polynomial piece whose (d+1)³ coefficients are coef[(i..i+d), (j..j+d), (k..k+d)].
/// In level-0 index space it spans cell_lo + [i, i+1]·h (per axis), with h = 2^level. Leaf bounds cover blocks
/// of 2×2×2 cells; mip m covers 2^(m+1) cells per axis.
struct LevelView {
  /// The coefficients: float32 (coef), or fixed point over the level's range (coef16 or coef8, the others null):
  /// coefficient = q_lo + q·q_step (BuildOptions::coef_bits; cell_poly.h's gathers decode them).
  const float* coef = nullptr;
  const std::uint16_t* coef16 = nullptr;
  const std::uint8_t* coef8 = nullptr;
  float q_lo = 0, q_step = 0;
  int dims[3] = {0, 0, 0};     ///< coefficient grid size, x fastest
  int ncells[3] = {0, 0, 0};   ///< dims − degree
  double cell_lo[3] = {0, 0, 0};
  double h = 1.0;
  int degree = 3;  ///< the tree's degree; trace_ray<T, D> checks it against D (ISO_DCHECK)
  int mip_count = 0;
  int mip_dims[kMaxMips][3] = {};
  const float* mip_min[kMaxMips] = {};
  const float* mip_max[kMaxMips] = {};
  /// Per cell, the range of its Bernstein coefficients inside its leaf block's range: low nibble qmin, high nibble
  /// qmax, the range being block_min + [qmin, qmax]·(block_max − block_min)/15, rounded outwards. Stored by
  /// block, 8 bytes per leaf block (cell_range_index): a block's cells share one cache line instead of four.
  /// Tighter than the cell's B-spline coefficients (which the prefilter spreads): it rejects cells before the
  /// ray polynomial is built. Null for degree 1, whose coefficients are the Bernstein ones.
  const std::uint8_t* cell_range = nullptr;
  /// Per node of every mip (levels ≥ 1; null at level 0, which is exact): a bound of |F_level − F_0| over the
  /// node's region, so F_0 lies within [mip_min − mip_err, mip_max + mip_err] there. The error-bounded auto level
  /// traverses coarse levels with their bounds widened by it (no surface of level 0 is culled) and projects it
  /// through the gradient at a coarse hit to decide whether the hit is within its pixel budget.
  const float* mip_err[kMaxMips] = {};
};

/// A quantized coefficient's value: the one decoding rule of the build and of every gather.
ISO_HD_INLINE float dequantize(float lo, float step, float q) { return lo + step * q; }

/// Where cell (i, j, k)'s range byte is in a level's cell ranges, for leaf blocks of `leaf_dims` (mip 0): its
/// leaf block's 8 bytes, x fastest inside. The one definition of the layout, for the build and the per-ray code.
ISO_HD_INLINE long cell_range_index(const int* leaf_dims, int i, int j, int k) {
  const long block = i / 2 + static_cast<long>(leaf_dims[0]) * (j / 2 + static_cast<long>(leaf_dims[1]) * (k / 2));
  return block * 8 + (i & 1) + 2 * (j & 1) + 4 * (k & 1);
}
ISO_HD_INLINE long cell_range_index(const LevelView& v, int i, int j, int k) { return cell_range_index(v.mip_dims[0], i, j, k); }

}  // namespace iso
