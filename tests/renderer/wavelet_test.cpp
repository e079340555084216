// Tests for the CDF spline wavelets and the expansive 1D/3D transforms (iso/wavelet.h). Self-contained: no
// ../shared data is read, so no suite here is named Data* or Golden*.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "iso/wavelet.h"

namespace iso {
namespace {

struct PairSpec {
  int degree, dual_order;
};
// Every pair offered: two dual orders per degree.
const std::vector<PairSpec> kPairs = {{1, 2}, {1, 4}, {2, 1}, {2, 3}, {3, 2}, {3, 4}};
const std::vector<Border> kBorders = {Border::mirror, Border::periodic, Border::zero};

std::vector<double> random_signal(std::size_t n, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> x(n);
  for (double& v : x) v = u(rng);
  return x;
}

/// max |a − b| / max |a|.
template <class T>
double relative_error(const std::vector<T>& a, const std::vector<T>& b) {
  EXPECT_EQ(a.size(), b.size());
  double err = 0.0, ref = 0.0;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    err = std::max(err, std::abs(static_cast<double>(a[i]) - static_cast<double>(b[i])));
    ref = std::max(ref, std::abs(static_cast<double>(a[i])));
  }
  return ref > 0.0 ? err / ref : err;
}

std::string format_error(double e) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", e);
  return buf;
}

/// Σ_k a_{k−2m} b_{k−2m'} for shift s = m' − m.
double correlate(const Filter& a, const Filter& b, int s) {
  double sum = 0.0;
  for (int k = a.first; k <= a.last(); ++k) sum += a.at(k) * b.at(k - 2 * s);
  return sum;
}

double moment(const Filter& f, int p) {
  double sum = 0.0;
  for (int k = f.first; k <= f.last(); ++k) sum += std::pow(static_cast<double>(k), p) * f.at(k);
  return sum;
}

void expect_taps(const Filter& f, int first, const std::vector<double>& taps) {
  EXPECT_EQ(f.first, first);
  ASSERT_EQ(f.taps.size(), taps.size());
  for (std::size_t i = 0; i < taps.size(); ++i) EXPECT_DOUBLE_EQ(f.taps[i], taps[i]) << "tap " << i;
}

// ---------------------------------------------------------------------------------------------------- filters

TEST(WaveletFilters, KnownTapsCdf22) {
  const WaveletPair w = make_cdf_wavelet(1, 2);
  EXPECT_EQ(w.name(), "cdf2.2");
  EXPECT_EQ(w.coarse_shift, 0.0);
  expect_taps(w.synthesis_low, -1, {0.5, 1.0, 0.5});
  expect_taps(w.analysis_low, -2, {-1.0 / 8, 2.0 / 8, 6.0 / 8, 2.0 / 8, -1.0 / 8});
  // The detail is the prediction residual x[2m+1] − (x[2m] + x[2m+2])/2.
  expect_taps(w.analysis_high, 0, {-0.5, 1.0, -0.5});
}

TEST(WaveletFilters, KnownTapsCdf31IsThePaperPair) {
  const WaveletPair w = paper_wavelet();
  EXPECT_EQ(w.name(), "cdf3.1");
  EXPECT_EQ(w.degree, 2);
  EXPECT_EQ(w.coarse_shift, 0.5);
  expect_taps(w.synthesis_low, -1, {0.25, 0.75, 0.75, 0.25});
  expect_taps(w.analysis_low, -1, {-0.25, 0.75, 0.75, -0.25});
}

TEST(WaveletFilters, DefaultsAndNames) {
  EXPECT_EQ(default_wavelet(1).name(), "cdf2.2");
  EXPECT_EQ(default_wavelet(2).name(), "cdf3.3");
  EXPECT_EQ(default_wavelet(3).name(), "cdf4.2");
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    EXPECT_EQ(w.name(), "cdf" + std::to_string(p.degree + 1) + "." + std::to_string(p.dual_order));
  }
}

