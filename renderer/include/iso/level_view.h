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
  /// Float bounds per node of every mip (null in a compact tree, which has the codes below instead).
  const float* mip_min[kMaxMips] = {};
  const float* mip_max[kMaxMips] = {};
  /// A compact tree's bounds (BuildOptions::coef_bits < 32), rounded outwards at build (node_bounds decodes
  /// them): (min, max) code pairs per node, 16-bit over the level's bounds range [b_lo, b_top] for every mip but
  /// the leaf one, and 8-bit over the parent node's decoded range for the leaf blocks (leaf_q8; when the leaf mip
  /// is the root, it has 16-bit codes too). A quarter of the float bounds' memory for the leaves, half above.
  const std::uint16_t* mip_q16[kMaxMips] = {};
  const std::uint8_t* leaf_q8 = nullptr;
  float b_lo = 0, b_top = 0;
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

/// The decoding of a compact bound pair over [lo, top] in `steps` steps: code 0 is lo and code `steps` is top
/// exactly (the build rounds every node's range outwards onto these values, with a margin for the rounding of
/// this arithmetic on any device, so a decoded range always holds the node's true one).
ISO_HD_INLINE void decode_bound_pair(float lo, float top, float steps, float qmin, float qmax, float& out_lo, float& out_hi) {
  const float step = (top - lo) * (1.0f / steps);
  out_lo = lo + step * qmin;
  out_hi = top - step * (steps - qmax);
}

/// Node `idx` = (i, j, k) of mip m's bounds: the float ones, or a compact tree's codes decoded (a leaf block's
/// through its parent's). The one reading of the bounds for the traversals and the cell ranges.
ISO_HD_INLINE void node_bounds(const LevelView& v, int m, int i, int j, int k, long idx, float& lo, float& hi) {
  if (v.mip_min[m] != nullptr) {
    lo = v.mip_min[m][idx];
    hi = v.mip_max[m][idx];
    return;
  }
  if (m == 0 && v.leaf_q8 != nullptr) {
    const long parent = (i >> 1) + static_cast<long>(v.mip_dims[1][0]) * ((j >> 1) + static_cast<long>(v.mip_dims[1][1]) * (k >> 1));
    float plo, phi;
    decode_bound_pair(v.b_lo, v.b_top, 65535.0f, v.mip_q16[1][2 * parent], v.mip_q16[1][2 * parent + 1], plo, phi);
    decode_bound_pair(plo, phi, 255.0f, v.leaf_q8[2 * idx], v.leaf_q8[2 * idx + 1], lo, hi);
    return;
  }
  decode_bound_pair(v.b_lo, v.b_top, 65535.0f, v.mip_q16[m][2 * idx], v.mip_q16[m][2 * idx + 1], lo, hi);
}

/// node_bounds from the node's index alone (host code and tests; the traversals know (i, j, k) already).
inline void node_bounds_at(const LevelView& v, int m, long idx, float& lo, float& hi) {
  const long nx = v.mip_dims[m][0], ny = v.mip_dims[m][1];
  node_bounds(v, m, static_cast<int>(idx % nx), static_cast<int>((idx / nx) % ny), static_cast<int>(idx / (nx * ny)), idx, lo, hi);
}

/// Where cell (i, j, k)'s range byte is in a level's cell ranges, for leaf blocks of `leaf_dims` (mip 0): its
/// leaf block's 8 bytes, x fastest inside. The one definition of the layout, for the build and the per-ray code.
ISO_HD_INLINE long cell_range_index(const int* leaf_dims, int i, int j, int k) {
  const long block = i / 2 + static_cast<long>(leaf_dims[0]) * (j / 2 + static_cast<long>(leaf_dims[1]) * (k / 2));
  return block * 8 + (i & 1) + 2 * (j & 1) + 4 * (k & 1);
}
ISO_HD_INLINE long cell_range_index(const LevelView& v, int i, int j, int k) { return cell_range_index(v.mip_dims[0], i, j, k); }

}  // namespace iso
