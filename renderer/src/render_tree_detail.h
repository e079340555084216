#pragma once
// Internal steps of the render-tree build, split out so each file keeps to one idea.
#include <vector>

#include "iso/render_tree.h"

namespace iso::detail {

/// Computes the leaf block bounds (2×2×2 cells, from the min/max of the cells' tensor Bernstein coefficients: by
/// the convex-hull property no value of the field in the block lies outside them), the min/max pyramid above and,
/// where the level's layout has them, the cell ranges; into the arrays Level::allocate laid out.
void build_bounds(Level& level, int degree);
/// Only the leaf blocks' min and max (mip 0) of build_bounds, into level.mip_min[0] and level.mip_max[0].
void build_leaf_bounds(Level& level, int degree);

/// Rounds the level's float coefficients to `bits`-bit (16 or 8) fixed point over their range, in place (each
/// becomes dequantize(q_lo, q_step, q)), and records the fixed point in the level (render_tree_quantize.cpp).
void quantize_in_place(Level& level, int bits);
/// Repacks a level rounded by quantize_in_place with the codes in place of the float coefficients and compact
/// bounds (16-bit codes, 8-bit for the leaf blocks, rounded outwards) in place of the float mips, its cell ranges
/// requantized against the decoded leaf bounds. After everything that reads the floats at build time.
void pack_compact(Level& level, int degree);
/// The cell ranges of build_bounds quantized against `block_lo`/`block_hi` (one per leaf block, each holding
/// the block's range) instead of the blocks' own bounds; the level's mips are left as they are.
void build_cell_ranges_against(Level& level, int degree, StoredArray<const float> block_lo, StoredArray<const float> block_hi);

/// Each coarse level's error bounds against level 0 (Level::mip_err, render_tree_error.cpp), from the levels as
/// stored: levels[j] for j ≥ 1 must have been allocated with them.
void build_error_bounds(std::vector<Level>& levels, int degree);

/// Zeroes detail coefficients: below `threshold` in magnitude, and outside the largest `keep_fraction` of all
/// details over every level. Fills the detail counts and the compression ratio of `stats`.
void threshold_details(std::vector<Dwt3D<float>>& levels, double keep_fraction, double threshold, BuildStats& stats);

}  // namespace iso::detail
