/// \file wavelet_filters.cpp
/// CDF biorthogonal spline filters, derived from the B-spline refinement mask and Daubechies' polynomial by
/// Laurent-polynomial arithmetic (no tap tables), plus the Border names.
///
/// Why these filters reconstruct perfectly: write F(ω) = Σ_k f_k e^{iωk}. With the conventions of wavelet.h the
/// two-channel bank is perfect-reconstructing iff, for all ω,
///   G(−ω) H̃(ω) + G1(−ω) H̃1(ω) = 2          (no distortion)
///   G(π−ω) H̃(ω) + G1(π−ω) H̃1(ω) = 0        (no aliasing).
/// The high passes g1_k = −(−1)^k h̃_{1−k} and h̃1_k = −(−1)^k g_{1−k} give G1(ω) = e^{iω} H̃(π−ω) and
/// H̃1(ω) = e^{iω} G(π−ω), which cancels the alias term identically (the two constants multiply to 1) and turns
/// the distortion condition into P(ω) + P(ω+π) = 2 for P(ω) = G(−ω) H̃(ω). With g and h̃ centred on the same point,
/// P(ω) = 2 cos^{2K}(ω/2) · Σ_{k<K} binom(K−1+k, k) sin^{2k}(ω/2), which satisfies it by Bezout's identity
/// (1−y)^K P_K(y) + y^K P_K(1−y) = 1. The sign −1 (rather than +1) makes the detail of CDF(2,2) the familiar
/// prediction residual d[m] = x[2m+1] − (x[2m] + x[2m+2])/2.

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "iso/binomial.h"
#include "iso/wavelet.h"

namespace iso {
namespace {

constexpr int kMaxDualOrder = 20;

/// Product of two Laurent polynomials (the same thing as the full convolution of two filters).
Filter multiply(const Filter& a, const Filter& b) {
  Filter r;
  r.first = a.first + b.first;
  r.taps.assign(a.taps.size() + b.taps.size() - 1, 0.0);
  for (std::size_t i = 0; i < a.taps.size(); ++i)
    for (std::size_t j = 0; j < b.taps.size(); ++j) r.taps[i + j] += a.taps[i] * b.taps[j];
  return r;
}

/// a + s·b.
Filter add_scaled(const Filter& a, const Filter& b, double s) {
  Filter r;
  r.first = std::min(a.first, b.first);
  const int last = std::max(a.last(), b.last());
  r.taps.assign(static_cast<std::size_t>(last - r.first + 1), 0.0);
  for (int k = r.first; k <= last; ++k) r.taps[static_cast<std::size_t>(k - r.first)] = a.at(k) + s * b.at(k);
  return r;
}

/// ((1 + z)/2)^p: taps binom(p, j)/2^p for j = 0..p.
Filter binomial_factor(int p) {
  Filter f;
  f.first = 0;
  const double scale = std::ldexp(1.0, -p);
  for (int j = 0; j <= p; ++j) f.taps.push_back(binomial(p, j) * scale);
  return f;
}

/// Daubechies' polynomial P_K(sin²(ω/2)) = Σ_{k<K} binom(K−1+k, k) q^k with q = (2 − z − z^{−1})/4 = sin²(ω/2).
Filter daubechies_polynomial(int K) {
  Filter q;
  q.first = -1;
  q.taps = {-0.25, 0.5, -0.25};
  Filter power;  // q^k, starting from the constant 1
  power.first = 0;
  power.taps = {1.0};
  Filter sum;
  sum.first = 0;
  sum.taps = {0.0};
  for (int k = 0; k < K; ++k) {
    sum = add_scaled(sum, power, binomial(K - 1 + k, k));
    power = multiply(power, q);
  }
  return sum;
}

/// r_k = −(−1)^k f_{1−k}: the alternating flip that turns a low pass of one side into the high pass of the other.
Filter alternating_flip(const Filter& f) {
  Filter r;
  r.first = 1 - f.last();
  // reserve + push_back: GCC 12 warned of a null dereference inside resize's default-append (a false positive).
  r.taps.reserve(f.taps.size());
  for (std::size_t i = 0; i < f.taps.size(); ++i) {
    const int k = r.first + static_cast<int>(i);
    const double sign = (k % 2 == 0) ? -1.0 : 1.0;
    r.taps.push_back(sign * f.at(1 - k));
  }
  return r;
}

}  // namespace

Border parse_border(const std::string& name) {
  if (name == "mirror") return Border::mirror;
  if (name == "periodic") return Border::periodic;
  if (name == "zero") return Border::zero;
  throw std::invalid_argument("unknown border rule '" + name + "' (expected mirror, periodic or zero)");
}

std::string to_string(Border b) {
  switch (b) {
    case Border::mirror: return "mirror";
    case Border::periodic: return "periodic";
    case Border::zero: return "zero";
  }
  return "unknown";
}

std::string WaveletPair::name() const { return "cdf" + std::to_string(degree + 1) + "." + std::to_string(dual_order); }

WaveletPair make_cdf_wavelet(int degree, int dual_order) {
  const std::string what = "make_cdf_wavelet(degree " + std::to_string(degree) + ", dual order " +
                           std::to_string(dual_order) + "): ";
  if (degree < 1 || degree > 3) throw std::invalid_argument(what + "degree must be 1, 2 or 3");
  if (dual_order < 1) throw std::invalid_argument(what + "dual order must be at least 1");
  // Up to Ñ = 20 every tap is a dyadic rational whose partial sums fit in 53 bits, so the filters are exact; past
  // that the alternating expansion of P_K rounds and the pair stops reconstructing to 1e-12.
  if (dual_order > kMaxDualOrder)
    throw std::invalid_argument(what + "dual order must be at most " + std::to_string(kMaxDualOrder));
  const int N = degree + 1;
  if ((N + dual_order) % 2 != 0)
    throw std::invalid_argument(what + "N + Ñ = " + std::to_string(N + dual_order) +
                                " is odd; CDF(N, Ñ) needs N + Ñ even (dual order " +
                                (N % 2 == 0 ? "even" : "odd") + " for degree " + std::to_string(degree) + ")");
  const int K = (N + dual_order) / 2;

  WaveletPair w;
  w.degree = degree;
  w.dual_order = dual_order;
  w.coarse_shift = (degree % 2 == 0) ? 0.5 : 0.0;

  // g = 2((1+z)/2)^N, moved so that it is centred on 0 (N even) or ½ (N odd).
  w.synthesis_low = binomial_factor(N);
  for (double& t : w.synthesis_low.taps) t *= 2.0;
  w.synthesis_low.first = -(N / 2);

  // h̃ = ((1+z)/2)^Ñ P_K: the binomial factor is centred on Ñ/2 and P_K on 0; Ñ has N's parity, so moving by
  // −⌊Ñ/2⌋ puts h̃ on the same centre as g.
  w.analysis_low = multiply(binomial_factor(dual_order), daubechies_polynomial(K));
  w.analysis_low.first -= dual_order / 2;

  w.synthesis_high = alternating_flip(w.analysis_low);
  w.analysis_high = alternating_flip(w.synthesis_low);
  return w;
}

WaveletPair default_wavelet(int degree) {
  switch (degree) {
    case 1: return make_cdf_wavelet(1, 2);
    case 2: return make_cdf_wavelet(2, 3);
    case 3: return make_cdf_wavelet(3, 2);
    default:
      throw std::invalid_argument("default_wavelet: degree must be 1, 2 or 3 (got " + std::to_string(degree) + ")");
  }
}

WaveletPair paper_wavelet() { return make_cdf_wavelet(2, 1); }

}  // namespace iso
