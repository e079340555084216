// RenderTree accessors: memory accounting, the pointer view for the per-ray code and host-side evaluation.
#include "iso/render_tree.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "iso/cell_poly.h"
#include "iso/dispatch_degree.h"

namespace iso {

void Level::allocate(const std::array<int, 3>& grid, const std::array<int, 3>& cells, bool cell_ranges,
                     bool error_bounds, int bits, bool compact_bounds) {
  dims = grid;
  ncells = cells;
  mip_dims = mip_pyramid(cells);
  layout = packed_layout(grid, mip_dims, cell_ranges, error_bounds, bits, compact_bounds);
  coef_bits = bits;
  // Not zeroed (BigAllocator): the build writes every array in full, so only the padding is touched here.
  storage = BigVector<float>(layout.total_floats);
  float* base = storage.data();
  auto zero_to = [&](std::size_t from, std::size_t to) { std::fill(base + from, base + to, 0.0f); };
  coef = bits == 32 ? StoredArray<float>{base + layout.coef, layout.coef_count} : StoredArray<float>{};
  coef16 = bits == 16 ? StoredArray<std::uint16_t>{reinterpret_cast<std::uint16_t*>(base + layout.coef), layout.coef_count}
                      : StoredArray<std::uint16_t>{};
  coef8 = bits == 8 ? StoredArray<std::uint8_t>{reinterpret_cast<std::uint8_t*>(base + layout.coef), layout.coef_count}
                    : StoredArray<std::uint8_t>{};
  // The coefficients' region's padding (its last float may hold only part of a 16- or 8-bit code).
  std::size_t end = layout.coef + (layout.coef_count * static_cast<std::size_t>(bits) + 31) / 32;
  if (bits < 32) zero_to(end - 1, end);
  mip_min.assign(compact_bounds ? 0 : static_cast<std::size_t>(layout.mip_count), {});
  mip_max.assign(compact_bounds ? 0 : static_cast<std::size_t>(layout.mip_count), {});
  mip_q16.assign(compact_bounds ? static_cast<std::size_t>(layout.mip_count) : 0, {});
  leaf_q8 = {};
  for (int m = 0; m < layout.mip_count; ++m) {
    if (compact_bounds) {
      zero_to(end, layout.mip_q[m]);
      const std::size_t pairs = layout.mip_count_of[m];
      if (leaf_codes_8bit(layout, m)) {
        leaf_q8 = {reinterpret_cast<std::uint8_t*>(base + layout.mip_q[m]), 2 * pairs};
        end = layout.mip_q[m] + (pairs + 1) / 2;
        if (pairs % 2 == 1) zero_to(end - 1, end);
      } else {
        mip_q16[static_cast<std::size_t>(m)] = {reinterpret_cast<std::uint16_t*>(base + layout.mip_q[m]), 2 * pairs};
        end = layout.mip_q[m] + pairs;
      }
      continue;
    }
    zero_to(end, layout.mip_min[m]);
    mip_min[static_cast<std::size_t>(m)] = {base + layout.mip_min[m], layout.mip_count_of[m]};
    zero_to(layout.mip_min[m] + layout.mip_count_of[m], layout.mip_max[m]);
    mip_max[static_cast<std::size_t>(m)] = {base + layout.mip_max[m], layout.mip_count_of[m]};
    end = layout.mip_max[m] + layout.mip_count_of[m];
  }
  if (layout.has_cell_range) {
    zero_to(end, layout.cell_range);
    auto* bytes = reinterpret_cast<std::uint8_t*>(base + layout.cell_range);
    cell_range = {bytes, layout.cell_range_bytes};
    const std::size_t range_end = layout.has_error ? layout.mip_err[0] : layout.total_floats;
    std::fill(bytes + layout.cell_range_bytes, reinterpret_cast<std::uint8_t*>(base + range_end), std::uint8_t{0});
    end = range_end;
  } else {
    cell_range = {};
  }
  mip_err.clear();
  if (layout.has_error)
    for (int m = 0; m < layout.mip_count; ++m) {
      zero_to(end, layout.mip_err[m]);
      mip_err.push_back({base + layout.mip_err[m], layout.mip_count_of[m]});
      end = layout.mip_err[m] + layout.mip_count_of[m];
    }
  zero_to(end, layout.total_floats);
}

std::size_t Level::bounds_bytes() const {
  std::size_t b = 0;
  for (std::size_t m = 0; m < mip_min.size(); ++m) b += (mip_min[m].size() + mip_max[m].size()) * sizeof(float);
  for (const auto& q : mip_q16) b += q.size() * sizeof(std::uint16_t);
  b += leaf_q8.size();
  for (const auto& e : mip_err) b += e.size() * sizeof(float);
  return b + cell_range.size();
}

std::size_t RenderTree::resident_bytes() const {
  std::size_t b = 0;
  for (const auto& l : levels_) b += l.stored_bytes();
  return b;
}

LevelView RenderTree::view(int j) const {
  const Level& l = level(j);
  LevelView v;
  for (int ax = 0; ax < 3; ++ax) {
    v.dims[ax] = l.dims[ax];
    v.ncells[ax] = l.ncells[ax];
    v.cell_lo[ax] = l.cell_lo[ax];
  }
  v.h = l.h;
  v.degree = degree_;
  v.q_lo = l.q_lo;
  v.q_step = l.q_step;
  v.b_lo = l.b_lo;
  v.b_top = l.b_top;
  v.mip_count = l.layout.mip_count;
  for (int m = 0; m < v.mip_count; ++m)
    for (int ax = 0; ax < 3; ++ax) v.mip_dims[m][ax] = l.mip_dims[static_cast<std::size_t>(m)][ax];
  // The pointers by the same rule a device copy's view uses: base + the layout's offsets.
  return packed_view(v, l.layout, l.storage.data());
}

double RenderTree::evaluate(int j, double x, double y, double z) const {
  // The per-ray evaluator itself (gather_cell + cell_value), in double: one definition of the field.
  const LevelView v = view(j);
  const double q[3] = {(x - v.cell_lo[0]) / v.h, (y - v.cell_lo[1]) / v.h, (z - v.cell_lo[2]) / v.h};
  int cell[3];
  double u[3];
  locate_cell<double>(q, v.ncells, cell, u);
  return dispatch_degree(degree_, [&](auto deg) {
    constexpr int D = decltype(deg)::value;
    double c[(D + 1) * (D + 1) * (D + 1)];
    gather_cell<double, D>(v, cell[0], cell[1], cell[2], c);
    return cell_value<double, D>(c, u);
  });
}

}  // namespace iso
