#pragma once
// Internal steps of the render-tree build, split out so each file keeps to one idea.
#include <vector>

#include "iso/render_tree.h"

namespace iso::detail {

/// Computes the leaf block bounds (2×2×2 cells, from the min/max of the cells' tensor Bernstein coefficients: by
/// the convex-hull property no value of the field in the block lies outside them), the min/max pyramid above and,
/// where the level's layout has them, the cell ranges; into the arrays Level::allocate laid out.
void build_bounds(Level& level, int degree);

/// Zeroes detail coefficients: below `threshold` in magnitude, and outside the largest `keep_fraction` of all
/// details over every level. Fills the detail counts and the compression ratio of `stats`.
void threshold_details(std::vector<Dwt3D<float>>& levels, double keep_fraction, double threshold, BuildStats& stats);

}  // namespace iso::detail
