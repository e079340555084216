// Each coarse level's error bound against level 0, per node of its min/max pyramid (LevelView::mip_err).
//
// Level j's knots are every other knot of level j−1's (both degrees' parities: wavelet.h's coarse_shift), so
// F_j is also a spline on level j−1's grid: its coefficients there come from the two-scale relation of the
// B-splines, β(x/2) = 2^−d Σ_k C(d+1, k) β(x − k + (d+1)/2). The difference F_{j−1} − F_j is then a spline on
// level j−1's grid with coefficients c_{j−1} − refine(c_j), and the Bernstein coefficients of each of its cells
// bound it there (convex hull), which is what the leaf bounds pass computes for any coefficient grid. Summed
// over the steps (|F_j − F_0| ≤ Σ_i |F_i − F_{i−1}|) and taken as the largest over each coarse block's region,
// this bounds |F_j − F_0| block by block: conservative by construction, independent of the isovalue, and built
// once. The cost is one leaf-bounds pass per level over the finer grid (about one more level 0 bounds pass).
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "iso/binomial.h"
#include "iso/thread_pool.h"
#include "render_tree_detail.h"

namespace iso::detail {
namespace {

using Dims = std::array<int, 3>;

std::size_t index3(const Dims& d, int i, int j, int k) {
  return static_cast<std::size_t>(i) + static_cast<std::size_t>(d[0]) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(d[1]) * static_cast<std::size_t>(k));
}

/// Where level `fine`'s cells start in `coarse`'s: fine cell 2I − offset lies at the start of coarse cell I.
Dims fine_offset(const Level& fine, const Level& coarse) {
  Dims off{};
  for (int ax = 0; ax < 3; ++ax) {
    const double o = (fine.cell_lo[ax] - coarse.cell_lo[ax]) / fine.h;
    off[ax] = static_cast<int>(std::lround(o));
    if (std::fabs(o - off[ax]) > 1e-9 || off[ax] < 0)
      throw std::logic_error("error bounds: level " + std::to_string(coarse.level) + "'s knots are not level " +
                             std::to_string(fine.level) + "'s");
  }
  return off;
}

/// One axis of the two-scale refinement: `in` (dims `din`) → `out` (din with axis `ax` = nout), out[e] =
/// Σ_m w[off + e − 2m + d]·in[m] over the coarse coefficients m that exist (the others' B-splines vanish on
/// every stored fine cell: the stored coarse cells cover the stored fine ones). Along y and z whole rows (x
/// fastest) are combined, so every pass streams through memory.
void refine_axis(const std::vector<float>& in, const Dims& din, int ax, int nout, int off, int degree,
                 std::vector<float>& out, Dims& dout) {
  dout = din;
  dout[ax] = nout;
  out.assign(static_cast<std::size_t>(dout[0]) * dout[1] * dout[2], 0.0f);
  float w[5] = {};
  for (int k = 0; k <= degree + 1; ++k) w[k] = static_cast<float>(binomial(degree + 1, k) / std::ldexp(1.0, degree));
  const int nin = din[ax];
  // The coarse m feeding fine e: k = off + e − 2m + d in 0..d+1 (off + e ≥ 0, so the divisions are floors).
  auto m_range = [&](int e, int& lo, int& hi) {
    lo = (off + e) / 2;
    hi = std::min(nin - 1, (off + e + degree) / 2);
  };
  const std::size_t nx_in = static_cast<std::size_t>(din[0]), nx_out = static_cast<std::size_t>(dout[0]);
  if (ax == 0) {
    parallel_for(0, static_cast<std::size_t>(din[1]) * din[2], 64, [&](std::size_t row) {
      const float* src = in.data() + row * nx_in;
      float* dst = out.data() + row * nx_out;
      for (int e = 0; e < nout; ++e) {
        int lo, hi;
        m_range(e, lo, hi);
        float sum = 0;
        for (int m = lo; m <= hi; ++m) sum += w[off + e - 2 * m + degree] * src[m];
        dst[e] = sum;
      }
    });
  } else if (ax == 1) {
    parallel_for(0, static_cast<std::size_t>(din[2]), 1, [&](std::size_t z) {
      for (int e = 0; e < nout; ++e) {
        int lo, hi;
        m_range(e, lo, hi);
        float* dst = out.data() + (z * nout + static_cast<std::size_t>(e)) * nx_out;
        for (int m = lo; m <= hi; ++m) {
          const float wk = w[off + e - 2 * m + degree];
          const float* src = in.data() + (z * din[1] + static_cast<std::size_t>(m)) * nx_in;
          for (std::size_t x = 0; x < nx_in; ++x) dst[x] += wk * src[x];
        }
      }
    });
  } else {
    const std::size_t plane = nx_in * static_cast<std::size_t>(din[1]);
    parallel_for(0, static_cast<std::size_t>(nout), 1, [&](std::size_t ez) {
      const int e = static_cast<int>(ez);
      int lo, hi;
      m_range(e, lo, hi);
      float* dst = out.data() + ez * plane;
      for (int m = lo; m <= hi; ++m) {
        const float wk = w[off + e - 2 * m + degree];
        const float* src = in.data() + static_cast<std::size_t>(m) * plane;
        for (std::size_t i = 0; i < plane; ++i) dst[i] += wk * src[i];
      }
    });
  }
}

/// Pyramid step for error bounds: the largest of each node's children.
void reduce_max(StoredArray<const float> in, const Dims& d, const Dims& o, StoredArray<float> out) {
  for (int k = 0; k < o[2]; ++k)
    for (int j = 0; j < o[1]; ++j)
      for (int i = 0; i < o[0]; ++i) {
        float m = 0;
        for (int cz = 2 * k; cz < std::min(d[2], 2 * k + 2); ++cz)
          for (int cy = 2 * j; cy < std::min(d[1], 2 * j + 2); ++cy)
            for (int cx = 2 * i; cx < std::min(d[0], 2 * i + 2); ++cx) m = std::max(m, in[index3(d, cx, cy, cz)]);
        out[index3(o, i, j, k)] = m;
      }
}

}  // namespace

