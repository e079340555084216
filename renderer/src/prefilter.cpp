// The interpolating B-spline prefilter (CONVENTIONS §2): a causal and an anti-causal first-order recursive
// filter per pole, with scipy.ndimage's exact initialisation for whole-sample mirror borders, so that the result
// matches scipy.ndimage.spline_filter(mode='mirror') to float rounding.
#include <algorithm>
#include <cmath>
#include <vector>

#include "iso/render_tree.h"
#include "iso/thread_pool.h"

namespace iso {
namespace {

// Pole of the degree-d interpolation filter (Unser 1999).
double spline_pole(int degree) { return degree == 2 ? std::sqrt(8.0) - 3.0 : std::sqrt(3.0) - 2.0; }

// Filters `count` interleaved lines at once: element i of line l is data[l + i * stride]. Processing many
// lines together keeps the inner loop contiguous (and vectorisable) for the y and z passes.
void filter_lines(float* data, std::size_t lines, std::size_t stride, int n, double z) {
  const double gain = (1.0 - z) * (1.0 - 1.0 / z);
  if (n == 1) return;
  std::vector<double> acc(lines);
  auto row = [&](int i) { return data + static_cast<std::size_t>(i) * stride; };
  for (int i = 0; i < n; ++i) {
    float* r = row(i);
    for (std::size_t l = 0; l < lines; ++l) r[l] = static_cast<float>(r[l] * gain);
  }
  // Causal initialisation for mirror borders: c+[0] = Σ_k z^k v_ext[k] over one mirror period, summed exactly.
  const double zn1 = std::pow(z, n - 1);
  {
    float* r0 = row(0);
    const float* rl = row(n - 1);
    for (std::size_t l = 0; l < lines; ++l) acc[l] = r0[l] + zn1 * rl[l];
    double zi = z;
    for (int i = 1; i < n - 1; ++i) {
      // Terms below 1e-24 relative cannot change a float: stop there, so a long line costs ~40 terms, not n.
      if (std::fabs(zi) < 1e-24) break;
      const float* ri = row(i);
      const float* rm = row(n - 1 - i);
      for (std::size_t l = 0; l < lines; ++l) acc[l] += zi * (ri[l] + zn1 * rm[l]);
      zi *= z;
    }
    const double norm = 1.0 / (1.0 - zn1 * zn1);
    for (std::size_t l = 0; l < lines; ++l) r0[l] = static_cast<float>(acc[l] * norm);
  }
  // Causal pass, kept in double between rows for accuracy.
  for (std::size_t l = 0; l < lines; ++l) acc[l] = row(0)[l];
  for (int i = 1; i < n; ++i) {
    float* r = row(i);
    for (std::size_t l = 0; l < lines; ++l) {
      acc[l] = r[l] + z * acc[l];
      r[l] = static_cast<float>(acc[l]);
    }
  }
  // Anti-causal initialisation for mirror borders, then the anti-causal pass.
  {
    float* rl = row(n - 1);
    const float* rp = row(n - 2);
    for (std::size_t l = 0; l < lines; ++l) {
      acc[l] = (z / (z * z - 1.0)) * (acc[l] + z * static_cast<double>(rp[l]));
      rl[l] = static_cast<float>(acc[l]);
    }
  }
  for (int i = n - 2; i >= 0; --i) {
    float* r = row(i);
    for (std::size_t l = 0; l < lines; ++l) {
      acc[l] = z * (acc[l] - r[l]);
      r[l] = static_cast<float>(acc[l]);
    }
  }
}

}  // namespace

void prefilter_inplace(float* base, std::array<int, 3> dims, std::size_t stride_y, std::size_t stride_z, int degree) {
  if (degree <= 1) return;
  const double z = spline_pole(degree);
  const int nx = dims[0], ny = dims[1], nz = dims[2];
  // x: one line per (j, k), contiguous.
  parallel_for(0, static_cast<std::size_t>(nz), 1, [&](std::size_t k) {
    for (int j = 0; j < ny; ++j) filter_lines(base + k * stride_z + static_cast<std::size_t>(j) * stride_y, 1, 1, nx, z);
  });
  // y: for each slab k, the nx lines along y interleave with stride stride_y.
  parallel_for(0, static_cast<std::size_t>(nz), 1,
               [&](std::size_t k) { filter_lines(base + k * stride_z, static_cast<std::size_t>(nx), stride_y, ny, z); });
  // z: blocks of interleaved columns, so that both threads work and each block stays in cache. Dense planes
  // split into 4096-column blocks; padded ones (rows not adjacent) into their rows.
  const bool dense = stride_y == static_cast<std::size_t>(nx) && stride_z == stride_y * static_cast<std::size_t>(ny);
  const std::size_t row_len = dense ? stride_z : static_cast<std::size_t>(nx);
  const std::size_t rows = dense ? 1 : static_cast<std::size_t>(ny);
  const std::size_t block = 4096;
  const std::size_t per_row = (row_len + block - 1) / block;
  parallel_for(0, rows * per_row, 1, [&](std::size_t b) {
    const std::size_t start = (b % per_row) * block, count = std::min(block, row_len - start);
    filter_lines(base + (b / per_row) * stride_y + start, count, stride_z, nz, z);
  });
}

void prefilter_inplace(Array3<float>& a, int degree) {
  const std::size_t sy = static_cast<std::size_t>(a.dims[0]);
  prefilter_inplace(a.data.data(), a.dims, sy, sy * static_cast<std::size_t>(a.dims[1]), degree);
}

}  // namespace iso
