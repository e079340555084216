// RenderTree accessors: memory accounting, the pointer view for the per-ray code and host-side evaluation.
#include "iso/render_tree.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "iso/cell_poly.h"
#include "iso/dispatch_degree.h"

namespace iso {

std::size_t Level::bounds_bytes() const {
  std::size_t b = 0;
  for (std::size_t m = 0; m < mip_min.size(); ++m) b += (mip_min[m].size() + mip_max[m].size()) * sizeof(float);
  return b + cell_range.size();
}

std::size_t RenderTree::resident_bytes() const {
  std::size_t b = 0;
  for (const auto& l : levels_) b += l.coef_bytes() + l.bounds_bytes();
  return b;
}

LevelView RenderTree::view(int j) const {
  const Level& l = level(j);
  if (static_cast<int>(l.mip_min.size()) > kMaxMips)
    throw std::length_error("volume too large for the bounds pyramid (more than 2^14 cells per axis)");
  LevelView v;
  v.coef = l.coef.data();
  for (int ax = 0; ax < 3; ++ax) {
    v.dims[ax] = l.dims[ax];
    v.ncells[ax] = l.ncells[ax];
    v.cell_lo[ax] = l.cell_lo[ax];
  }
  v.h = l.h;
  v.degree = degree_;
  v.mip_count = static_cast<int>(l.mip_min.size());
  for (int m = 0; m < v.mip_count; ++m) {
    for (int ax = 0; ax < 3; ++ax) v.mip_dims[m][ax] = l.mip_dims[static_cast<std::size_t>(m)][ax];
    v.mip_min[m] = l.mip_min[static_cast<std::size_t>(m)].data();
    v.mip_max[m] = l.mip_max[static_cast<std::size_t>(m)].data();
  }
  v.cell_range = l.cell_range.empty() ? nullptr : l.cell_range.data();
  return v;
}

double RenderTree::evaluate(int j, double x, double y, double z) const {
  // The per-ray evaluator itself (gather_cell + cell_value), in double: one definition of the field.
  const LevelView v = view(j);
  const double p[3] = {x, y, z};
  int cell[3];
  double u[3];
  for (int ax = 0; ax < 3; ++ax) {
    const double q = (p[ax] - v.cell_lo[ax]) / v.h;
    cell[ax] = std::clamp(static_cast<int>(std::floor(q)), 0, v.ncells[ax] - 1);
    u[ax] = q - cell[ax];
  }
  return dispatch_degree(degree_, [&](auto deg) {
    constexpr int D = decltype(deg)::value;
    double c[(D + 1) * (D + 1) * (D + 1)];
    gather_cell<double, D>(v, cell[0], cell[1], cell[2], c);
    return cell_value<double, D>(c, u);
  });
}

}  // namespace iso
