// Conservative min/max bounds per block of 2×2×2 cells and the pyramid above them.
//
// Block b along an axis holds cells 2b and 2b+1. The leaf pass streams over coefficient planes with small
// per-chunk buffers, so the only large buffers are the outputs themselves: on these VMs fresh memory costs more
// than the arithmetic.
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "iso/bspline.h"
#include "iso/dispatch_degree.h"
#include "iso/thread_pool.h"
#include "render_tree_detail.h"

namespace iso::detail {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// The transforms run in float: bounds are widened by their rounding, a few ulps of the magnitude, so that they
// stay conservative (e.g. for a constant region whose Bernstein values rounded one ulp up).
inline float rounding_slack(float lo, float hi) {
  return 8.0f * std::numeric_limits<float>::epsilon() * std::max(std::fabs(lo), std::fabs(hi));
}

// A cell's range [lo, hi] as nibbles of its block's [blo, bhi], rounded outwards (LevelView::cell_range). In
// float, one division, widened by 1/1000 of a step: far above the few-ulp rounding of the scaled offsets, so
// the nibbles stay conservative. (In double with two divisions it was 5% of a 512³ build.)
inline std::uint8_t quantize_cell_range(float lo, float hi, float blo, float bhi) {
  const float width = bhi - blo;
  const float scale = static_cast<float>(kCellRangeSteps) / width;
  // A flat (or subnormally thin) block: the whole block, and no float-to-int conversion of inf or NaN.
  if (!(width > 0) || !std::isfinite(scale)) return static_cast<std::uint8_t>(kCellRangeSteps << 4);
  const int qa = std::clamp(static_cast<int>(std::floor((lo - blo) * scale - 1e-3f)), 0, kCellRangeSteps);
  const int qb = std::clamp(static_cast<int>(std::ceil((hi - blo) * scale + 1e-3f)), 0, kCellRangeSteps);
  return static_cast<std::uint8_t>(qa | (std::max(qa, qb) << 4));
}

// One output plane of the z transform folded into the cells' min/max: v = Σ w[c]·src[c][p] over the TAPS
// non-zero weights of the row (the cubic B-spline-to-Bernstein matrix has 4 zeros in 16).
template <int TAPS>
void fold_z_row(const float* const* src, const float* w, std::size_t count, float* __restrict mn, float* __restrict mx) {
  for (std::size_t p = 0; p < count; ++p) {
    float v = 0;
    for (int c = 0; c < TAPS; ++c) v += w[c] * src[c][p];
    mn[p] = std::min(mn[p], v);
    mx[p] = std::max(mx[p], v);
  }
}

// fold_z_row with the row's tap count (1..R) as a template argument, so each inner loop is fully unrolled.
template <int R>
void fold_z(int taps, const float* const* src, const float* w, std::size_t count, float* mn, float* mx) {
  if constexpr (R > 1) {
    if (taps < R) return fold_z<R - 1>(taps, src, w, count, mn, mx);
  }
  fold_z_row<R>(src, w, count, mn, mx);
}

// The leaf blocks from the cells' Bernstein coefficients: each cell's (d+1)³ tensor Bernstein coefficients bound
// its polynomial (convex hull) and are convex combinations of its control coefficients, so they are never looser.
// For noisy scans they are much tighter (the interpolating prefilter amplifies noise in the control
// coefficients): on the 128³ foot at iso 80, 100k cells pass instead of 590k.
//
// Separable and streamed: per coefficient plane z, the x then y transforms give (d+1)² planes of cell values;
// a ring of d+1 such planes feeds the z transform of one cell layer, whose min/max folds into the blocks.
// Each task covers a tile of cell layers × a strip of cell rows, so that its ring ((d+1)³ strip planes, ~1 MiB
// at d = 3 and 512 cells per row) stays in cache: with whole planes the ring was 64 MiB at 512³, every z pass
// went to memory, and the pass cost 13× more per doubling instead of 8×.
//
// `against_mn`/`against_mx` (optional, one pair per leaf block, each holding the block's range): the cell ranges
// are quantized against these instead of the blocks' own ranges (a compact tree's decoded, wider leaf bounds).
template <int D>
void leaf_bounds(Level& level, std::array<int, 3> nb, StoredArray<float> out_mn, StoredArray<float> out_mx,
                 const float* against_mn = nullptr, const float* against_mx = nullptr) {
  const int dx = level.dims[0], dy = level.dims[1];
  const int ncx = level.ncells[0], ncy = level.ncells[1], ncz = level.ncells[2];
  constexpr int R = D + 1;
  float B[4][4] = {};
  bspline_bernstein_matrix<float>(D, B);
  const std::size_t plane_blocks = static_cast<std::size_t>(nb[0]) * nb[1];
  if (out_mn.size() != plane_blocks * nb[2] || out_mx.size() != out_mn.size())
    throw std::logic_error("leaf bounds: the level was allocated for other dims");
  // Laid out for degree ≥ 2 only (Level::allocate): degree 1's coefficients are its Bernstein coefficients.
  const bool with_cell_ranges = D >= 2 && !level.cell_range.empty();
  // Cells outside the grid (odd cell counts) keep the whole block's range.
  if (with_cell_ranges) std::fill(level.cell_range.begin(), level.cell_range.end(), static_cast<std::uint8_t>(kCellRangeSteps << 4));
  // Even-aligned tiles and strips, so that each block belongs to exactly one task.
  const int chunk = 16;
  const int strip = 8;
  const int chunks = (ncz + chunk - 1) / chunk;
  const int strips = (ncy + strip - 1) / strip;
  parallel_for(0, static_cast<std::size_t>(chunks) * strips, 1, [&](std::size_t task) {
    const int k0 = static_cast<int>(task / strips) * chunk, k1 = std::min(ncz, k0 + chunk);
    const int j0 = static_cast<int>(task % strips) * strip, j1 = std::min(ncy, j0 + strip);
    const int rows = j1 - j0, in_rows = rows + D;
    const std::size_t strip_cells = static_cast<std::size_t>(ncx) * rows;
    // Per-thread scratch, reused across tasks and builds: fresh pages cost more than the arithmetic here.
    thread_local std::vector<float> xy, xrow, pair_mn, pair_mx;
    xy.resize(static_cast<std::size_t>(R) * R * R * strip_cells);  // xy[slot][r1 * R + r2][row][i]
    xrow.resize(static_cast<std::size_t>(R) * ncx * in_rows);      // xrow[r1][input row][i]
    // The cells' ranges of the two layers of a block layer, kept until the blocks are final.
    pair_mn.resize(2 * strip_cells);
    pair_mx.resize(2 * strip_cells);
    auto plane_xy = [&](int z, int slot) {
      const float* plane = level.coef.data() + static_cast<std::size_t>(dx) * dy * z;
      for (int r1 = 0; r1 < R; ++r1)
        for (int jr = 0; jr < in_rows; ++jr) {
          float* out = &xrow[(static_cast<std::size_t>(r1) * in_rows + jr) * ncx];
          const float* in = plane + static_cast<std::size_t>(dx) * (j0 + jr);
          for (int i = 0; i < ncx; ++i) out[i] = 0;
          for (int a = 0; a < R; ++a) {
            const float w = B[r1][a];
            if (w == 0) continue;
            for (int i = 0; i < ncx; ++i) out[i] += w * in[i + a];
          }
        }
      for (int r1 = 0; r1 < R; ++r1)
        for (int r2 = 0; r2 < R; ++r2) {
          float* out = &xy[((static_cast<std::size_t>(slot) * R + r1) * R + r2) * strip_cells];
          for (int jr = 0; jr < rows; ++jr) {
            float* o = out + static_cast<std::size_t>(jr) * ncx;
            for (int i = 0; i < ncx; ++i) o[i] = 0;
            for (int b = 0; b < R; ++b) {
              const float w = B[r2][b];
              if (w == 0) continue;
              const float* in = &xrow[(static_cast<std::size_t>(r1) * in_rows + jr + b) * ncx];
              for (int i = 0; i < ncx; ++i) o[i] += w * in[i];
            }
          }
        }
    };
    for (int z = k0; z < k0 + D; ++z) plane_xy(z, z % R);
    for (int k = k0; k < k1; ++k) {
      plane_xy(k + D, (k + D) % R);
      float* cell_mn = pair_mn.data() + static_cast<std::size_t>(k % 2) * strip_cells;
      float* cell_mx = pair_mx.data() + static_cast<std::size_t>(k % 2) * strip_cells;
      for (std::size_t p = 0; p < strip_cells; ++p) {
        cell_mn[p] = kInf;
        cell_mx[p] = -kInf;
      }
      // z transform of the R planes k..k+D, folded into the cells' min/max.
      for (int r12 = 0; r12 < R * R; ++r12)
        for (int r3 = 0; r3 < R; ++r3) {
          const float* src[R];
          float w[R];
          int taps = 0;
          for (int c = 0; c < R; ++c) {
            if (B[r3][c] == 0) continue;
            src[taps] = &xy[((static_cast<std::size_t>((k + c) % R) * R * R) + r12) * strip_cells];
            w[taps++] = B[r3][c];
          }
          fold_z<R>(taps, src, w, strip_cells, cell_mn, cell_mx);
        }
      // Fold the layer into its block layer (cells 2b, 2b+1 per axis).
      float* om = out_mn.data() + plane_blocks * static_cast<std::size_t>(k / 2);
      float* ox = out_mx.data() + plane_blocks * static_cast<std::size_t>(k / 2);
      const std::size_t q0 = static_cast<std::size_t>(j0 / 2) * nb[0];
      const std::size_t q1 = static_cast<std::size_t>((j1 + 1) / 2) * nb[0];
      if (k % 2 == 0)
        for (std::size_t q = q0; q < q1; ++q) {
          om[q] = kInf;
          ox[q] = -kInf;
        }
      for (int jr = 0; jr < rows; ++jr)
        for (int i = 0; i < ncx; ++i) {
          const std::size_t p = static_cast<std::size_t>(jr) * ncx + i;
          const std::size_t q = static_cast<std::size_t>((j0 + jr) / 2) * nb[0] + i / 2;
          om[q] = std::min(om[q], cell_mn[p]);
          ox[q] = std::max(ox[q], cell_mx[p]);
        }
      // The block layer is complete: widen it by the transforms' rounding.
      if (k % 2 == 1 || k + 1 == k1) {
        for (std::size_t q = q0; q < q1; ++q) {
          const float slack = rounding_slack(om[q], ox[q]);
          om[q] -= slack;
          ox[q] += slack;
        }
        // The block layer is final: each of its cells' ranges (with the same slack) in nibbles of its block's.
        if (with_cell_ranges)
          for (int kk = k - k % 2; kk <= k; ++kk) {
            const float* cmn = pair_mn.data() + static_cast<std::size_t>(kk % 2) * strip_cells;
            const float* cmx = pair_mx.data() + static_cast<std::size_t>(kk % 2) * strip_cells;
            for (int jr = 0; jr < rows; ++jr)
              for (int i = 0; i < ncx; ++i) {
                const std::size_t p = static_cast<std::size_t>(jr) * ncx + i;
                const std::size_t q = static_cast<std::size_t>((j0 + jr) / 2) * nb[0] + i / 2;
                const float slack = rounding_slack(om[q], ox[q]);
                const std::size_t at = plane_blocks * static_cast<std::size_t>(k / 2) + q;
                const float blo = against_mn != nullptr ? against_mn[at] : om[q];
                const float bhi = against_mx != nullptr ? against_mx[at] : ox[q];
                level.cell_range[static_cast<std::size_t>(cell_range_index(nb.data(), i, j0 + jr, kk))] =
                    quantize_cell_range(cmn[p] - slack, cmx[p] + slack, blo, bhi);
              }
          }
      }
    }
  });
}

// One pyramid step: 2×2×2 reduction (clamped at odd sizes).
void reduce_mip(StoredArray<const float> mn, StoredArray<const float> mx, std::array<int, 3> d, std::array<int, 3> o,
                StoredArray<float> out_mn, StoredArray<float> out_mx) {
  parallel_for(0, static_cast<std::size_t>(o[2]), 1, [&](std::size_t kk) {
    const int k = static_cast<int>(kk);
    for (int j = 0; j < o[1]; ++j)
      for (int i = 0; i < o[0]; ++i) {
        float a = kInf, b = -kInf;
        for (int cz = 2 * k; cz < std::min(d[2], 2 * k + 2); ++cz)
          for (int cy = 2 * j; cy < std::min(d[1], 2 * j + 2); ++cy)
            for (int cx = 2 * i; cx < std::min(d[0], 2 * i + 2); ++cx) {
              const std::size_t idx = static_cast<std::size_t>(cx) + static_cast<std::size_t>(d[0]) * (cy + static_cast<std::size_t>(d[1]) * cz);
              a = std::min(a, mn[idx]);
              b = std::max(b, mx[idx]);
            }
        const std::size_t o_idx = static_cast<std::size_t>(i) + static_cast<std::size_t>(o[0]) * (j + static_cast<std::size_t>(o[1]) * k);
        out_mn[o_idx] = a;
        out_mx[o_idx] = b;
      }
  });
}

}  // namespace

void build_leaf_bounds(Level& level, int degree) {
  dispatch_degree(degree, [&](auto deg) {
    leaf_bounds<decltype(deg)::value>(level, level.mip_dims[0], level.mip_min[0], level.mip_max[0]);
  });
}

void build_cell_ranges_against(Level& level, int degree, StoredArray<const float> block_lo, StoredArray<const float> block_hi) {
  if (level.cell_range.empty()) return;
  // The pass also recomputes the blocks' own bounds: into scratch, as the level's own stay as they are.
  std::vector<float> mn(block_lo.size()), mx(block_lo.size());
  dispatch_degree(degree, [&](auto deg) {
    leaf_bounds<decltype(deg)::value>(level, level.mip_dims[0], {mn.data(), mn.size()}, {mx.data(), mx.size()},
                                      block_lo.data(), block_hi.data());
  });
}

void build_bounds(Level& level, int degree) {
  build_leaf_bounds(level, degree);
  for (std::size_t m = 1; m < level.mip_dims.size(); ++m)
    reduce_mip(level.mip_min[m - 1], level.mip_max[m - 1], level.mip_dims[m - 1], level.mip_dims[m],
               level.mip_min[m], level.mip_max[m]);
}

}  // namespace iso::detail
