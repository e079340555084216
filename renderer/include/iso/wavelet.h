#pragma once
/// \file wavelet.h
/// Biorthogonal spline (Cohen–Daubechies–Feauveau) wavelets, derived in code, and the 1D and 3D discrete
/// wavelet transform built on them (CONVENTIONS §3).
///
/// Conventions of this module (all filters are finite Laurent sequences, `taps[k - first]` = f_k):
///   analysis   a[m] = Σ_k h̃_{k−2m} x[k],   d[m] = Σ_k h̃1_{k−2m} x[k]
///   synthesis  x[k] = Σ_m a[m] g_{k−2m} + Σ_m d[m] g1_{k−2m}
/// with g the B-spline refinement mask of β_d (Σ g = 2) and Σ h̃ = 1, so constants map to constants.
/// Coarse coefficient m sits at fine position 2m + coarse_shift (0 for odd d, ½ for even d, whose
/// filters are centred on half-integers).
///
/// The transform is expansive (like PyWavelets): it keeps every coefficient whose synthesis filter touches
/// [0, n), computed from the border-extended signal. Reconstruction is therefore exact for any length and any
/// border rule, and coarse levels come with the few coefficients just beyond the borders that rendering needs.

#include <array>
#include <string>
#include <vector>

namespace iso {

/// How a signal is extended beyond [0, n): mirror is whole-sample symmetric (x[−i] = x[i], x[n−1+i] = x[n−1−i]),
/// the same rule as the spline field; periodic is x[i + n] = x[i]; zero is 0 outside.
enum class Border { mirror, periodic, zero };
Border parse_border(const std::string& name);  ///< "mirror", "periodic", "zero"; throws std::invalid_argument
std::string to_string(Border b);

/// A finite filter f_k for k in [first, first + taps.size()).
struct Filter {
  int first = 0;
  std::vector<double> taps;
  int last() const { return first + static_cast<int>(taps.size()) - 1; }
  double at(int k) const { return (k < first || k > last()) ? 0.0 : taps[static_cast<std::size_t>(k - first)]; }
};

/// A CDF spline wavelet pair whose synthesis scaling function is β_degree (primal order N = degree + 1) and whose
/// dual has `dual_order` (Ñ) vanishing moments.
struct WaveletPair {
  int degree = 3;
  int dual_order = 2;
  Filter analysis_low;    ///< h̃
  Filter analysis_high;   ///< h̃1
  Filter synthesis_low;   ///< g (B-spline refinement mask)
  Filter synthesis_high;  ///< g1
  double coarse_shift = 0.0;  ///< 0 for odd degree, 0.5 for even degree
  std::string name() const;   ///< "cdf4.2" = CDF(N=4, Ñ=2)
};

/// Derives the CDF(N = degree+1, Ñ = dual_order) filters from the B-spline mask and Daubechies' polynomial.
/// Throws std::invalid_argument unless degree ∈ {1,2,3}, 1 ≤ dual_order ≤ 20 and N + Ñ is even (beyond Ñ = 20 the
/// expansion is no longer exact in double and reconstruction degrades past 1e-12).
WaveletPair make_cdf_wavelet(int degree, int dual_order);
/// The default pair per degree, each with Ñ ≥ 2: d=1 → CDF(2,2), d=2 → CDF(3,3), d=3 → CDF(4,2).
WaveletPair default_wavelet(int degree);
/// The seed paper's pair: CDF(3,1) (N1 = 3, N2 = 1), quadratic synthesis.
WaveletPair paper_wavelet();

/// One level of the 1D transform. approx[e] is coefficient m = e + approx_first (likewise detail).
struct Dwt1D {
  std::vector<double> approx, detail;
  int approx_first = 0, detail_first = 0;
  int n = 0;  ///< length of the signal analysed
};

/// Index range [first, last] of the coefficients kept for a signal of length n (see the file comment).
std::array<int, 2> kept_range(const Filter& synthesis, int n);
/// The sample that position i (any integer) of the extended signal reads, for a signal of length n ≥ 1, or −1
/// where the extension is zero. Mirror reflects repeatedly (period 2(n−1)), so it holds for any i.
int extend_index(int i, int n, Border b);

Dwt1D analyze_1d(const std::vector<double>& x, const WaveletPair& w, Border border);
std::vector<double> synthesize_1d(const Dwt1D& c, const WaveletPair& w);

/// Multi-level 1D transform: levels[0] analyses x, levels[j] analyses levels[j−1].approx.
std::vector<Dwt1D> analyze_1d(const std::vector<double>& x, const WaveletPair& w, Border border, int levels);
std::vector<double> synthesize_1d(const std::vector<Dwt1D>& levels, const WaveletPair& w);

/// A dense 3D array, x fastest.
template <class T>
struct Array3 {
  std::array<int, 3> dims{0, 0, 0};
  std::vector<T> data;
  Array3() = default;
  explicit Array3(std::array<int, 3> d) : dims(d), data(static_cast<std::size_t>(d[0]) * d[1] * d[2]) {}
  std::size_t size() const { return data.size(); }
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) + static_cast<std::size_t>(dims[0]) *
                                             (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims[1]) * k);
  }
  T& at(int i, int j, int k) { return data[index(i, j, k)]; }
  const T& at(int i, int j, int k) const { return data[index(i, j, k)]; }
};

/// A read-only view of a 3D array, x fastest, whose rows and planes may be padded: element (i, j, k) is
/// data[i + j·stride_y + k·stride_z]. The build reads level 0 in place inside its border-extended grid.
template <class T>
struct ConstView3 {
  const T* data = nullptr;
  std::array<int, 3> dims{0, 0, 0};
  std::size_t stride_y = 0, stride_z = 0;
};
/// The dense view of a whole Array3.
template <class T>
ConstView3<T> view_of(const Array3<T>& a) {
  const std::size_t sy = static_cast<std::size_t>(a.dims[0]);
  return {a.data.data(), a.dims, sy, sy * static_cast<std::size_t>(a.dims[1])};
}

/// One level of the separable 3D transform: band[b] with bit 0/1/2 of b set where the x/y/z filter was the
/// high pass; band[0] is the approximation. first[b] is the coefficient index of element 0 per axis.
template <class T>
struct Dwt3D {
  std::array<Array3<T>, 8> band;
  std::array<std::array<int, 3>, 8> first{};
  std::array<int, 3> fine_dims{0, 0, 0};
};

/// Full 3D analysis (all eight bands), parallel over lines.
template <class T>
Dwt3D<T> analyze_3d(const Array3<T>& x, const WaveletPair& w, Border border);
/// Only the approximation band (the fast path for building levels without compression); `first` gets the
/// coefficient index of element 0 per axis.
template <class T>
Array3<T> analyze_lowpass_3d(const Array3<T>& x, const WaveletPair& w, Border border, std::array<int, 3>& first);
/// The same, reading a (possibly padded) view.
template <class T>
Array3<T> analyze_lowpass_3d(const ConstView3<T>& x, const WaveletPair& w, Border border, std::array<int, 3>& first);
/// Exact inverse of analyze_3d.
template <class T>
Array3<T> synthesize_3d(const Dwt3D<T>& c, const WaveletPair& w);

}  // namespace iso