TEST(WaveletFilters, SumsAndSymmetry) {
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    SCOPED_TRACE(w.name());
    EXPECT_NEAR(moment(w.synthesis_low, 0), 2.0, 1e-15);
    EXPECT_NEAR(moment(w.analysis_low, 0), 1.0, 1e-15);
    EXPECT_NEAR(moment(w.synthesis_high, 0), 0.0, 1e-15);
    EXPECT_NEAR(moment(w.analysis_high, 0), 0.0, 1e-15);
    // g is 2^{−d} binom(d+1, ·).
    ASSERT_EQ(w.synthesis_low.taps.size(), static_cast<std::size_t>(p.degree + 2));
    EXPECT_EQ(w.synthesis_low.first, -((p.degree + 1) / 2));
    const bool odd = p.degree % 2 == 1;
    // Low passes: symmetric about 0 (odd degree) or ½ (even degree), i.e. f_k = f_{c−k} with c = 0 or 1.
    // High passes: about 1 (odd), or antisymmetric about ½ (even).
    const int c = odd ? 0 : 1;
    for (int k = -12; k <= 12; ++k) {
      EXPECT_EQ(w.synthesis_low.at(k), w.synthesis_low.at(c - k)) << k;
      EXPECT_EQ(w.analysis_low.at(k), w.analysis_low.at(c - k)) << k;
      if (odd) {
        EXPECT_EQ(w.synthesis_high.at(k), w.synthesis_high.at(2 - k)) << k;
        EXPECT_EQ(w.analysis_high.at(k), w.analysis_high.at(2 - k)) << k;
      } else {
        EXPECT_EQ(w.synthesis_high.at(k), -w.synthesis_high.at(1 - k)) << k;
        EXPECT_EQ(w.analysis_high.at(k), -w.analysis_high.at(1 - k)) << k;
      }
    }
    // First moment of h̃ is the coarse position offset: a[m] of a ramp sits at 2m + coarse_shift.
    EXPECT_NEAR(moment(w.analysis_low, 1), w.coarse_shift, 1e-15);
  }
}

TEST(WaveletFilters, Biorthogonality) {
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    SCOPED_TRACE(w.name());
    for (int s = -8; s <= 8; ++s) {
      const double delta = s == 0 ? 1.0 : 0.0;
      EXPECT_NEAR(correlate(w.analysis_low, w.synthesis_low, s), delta, 1e-14) << "shift " << s;
      EXPECT_NEAR(correlate(w.analysis_high, w.synthesis_high, s), delta, 1e-14) << "shift " << s;
      EXPECT_NEAR(correlate(w.analysis_low, w.synthesis_high, s), 0.0, 1e-14) << "shift " << s;
      EXPECT_NEAR(correlate(w.analysis_high, w.synthesis_low, s), 0.0, 1e-14) << "shift " << s;
    }
  }
}

TEST(WaveletFilters, VanishingMoments) {
  // h̃1 is the flip of g = 2((1+z)/2)^N, so it annihilates polynomials of degree < N (the ones β_d reproduces);
  // g1 is the flip of h̃, which carries ((1+z)/2)^Ñ, so the synthesis wavelet has Ñ vanishing moments.
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    SCOPED_TRACE(w.name());
    const int N = p.degree + 1, Nd = p.dual_order;
    for (int q = 0; q < N; ++q) EXPECT_NEAR(moment(w.analysis_high, q), 0.0, 1e-12) << "p=" << q;
    EXPECT_GT(std::abs(moment(w.analysis_high, N)), 1e-3);
    for (int q = 0; q < Nd; ++q) EXPECT_NEAR(moment(w.synthesis_high, q), 0.0, 1e-12) << "p=" << q;
    EXPECT_GT(std::abs(moment(w.synthesis_high, Nd)), 1e-3);
  }
}

