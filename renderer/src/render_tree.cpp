// RenderTree accessors: memory accounting, the pointer view for the per-ray code and host-side evaluation.
#include "iso/render_tree.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "iso/bspline.h"

namespace iso {

std::size_t Level::bounds_bytes() const {
  std::size_t b = 0;
  for (std::size_t m = 0; m < mip_min.size(); ++m) b += (mip_min[m].size() + mip_max[m].size()) * sizeof(float);
  return b;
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
  v.level = j;
  v.mip_count = static_cast<int>(l.mip_min.size());
  for (int m = 0; m < v.mip_count; ++m) {
    for (int ax = 0; ax < 3; ++ax) v.mip_dims[m][ax] = l.mip_dims[static_cast<std::size_t>(m)][ax];
    v.mip_min[m] = l.mip_min[static_cast<std::size_t>(m)].data();
    v.mip_max[m] = l.mip_max[static_cast<std::size_t>(m)].data();
  }
  return v;
}

double RenderTree::evaluate(int j, double x, double y, double z) const {
  const Level& l = level(j);
  const double p[3] = {x, y, z};
  int cell[3];
  double w[3][4];
  for (int ax = 0; ax < 3; ++ax) {
    double u = (p[ax] - l.cell_lo[ax]) / l.h;
    int k = std::clamp(static_cast<int>(std::floor(u)), 0, l.ncells[ax] - 1);
    cell[ax] = k;
    bspline_weights(degree_, u - k, w[ax]);
  }
  double f = 0;
  const int d = degree_;
  for (int c = 0; c <= d; ++c)
    for (int b = 0; b <= d; ++b)
      for (int a = 0; a <= d; ++a) {
        std::size_t idx = static_cast<std::size_t>(cell[0] + a) +
                          static_cast<std::size_t>(l.dims[0]) *
                              (static_cast<std::size_t>(cell[1] + b) + static_cast<std::size_t>(l.dims[1]) * (cell[2] + c));
        f += w[0][a] * w[1][b] * w[2][c] * l.coef[idx];
      }
  return f;
}

}  // namespace iso