void build_error_bounds(std::vector<Level>& levels, int degree) {
  // acc: per leaf block of level j−1, a bound of |F_{j−1} − F_0| (zero at level 0).
  std::vector<float> acc;
  for (std::size_t j = 1; j < levels.size(); ++j) {
    const Level& fine = levels[j - 1];
    Level& coarse = levels[j];
    if (coarse.mip_err.empty()) throw std::logic_error("error bounds: level " + std::to_string(j) + " has no room for them");
    const Dims off = fine_offset(fine, coarse);
    // refine(c_j) on level j−1's coefficient grid, axis by axis.
    std::vector<float> a(coarse.coef.begin(), coarse.coef.end()), b;
    Dims da = coarse.dims, db{};
    refine_axis(a, da, 0, fine.dims[0], off[0], degree, b, db);
    refine_axis(b, db, 1, fine.dims[1], off[1], degree, a, da);
    refine_axis(a, da, 2, fine.dims[2], off[2], degree, b, db);
    // The difference's coefficients in a scratch level of the fine geometry, whose leaf bounds bound it per block.
    Level diff;
    diff.allocate(fine.dims, fine.ncells, false);
    float coef_max = 0;
    for (std::size_t i = 0; i < diff.coef.size(); ++i) {
      diff.coef[i] = fine.coef[i] - b[i];
      coef_max = std::max(coef_max, std::max(std::fabs(fine.coef[i]), std::fabs(b[i])));
    }
    b = {};
    a = {};
    build_leaf_bounds(diff, degree);
    // The refinement and the subtraction round in float: a few ulps of the largest coefficient, with room.
    const float slack = 64.0f * std::numeric_limits<float>::epsilon() * coef_max;
    const std::size_t fine_blocks = diff.mip_min[0].size();
    if (acc.empty()) acc.assign(fine_blocks, 0.0f);
    for (std::size_t q = 0; q < fine_blocks; ++q)
      acc[q] += std::max(std::fabs(diff.mip_min[0][q]), std::fabs(diff.mip_max[0][q])) + slack;
    // Each coarse block (cells 2B, 2B+1) covers fine cells 4B − off .. 4B + 3 − off: the largest over them.
    const Dims fb = fine.mip_dims[0], cb = coarse.mip_dims[0];
    StoredArray<float> leaf = coarse.mip_err[0];
    parallel_for(0, static_cast<std::size_t>(cb[2]), 1, [&](std::size_t kk) {
      const int k = static_cast<int>(kk);
      int lo[3], hi[3];
      auto range = [&](int ax, int B) {
        lo[ax] = std::clamp(std::max(0, 4 * B - off[ax]) / 2, 0, fb[ax] - 1);
        hi[ax] = std::clamp((4 * B + 3 - off[ax]) / 2, 0, fb[ax] - 1);
      };
      range(2, k);
      for (int jj = 0; jj < cb[1]; ++jj) {
        range(1, jj);
        for (int i = 0; i < cb[0]; ++i) {
          range(0, i);
          float m = 0;
          for (int z = lo[2]; z <= hi[2]; ++z)
            for (int y = lo[1]; y <= hi[1]; ++y)
              for (int x = lo[0]; x <= hi[0]; ++x) m = std::max(m, acc[index3(fb, x, y, z)]);
          leaf[index3(cb, i, jj, k)] = m;
        }
      }
    });
    for (std::size_t m = 1; m < coarse.mip_dims.size(); ++m)
      reduce_max(coarse.mip_err[m - 1], coarse.mip_dims[m - 1], coarse.mip_dims[m], coarse.mip_err[m]);
    coarse.max_error = coarse.mip_err.back()[0];
    acc.assign(leaf.begin(), leaf.end());
  }
}

}  // namespace iso::detail
