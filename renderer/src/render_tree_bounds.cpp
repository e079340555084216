// Conservative min/max bounds per block of 2×2×2 cells and the pyramid above them.
//
// Block b along an axis holds cells 2b and 2b+1, whose coefficients are 2b .. 2b+1+d (clamped to the grid): by
// the convex-hull property of B-splines no value of the field in the block lies outside their min and max.
// The leaf pass is fused per z-plane (x then y window reduction into a small per-plane result, then z), so the
// only large buffers are the outputs themselves: on these VMs fresh memory costs more than the arithmetic.
#include <algorithm>
#include <limits>

#include "iso/thread_pool.h"
#include "render_tree_detail.h"

namespace iso::detail {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Min/max over [lo, hi) of a strided sequence.
inline void window_minmax(const float* mn, const float* mx, std::size_t stride, int lo, int hi, float& out_mn, float& out_mx) {
  float a = kInf, b = -kInf;
  for (int e = lo; e < hi; ++e) {
    a = std::min(a, mn[static_cast<std::size_t>(e) * stride]);
    b = std::max(b, mx[static_cast<std::size_t>(e) * stride]);
  }
  out_mn = a;
  out_mx = b;
}

// The leaf blocks: per coefficient plane z, reduce x then y windows; then reduce z windows of those planes.
void leaf_bounds(const Level& level, int degree, std::array<int, 3> nb, BigVector<float>& out_mn, BigVector<float>& out_mx) {
  const int dx = level.dims[0], dy = level.dims[1], dz = level.dims[2];
  const int window = degree + 2;
  const std::size_t plane_out = static_cast<std::size_t>(nb[0]) * nb[1];
  BigVector<float> plane_mn(plane_out * dz), plane_mx(plane_out * dz);
  parallel_for(0, static_cast<std::size_t>(dz), 1, [&](std::size_t k) {
    // x pass into a scratch row set (nb[0] × dy), then the y pass into this plane's result.
    thread_local std::vector<float> sx_mn, sx_mx;
    sx_mn.resize(static_cast<std::size_t>(nb[0]) * dy);
    sx_mx.resize(sx_mn.size());
    const float* plane = level.coef.data() + static_cast<std::size_t>(dx) * dy * k;
    for (int j = 0; j < dy; ++j) {
      const float* row = plane + static_cast<std::size_t>(dx) * j;
      for (int b = 0; b < nb[0]; ++b) {
        const int lo = 2 * b, hi = std::min(dx, lo + window);
        float a = kInf, c = -kInf;
        for (int e = lo; e < hi; ++e) {
          a = std::min(a, row[e]);
          c = std::max(c, row[e]);
        }
        sx_mn[static_cast<std::size_t>(nb[0]) * j + b] = a;
        sx_mx[static_cast<std::size_t>(nb[0]) * j + b] = c;
      }
    }
    float* pm = plane_mn.data() + plane_out * k;
    float* px = plane_mx.data() + plane_out * k;
    for (int b = 0; b < nb[1]; ++b) {
      const int lo = 2 * b, hi = std::min(dy, lo + window);
      for (int i = 0; i < nb[0]; ++i)
        window_minmax(sx_mn.data() + i, sx_mx.data() + i, static_cast<std::size_t>(nb[0]), lo, hi,
                      pm[static_cast<std::size_t>(nb[0]) * b + i], px[static_cast<std::size_t>(nb[0]) * b + i]);
    }
  });
  out_mn.resize(plane_out * nb[2]);
  out_mx.resize(plane_out * nb[2]);
  parallel_for(0, static_cast<std::size_t>(nb[2]), 1, [&](std::size_t b) {
    const int lo = 2 * static_cast<int>(b), hi = std::min(dz, lo + window);
    float* om = out_mn.data() + plane_out * b;
    float* ox = out_mx.data() + plane_out * b;
    for (std::size_t p = 0; p < plane_out; ++p) {
      om[p] = kInf;
      ox[p] = -kInf;
    }
    for (int e = lo; e < hi; ++e) {
      const float* sm = plane_mn.data() + plane_out * e;
      const float* sx = plane_mx.data() + plane_out * e;
      for (std::size_t p = 0; p < plane_out; ++p) {
        om[p] = std::min(om[p], sm[p]);
        ox[p] = std::max(ox[p], sx[p]);
      }
    }
  });
}

// One pyramid step: 2×2×2 reduction (clamped at odd sizes).
void reduce_mip(const BigVector<float>& mn, const BigVector<float>& mx, std::array<int, 3> d, std::array<int, 3> o,
                BigVector<float>& out_mn, BigVector<float>& out_mx) {
  out_mn.resize(static_cast<std::size_t>(o[0]) * o[1] * o[2]);
  out_mx.resize(out_mn.size());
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

void build_bounds(Level& level, int degree) {
  std::array<int, 3> dims{};
  for (int ax = 0; ax < 3; ++ax) dims[ax] = (level.ncells[ax] + 1) / 2;
  level.mip_dims.assign(1, dims);
  level.mip_min.resize(1);
  level.mip_max.resize(1);
  leaf_bounds(level, degree, dims, level.mip_min[0], level.mip_max[0]);
  while (dims[0] > 1 || dims[1] > 1 || dims[2] > 1) {
    std::array<int, 3> next{(dims[0] + 1) / 2, (dims[1] + 1) / 2, (dims[2] + 1) / 2};
    BigVector<float> mn, mx;
    reduce_mip(level.mip_min.back(), level.mip_max.back(), dims, next, mn, mx);
    level.mip_dims.push_back(next);
    level.mip_min.push_back(std::move(mn));
    level.mip_max.push_back(std::move(mx));
    dims = next;
  }
}

}  // namespace iso::detail
