/// \file wavelet_transform.cpp
/// The 1D expansive DWT (wavelet.h): border extension, the kept coefficient ranges, and single- and multi-level
/// analysis and synthesis. This is the plain reference form of the rule; wavelet_3d.cpp applies the same rule
/// along lines of a 3D array with faster kernels, and the tests check the two against each other.

#include <algorithm>
#include <climits>
#include <stdexcept>
#include <string>

#include "iso/wavelet.h"

namespace iso {
namespace {

/// ⌊a / 2⌋ and ⌈a / 2⌉ for negative a too (C++ division truncates toward zero).
int floor_half(int a) { return a >= 0 ? a / 2 : -((1 - a) / 2); }
int ceil_half(int a) { return -floor_half(-a); }

/// Coefficients of one channel: out[m − lo] = Σ_t h_t x_ext[2m + h.first + t] for m in [lo, hi].
void analyze_channel(const std::vector<double>& x, const Filter& h, std::array<int, 2> range, Border border,
                     std::vector<double>& out) {
  const int n = static_cast<int>(x.size());
  out.assign(static_cast<std::size_t>(range[1] - range[0] + 1), 0.0);
  for (int m = range[0]; m <= range[1]; ++m) {
    double sum = 0.0;
    for (std::size_t t = 0; t < h.taps.size(); ++t) {
      const int i = extend_index(2 * m + h.first + static_cast<int>(t), n, border);
      if (i >= 0) sum += h.taps[t] * x[static_cast<std::size_t>(i)];
    }
    out[static_cast<std::size_t>(m - range[0])] = sum;
  }
}

/// Adds Σ_m c[m] s_{k−2m} to out[k] for k in [0, n); c[e] is coefficient m = e + first.
void synthesize_channel(const std::vector<double>& c, int first, const Filter& s, std::vector<double>& out) {
  const int n = static_cast<int>(out.size());
  for (int k = 0; k < n; ++k) {
    // s_{k−2m} ≠ 0 needs s.first ≤ k − 2m ≤ s.last.
    const int m_lo = std::max(first, ceil_half(k - s.last()));
    const int m_hi = std::min(first + static_cast<int>(c.size()) - 1, floor_half(k - s.first));
    double sum = 0.0;
    for (int m = m_lo; m <= m_hi; ++m) sum += c[static_cast<std::size_t>(m - first)] * s.at(k - 2 * m);
    out[static_cast<std::size_t>(k)] += sum;
  }
}

/// Synthesis of one level from an approximation vector and the rest of `shape` (its details and layout).
std::vector<double> synthesize_level(const std::vector<double>& approx, const Dwt1D& shape, const WaveletPair& w) {
  if (shape.n < 1) throw std::invalid_argument("synthesize_1d: signal length must be at least 1");
  const auto ra = kept_range(w.synthesis_low, shape.n);
  const auto rd = kept_range(w.synthesis_high, shape.n);
  if (shape.approx_first != ra[0] || approx.size() != static_cast<std::size_t>(ra[1] - ra[0] + 1) ||
      shape.detail_first != rd[0] || shape.detail.size() != static_cast<std::size_t>(rd[1] - rd[0] + 1))
    throw std::invalid_argument("synthesize_1d: coefficients do not match a " + w.name() + " analysis of length " +
                                std::to_string(shape.n));
  std::vector<double> x(static_cast<std::size_t>(shape.n), 0.0);
  synthesize_channel(approx, shape.approx_first, w.synthesis_low, x);
  synthesize_channel(shape.detail, shape.detail_first, w.synthesis_high, x);
  return x;
}

}  // namespace

int extend_index(int i, int n, Border b) {
  if (i >= 0 && i < n) return i;
  switch (b) {
    case Border::zero: return -1;
    case Border::periodic: {
      const int r = i % n;
      return r < 0 ? r + n : r;
    }
    case Border::mirror: {
      // Whole-sample symmetric extension is periodic with period 2(n−1); one period reads 0..n−1..1.
      if (n == 1) return 0;
      const int p = 2 * (n - 1);
      int r = i % p;
      if (r < 0) r += p;
      return r < n ? r : p - r;
    }
  }
  return -1;
}

std::array<int, 2> kept_range(const Filter& synthesis, int n) {
  if (n < 1) throw std::invalid_argument("kept_range: signal length must be at least 1");
  // Coefficient m's synthesis support is [2m + first, 2m + last]; keep it when that meets [0, n − 1].
  return {ceil_half(-synthesis.last()), floor_half(n - 1 - synthesis.first)};
}

Dwt1D analyze_1d(const std::vector<double>& x, const WaveletPair& w, Border border) {
  if (x.empty()) throw std::invalid_argument("analyze_1d: the signal is empty");
  if (x.size() > static_cast<std::size_t>(INT_MAX / 4)) throw std::invalid_argument("analyze_1d: signal too long");
  Dwt1D c;
  c.n = static_cast<int>(x.size());
  const auto ra = kept_range(w.synthesis_low, c.n);
  const auto rd = kept_range(w.synthesis_high, c.n);
  c.approx_first = ra[0];
  c.detail_first = rd[0];
  analyze_channel(x, w.analysis_low, ra, border, c.approx);
  analyze_channel(x, w.analysis_high, rd, border, c.detail);
  return c;
}

std::vector<double> synthesize_1d(const Dwt1D& c, const WaveletPair& w) { return synthesize_level(c.approx, c, w); }

std::vector<Dwt1D> analyze_1d(const std::vector<double>& x, const WaveletPair& w, Border border, int levels) {
  if (levels < 1) throw std::invalid_argument("analyze_1d: levels must be at least 1 (got " + std::to_string(levels) + ")");
  std::vector<Dwt1D> out;
  out.reserve(static_cast<std::size_t>(levels));
  out.push_back(analyze_1d(x, w, border));
  for (int j = 1; j < levels; ++j) out.push_back(analyze_1d(out.back().approx, w, border));
  return out;
}

std::vector<double> synthesize_1d(const std::vector<Dwt1D>& levels, const WaveletPair& w) {
  if (levels.empty()) throw std::invalid_argument("synthesize_1d: no levels");
  // Each level's reconstruction is the approximation vector of the level below it.
  std::vector<double> approx = levels.back().approx;
  for (std::size_t j = levels.size(); j-- > 0;) approx = synthesize_level(approx, levels[j], w);
  return approx;
}

}  // namespace iso