TEST(WaveletFilters, InvalidArgumentsThrowWithAMessage) {
  auto message = [](auto&& fn) {
    try {
      fn();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("<no throw>");
  };
  EXPECT_NE(message([] { make_cdf_wavelet(0, 2); }).find("degree must be 1, 2 or 3"), std::string::npos);
  EXPECT_NE(message([] { make_cdf_wavelet(4, 2); }).find("degree must be 1, 2 or 3"), std::string::npos);
  EXPECT_NE(message([] { make_cdf_wavelet(3, 0); }).find("dual order must be at least 1"), std::string::npos);
  EXPECT_NE(message([] { make_cdf_wavelet(3, 22); }).find("at most 20"), std::string::npos);
  EXPECT_NO_THROW(make_cdf_wavelet(3, 20));
  EXPECT_NE(message([] { make_cdf_wavelet(3, 3); }).find("even"), std::string::npos);
  EXPECT_NE(message([] { make_cdf_wavelet(2, 2); }).find("even"), std::string::npos);
  EXPECT_NE(message([] { make_cdf_wavelet(1, 1); }).find("odd"), std::string::npos);
  EXPECT_NE(message([] { default_wavelet(0); }).find("degree"), std::string::npos);
  EXPECT_NE(message([] { parse_border("clamp"); }).find("clamp"), std::string::npos);
}

TEST(WaveletFilters, BorderNames) {
  for (Border b : kBorders) EXPECT_EQ(parse_border(to_string(b)), b);
  EXPECT_EQ(to_string(Border::mirror), "mirror");
  EXPECT_EQ(to_string(Border::periodic), "periodic");
  EXPECT_EQ(to_string(Border::zero), "zero");
}

// ---------------------------------------------------------------------------------------------------- 1D

TEST(Wavelet1D, ExtendIndex) {
  // n = 4, period 2(n − 1) = 6: … 0 1 2 3 2 1 | 0 1 2 3 | 2 1 0 1 2 …
  const int expect_mirror[] = {0, 1, 2, 3, 2, 1, 0, 1, 2, 3, 2, 1, 0};  // i = −6 … 6
  for (int i = -6; i <= 6; ++i) EXPECT_EQ(extend_index(i, 4, Border::mirror), expect_mirror[i + 6]) << i;
  for (int i = -6; i <= 6; ++i) EXPECT_EQ(extend_index(i, 4, Border::periodic), ((i % 4) + 4) % 4) << i;
  for (int i = -6; i <= 6; ++i) EXPECT_EQ(extend_index(i, 4, Border::zero), (i >= 0 && i < 4) ? i : -1) << i;
  for (int i = -3; i <= 3; ++i) EXPECT_EQ(extend_index(i, 1, Border::mirror), 0);
  EXPECT_EQ(extend_index(-1, 2, Border::mirror), 1);
  EXPECT_EQ(extend_index(2, 2, Border::mirror), 0);
}

TEST(Wavelet1D, KeptRange) {
  const WaveletPair w = make_cdf_wavelet(1, 2);
  // g on [−1, 1]: coefficient m touches [0, 7] for 2m + 1 ≥ 0 and 2m − 1 ≤ 7.
  EXPECT_EQ(kept_range(w.synthesis_low, 8), (std::array<int, 2>{0, 4}));
  // g1 on [−1, 3].
  EXPECT_EQ(kept_range(w.synthesis_high, 8), (std::array<int, 2>{-1, 4}));
  EXPECT_EQ(kept_range(w.synthesis_low, 1), (std::array<int, 2>{0, 0}));
  EXPECT_THROW(kept_range(w.synthesis_low, 0), std::invalid_argument);
}

TEST(Wavelet1D, PerfectReconstructionAllLengthsBordersPairsLevels) {
  std::mt19937_64 rng(12345);
  std::vector<int> lengths;
  for (int n = 1; n <= 70; ++n) lengths.push_back(n);
  lengths.push_back(256);
  double worst = 0.0;
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    for (Border b : kBorders)
      for (int n : lengths) {
        const std::vector<double> x = random_signal(static_cast<std::size_t>(n), rng);
        for (int levels = 1; levels <= 5; ++levels) {
          const auto c = analyze_1d(x, w, b, levels);
          ASSERT_EQ(c.size(), static_cast<std::size_t>(levels));
          const double err = relative_error(x, synthesize_1d(c, w));
          worst = std::max(worst, err);
          ASSERT_LE(err, 1e-12) << w.name() << " " << to_string(b) << " n=" << n << " levels=" << levels;
        }
      }
  }
  RecordProperty("worst_relative_error", format_error(worst));
}

TEST(Wavelet1D, PerfectReconstructionWidestPairs) {
  // The longest filters allowed, on signals much shorter than them: the mirror rule reflects many times over.
  std::mt19937_64 rng(4321);
  double worst = 0.0;
  for (const PairSpec p : {PairSpec{1, 20}, PairSpec{2, 19}, PairSpec{3, 20}}) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    for (Border b : kBorders)
      for (int n : {1, 2, 3, 7, 30, 101}) {
        const std::vector<double> x = random_signal(static_cast<std::size_t>(n), rng);
        const double err = relative_error(x, synthesize_1d(analyze_1d(x, w, b, 3), w));
        worst = std::max(worst, err);
        EXPECT_LE(err, 1e-12) << w.name() << " " << to_string(b) << " n=" << n;
      }
  }
  RecordProperty("worst_relative_error", format_error(worst));
}

