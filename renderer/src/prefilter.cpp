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

void prefilter_inplace(Array3<float>& a, int degree) {
  if (degree <= 1) return;
  const double z = spline_pole(degree);
  const int nx = a.dims[0], ny = a.dims[1], nz = a.dims[2];
  const std::size_t plane = static_cast<std::size_t>(nx) * ny;
  float* base = a.data.data();
  // x: one line per (j, k); copy to a contiguous scratch so that it runs as a 1-line "interleaved" filter.
  parallel_for(0, static_cast<std::size_t>(nz), 1, [&](std::size_t k) {
    for (int j = 0; j < ny; ++j) filter_lines(base + k * plane + static_cast<std::size_t>(j) * nx, 1, 1, nx, z);
  });
  // y: for each slab k, the nx lines along y interleave with stride nx.
  parallel_for(0, static_cast<std::size_t>(nz), 1,
               [&](std::size_t k) { filter_lines(base + k * plane, static_cast<std::size_t>(nx), nx, ny, z); });
  // z: split the plane into column blocks so that both threads work and each block stays in cache.
  const std::size_t block = 4096;
  const std::size_t blocks = (plane + block - 1) / block;
  parallel_for(0, blocks, 1, [&](std::size_t b) {
    std::size_t start = b * block, count = std::min(block, plane - start);
    filter_lines(base + start, count, plane, nz, z);
  });
}

}  // namespace iso