TEST(Wavelet1D, SingleLevelMatchesMultiLevelAndLayout) {
  std::mt19937_64 rng(7);
  const WaveletPair w = default_wavelet(3);
  const std::vector<double> x = random_signal(37, rng);
  const Dwt1D c = analyze_1d(x, w, Border::mirror);
  EXPECT_EQ(c.n, 37);
  const auto ra = kept_range(w.synthesis_low, 37), rd = kept_range(w.synthesis_high, 37);
  EXPECT_EQ(c.approx_first, ra[0]);
  EXPECT_EQ(c.detail_first, rd[0]);
  EXPECT_EQ(c.approx.size(), static_cast<std::size_t>(ra[1] - ra[0] + 1));
  EXPECT_EQ(c.detail.size(), static_cast<std::size_t>(rd[1] - rd[0] + 1));
  const auto levels = analyze_1d(x, w, Border::mirror, 2);
  EXPECT_EQ(levels[0].approx, c.approx);
  EXPECT_EQ(levels[1].n, static_cast<int>(c.approx.size()));
  EXPECT_LE(relative_error(x, synthesize_1d(c, w)), 1e-12);
}

TEST(Wavelet1D, ConstantsMapToConstants) {
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    for (Border b : {Border::mirror, Border::periodic}) {
      const Dwt1D c = analyze_1d(std::vector<double>(23, 3.5), w, b);
      for (double a : c.approx) EXPECT_NEAR(a, 3.5, 1e-13) << w.name();
      for (double d : c.detail) EXPECT_NEAR(d, 0.0, 1e-13) << w.name();
    }
  }
}

TEST(Wavelet1D, RampPreservedAwayFromBorders) {
  // With Σ h̃ = 1 and h̃ symmetric about coarse_shift, a[m] of a ramp is the ramp at 2m + coarse_shift; h̃1 has
  // N ≥ 2 vanishing moments, so interior details of a ramp vanish. Two levels: level 2's coefficient m sits at
  // level-1 index 2m + shift + approx_first, i.e. fine position 2(2m + shift + approx_first) + shift.
  const int n = 96;
  std::vector<double> x(n);
  for (int k = 0; k < n; ++k) x[static_cast<std::size_t>(k)] = 0.3 * k - 2.0;
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    const Filter& h = w.analysis_low;
    for (Border b : kBorders) {
      SCOPED_TRACE(w.name() + " " + to_string(b));
      const auto lv = analyze_1d(x, w, b, 2);
      int checked = 0;
      for (std::size_t e = 0; e < lv[0].approx.size(); ++e) {
        const int m = static_cast<int>(e) + lv[0].approx_first;
        if (2 * m + h.first < 0 || 2 * m + h.last() > n - 1) continue;
        EXPECT_NEAR(lv[0].approx[e], 0.3 * (2 * m + w.coarse_shift) - 2.0, 1e-12) << "m=" << m;
        ++checked;
      }
      EXPECT_GT(checked, n / 2 - 12);
      for (std::size_t e = 0; e < lv[0].detail.size(); ++e) {
        const int m = static_cast<int>(e) + lv[0].detail_first;
        const Filter& h1 = w.analysis_high;
        if (2 * m + h1.first < 0 || 2 * m + h1.last() > n - 1) continue;
        EXPECT_NEAR(lv[0].detail[e], 0.0, 1e-12) << "m=" << m;
      }
      // Level 2, away from both borders of both levels (its reach on the fine grid is about 3|h̃|).
      const int n1 = lv[1].n, reach = 3 * static_cast<int>(h.taps.size());
      int checked2 = 0;
      for (std::size_t e = 0; e < lv[1].approx.size(); ++e) {
        const int m = static_cast<int>(e) + lv[1].approx_first;
        if (2 * m + h.first < 0 || 2 * m + h.last() > n1 - 1) continue;
        const double fine = 2.0 * (2 * m + w.coarse_shift + lv[0].approx_first) + w.coarse_shift;
        if (fine < reach || fine > n - 1 - reach) continue;
        EXPECT_NEAR(lv[1].approx[e], 0.3 * fine - 2.0, 1e-12) << "level 2, m=" << m;
        ++checked2;
      }
      EXPECT_GE(checked2, 8);
    }
  }
}

TEST(Wavelet1D, InvalidInputs) {
  const WaveletPair w = default_wavelet(3);
  EXPECT_THROW(analyze_1d(std::vector<double>{}, w, Border::mirror), std::invalid_argument);
  EXPECT_THROW(analyze_1d(std::vector<double>(5, 1.0), w, Border::mirror, 0), std::invalid_argument);
  EXPECT_THROW(synthesize_1d(std::vector<Dwt1D>{}, w), std::invalid_argument);
  Dwt1D c = analyze_1d(std::vector<double>(9, 1.0), w, Border::mirror);
  c.approx.pop_back();
  EXPECT_THROW(synthesize_1d(c, w), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------------- 3D

template <class T>
Array3<T> random_array(std::array<int, 3> dims, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Array3<T> a(dims);
  for (T& v : a.data) v = static_cast<T>(u(rng));
  return a;
}

/// Independent reference: analyze_1d along every x line, then y, then z, for one band.
Array3<double> reference_band(const Array3<double>& x, const WaveletPair& w, Border border, int band) {
  Array3<double> cur = x;
  for (int axis = 0; axis < 3; ++axis) {
    const bool high = (band >> axis) & 1;
    const auto ax = static_cast<std::size_t>(axis);
    const int n = cur.dims[ax];
    const auto r = kept_range(high ? w.synthesis_high : w.synthesis_low, n);
    std::array<int, 3> od = cur.dims;
    od[ax] = r[1] - r[0] + 1;
    Array3<double> next(od);
    const std::size_t a1 = (ax + 1) % 3, a2 = (ax + 2) % 3;
    for (int p = 0; p < cur.dims[a1]; ++p)
      for (int q = 0; q < cur.dims[a2]; ++q) {
        std::vector<double> line(static_cast<std::size_t>(n));
        std::array<int, 3> idx{};
        idx[a1] = p;
        idx[a2] = q;
        for (int i = 0; i < n; ++i) {
          idx[ax] = i;
          line[static_cast<std::size_t>(i)] = cur.at(idx[0], idx[1], idx[2]);
        }
        const Dwt1D c = analyze_1d(line, w, border);
        const auto& coeffs = high ? c.detail : c.approx;
        for (int e = 0; e < od[ax]; ++e) {
          idx[ax] = e;
          next.at(idx[0], idx[1], idx[2]) = coeffs[static_cast<std::size_t>(e)];
        }
      }
    cur = std::move(next);
  }
  return cur;
}

TEST(Wavelet3D, BandsMatchTheOneDimensionalRule) {
  std::mt19937_64 rng(99);
  // 90×50×4: after the x and y passes a z row is over 1024 doubles, so the blocked kernels are exercised too.
  for (std::array<int, 3> dims : {std::array<int, 3>{19, 22, 17}, std::array<int, 3>{90, 50, 4}}) {
    const Array3<double> x = random_array<double>(dims, rng);
    for (const PairSpec p : {PairSpec{3, 2}, PairSpec{2, 1}})
      for (Border b : kBorders) {
        const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
        SCOPED_TRACE(w.name() + " " + to_string(b));
        const Dwt3D<double> c = analyze_3d(x, w, b);
        EXPECT_EQ(c.fine_dims, dims);
        for (int band = 0; band < 8; ++band) {
          const Array3<double> ref = reference_band(x, w, b, band);
          const auto& got = c.band[static_cast<std::size_t>(band)];
          ASSERT_EQ(got.dims, ref.dims) << "band " << band;
          EXPECT_LE(relative_error(ref.data, got.data), 1e-13) << "band " << band;
          for (std::size_t a = 0; a < 3; ++a)
            EXPECT_EQ(c.first[static_cast<std::size_t>(band)][a],
                      kept_range(((band >> a) & 1) ? w.synthesis_high : w.synthesis_low, dims[a])[0]);
        }
      }
  }
}

TEST(Wavelet3D, PerfectReconstructionDouble) {
  std::mt19937_64 rng(2024);
  const Array3<double> x = random_array<double>({19, 22, 17}, rng);
  double worst = 0.0;
  for (const auto& p : kPairs)
    for (Border b : kBorders) {
      const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
      const Array3<double> y = synthesize_3d(analyze_3d(x, w, b), w);
      ASSERT_EQ(y.dims, x.dims);
      const double err = relative_error(x.data, y.data);
      worst = std::max(worst, err);
      EXPECT_LE(err, 1e-12) << w.name() << " " << to_string(b);
    }
  RecordProperty("worst_relative_error", format_error(worst));
}

TEST(Wavelet3D, PerfectReconstructionFloat) {
  std::mt19937_64 rng(77);
  double worst = 0.0;
  for (std::array<int, 3> dims : {std::array<int, 3>{19, 22, 17}, std::array<int, 3>{90, 50, 4}}) {
    const Array3<float> x = random_array<float>(dims, rng);
    for (const auto& p : kPairs)
      for (Border b : kBorders) {
        const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
        const Array3<float> y = synthesize_3d(analyze_3d(x, w, b), w);
        const double err = relative_error(x.data, y.data);
        worst = std::max(worst, err);
        EXPECT_LE(err, 1e-5) << w.name() << " " << to_string(b);
      }
  }
  RecordProperty("worst_relative_error", format_error(worst));
}

TEST(Wavelet3D, TinyArraysReconstruct) {
  std::mt19937_64 rng(5);
  const WaveletPair w = default_wavelet(3);
  for (std::array<int, 3> dims : {std::array<int, 3>{1, 1, 1}, std::array<int, 3>{2, 1, 3}, std::array<int, 3>{1, 5, 2}})
    for (Border b : kBorders) {
      const Array3<double> x = random_array<double>(dims, rng);
      EXPECT_LE(relative_error(x.data, synthesize_3d(analyze_3d(x, w, b), w).data), 1e-12);
    }
}

TEST(Wavelet3D, LowpassEqualsApproximationBand) {
  std::mt19937_64 rng(31);
  const Array3<float> xf = random_array<float>({33, 20, 27}, rng);
  const Array3<double> xd = random_array<double>({18, 25, 9}, rng);
  for (const auto& p : kPairs)
    for (Border b : kBorders) {
      const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
      std::array<int, 3> first{};
      const Array3<float> lf = analyze_lowpass_3d(xf, w, b, first);
      const Dwt3D<float> cf = analyze_3d(xf, w, b);
      EXPECT_EQ(first, cf.first[0]);
      EXPECT_EQ(lf.dims, cf.band[0].dims);
      EXPECT_EQ(lf.data, cf.band[0].data) << w.name() << " " << to_string(b);  // same passes, same order
      const Array3<double> ld = analyze_lowpass_3d(xd, w, b, first);
      const Dwt3D<double> cd = analyze_3d(xd, w, b);
      EXPECT_EQ(first, cd.first[0]);
      EXPECT_EQ(ld.data, cd.band[0].data) << w.name() << " " << to_string(b);
    }
}

TEST(Wavelet3D, LinearRampPreservedInTheInterior) {
  const std::array<int, 3> dims{30, 28, 26};
  Array3<double> x(dims);
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) x.at(i, j, k) = 0.5 * i - 0.25 * j + 0.125 * k + 1.0;
  for (const auto& p : kPairs) {
    const WaveletPair w = make_cdf_wavelet(p.degree, p.dual_order);
    std::array<int, 3> first{};
    const Array3<double> a = analyze_lowpass_3d(x, w, Border::mirror, first);
    const Filter& h = w.analysis_low;
    auto interior = [&](int m, int n) { return 2 * m + h.first >= 0 && 2 * m + h.last() <= n - 1; };
    for (int k = 0; k < a.dims[2]; ++k)
      for (int j = 0; j < a.dims[1]; ++j)
        for (int i = 0; i < a.dims[0]; ++i) {
          const int mi = i + first[0], mj = j + first[1], mk = k + first[2];
          if (!interior(mi, dims[0]) || !interior(mj, dims[1]) || !interior(mk, dims[2])) continue;
          const double s = w.coarse_shift;
          const double expect = 0.5 * (2 * mi + s) - 0.25 * (2 * mj + s) + 0.125 * (2 * mk + s) + 1.0;
          ASSERT_NEAR(a.at(i, j, k), expect, 1e-12) << w.name();
        }
  }
}

TEST(Wavelet3D, InvalidInputs) {
  const WaveletPair w = default_wavelet(3);
  Array3<float> empty;
  std::array<int, 3> first{};
  EXPECT_THROW(analyze_lowpass_3d(empty, w, Border::mirror, first), std::invalid_argument);
  EXPECT_THROW(analyze_3d(empty, w, Border::mirror), std::invalid_argument);
  Array3<float> x({4, 4, 4});
  Dwt3D<float> c = analyze_3d(x, w, Border::mirror);
  c.first[3][1] += 1;
  EXPECT_THROW(synthesize_3d(c, w), std::invalid_argument);
  // Bands made for another pair do not fit.
  EXPECT_THROW(synthesize_3d(analyze_3d(x, w, Border::mirror), default_wavelet(1)), std::invalid_argument);
}

}  // namespace
}  // namespace iso
