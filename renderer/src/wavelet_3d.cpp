/// \file wavelet_3d.cpp
/// The separable 3D DWT: the 1D rule of wavelet_transform.cpp applied along x, then y, then z (synthesis in the
/// reverse order), each line independently, summed in double.
///
/// Every pass reduces to one kernel, `fir`: dst[i] = Σ_t c_t · src_t[i] over contiguous rows, with x as the inner,
/// vectorised loop. Along y and z the rows are whole x-rows or xy-slices, picked per output index from a table of
/// border-extended source indices made once per axis, so no border logic runs per sample. Along x a line is
/// gathered into its border-extended form split by parity (polyphase), which turns the stride-2 filter into the
/// same kernel; synthesis along x zero-stuffs instead.
///
/// The passes are fused slice by slice rather than run over whole intermediate volumes: those would be tens of
/// MiB each, and first-touching fresh pages for them cost more than the arithmetic. Analysis keeps a small
/// per-task cache of x-then-y filtered input slices, from which each output z-slice is one kernel call; synthesis
/// makes each output z-slice from the bands directly. Parallelism is over z-chunks with iso::parallel_for, which
/// must therefore not be called from inside another parallel_for task.

#include <algorithm>
#include <climits>
#include <stdexcept>
#include <string>

#include "iso/thread_pool.h"
#include "iso/wavelet.h"

namespace iso {
namespace {

using Dims = std::array<int, 3>;

std::size_t volume_of(const Dims& d) {
  return static_cast<std::size_t>(d[0]) * static_cast<std::size_t>(d[1]) * static_cast<std::size_t>(d[2]);
}
std::size_t to_size(int v) { return static_cast<std::size_t>(v); }

constexpr std::size_t kLanes = 16;            ///< outputs per register block in fir
constexpr std::size_t kMinTaskWork = 1 << 16; ///< multiply-adds below which a transform runs on the caller alone

/// dst[i] = Σ_t coef[t] · src[t][i] for i < len, summed in double in the order t = 0, 1, … for every i, so the
/// result does not depend on where a block starts. ntaps = 0 writes zeros.
template <class In, class Out>
void fir(Out* __restrict dst, const In* const* src, const double* coef, std::size_t ntaps, std::size_t len) {
  std::size_t i = 0;
  for (; i + kLanes <= len; i += kLanes) {
    double acc[kLanes] = {};
    for (std::size_t t = 0; t < ntaps; ++t) {
      const In* __restrict s = src[t] + i;
      const double c = coef[t];
      for (std::size_t q = 0; q < kLanes; ++q) acc[q] += c * static_cast<double>(s[q]);
    }
    for (std::size_t q = 0; q < kLanes; ++q) dst[i + q] = static_cast<Out>(acc[q]);
  }
  for (; i < len; ++i) {
    double acc = 0.0;
    for (std::size_t t = 0; t < ntaps; ++t) acc += coef[t] * static_cast<double>(src[t][i]);
    dst[i] = static_cast<Out>(acc);
  }
}

/// Splits [0, count) into tasks for the pool: one task for small work (no hand-off cost), else `per_thread`
/// tasks per thread so that a busy core does not hold everyone up.
std::size_t task_count(std::size_t count, double work, std::size_t per_thread) {
  if (work < static_cast<double>(kMinTaskWork)) return 1;
  return std::clamp<std::size_t>(per_thread * ThreadPool::global().size(), 1, std::max<std::size_t>(1, count));
}

/// Runs fn(begin, end) over `tasks` contiguous pieces of [0, count).
template <class Fn>
void for_chunks(std::size_t count, std::size_t tasks, const Fn& fn) {
  const std::size_t chunk = (count + tasks - 1) / tasks;
  parallel_for(0, tasks, 1, [&](std::size_t task) {
    const std::size_t begin = task * chunk, end = std::min(count, begin + chunk);
    if (begin < end) fn(begin, end);
  });
}

/// One analysis channel along one axis: output e (coefficient lo + e) reads taps at source[2e + t].
struct AnalysisPlan {
  const Filter* h = nullptr;
  int lo = 0, count = 0;
  std::vector<int> source;  ///< sample index, or −1 where the zero border reads nothing
};

AnalysisPlan plan_analysis(const Filter& h, const Filter& s, int n, Border border) {
  AnalysisPlan p;
  p.h = &h;
  const auto r = kept_range(s, n);
  p.lo = r[0];
  p.count = r[1] - r[0] + 1;
  p.source.resize(2 * (to_size(p.count) - 1) + h.taps.size());
  for (std::size_t j = 0; j < p.source.size(); ++j)
    p.source[j] = extend_index(2 * p.lo + h.first + static_cast<int>(j), n, border);
  return p;
}

/// Gathers the taps of output e that read inside the array: row pointers base + source·stride and their weights.
template <class In>
std::size_t gather_taps(const AnalysisPlan& p, std::size_t e, const In* base, std::size_t stride, const In** src,
                        double* coef) {
  std::size_t used = 0;
  for (std::size_t t = 0; t < p.h->taps.size(); ++t) {
    const int k = p.source[2 * e + t];
    if (k < 0) continue;
    src[used] = base + to_size(k) * stride;
    coef[used++] = p.h->taps[t];
  }
  return used;
}

/// Analysis along x of single lines: the extended line is stored by parity, phase[j & 1][j >> 1] for extended
/// position j, so tap t of output e reads phase[t & 1][e + t/2] and the stride-2 filter is the contiguous kernel.
class LineAnalyzer {
 public:
  explicit LineAnalyzer(const AnalysisPlan& p)
      : plan_(p), half_(to_size(p.count) + p.h->taps.size() / 2 + 1), phase_(2 * half_, 0.0), src_(p.h->taps.size()) {
    for (std::size_t t = 0; t < src_.size(); ++t) src_[t] = phase_.data() + (t & 1) * half_ + t / 2;
  }
  // src_ points into phase_: a copy would read the original's buffer, a move keeps the buffer.
  LineAnalyzer(const LineAnalyzer&) = delete;
  LineAnalyzer(LineAnalyzer&&) = default;
  template <class In>
  void run(const In* x, double* out) {
    const std::vector<int>& source = plan_.source;
    for (std::size_t j = 0; j < source.size(); ++j)
      phase_[(j & 1) * half_ + (j >> 1)] = source[j] >= 0 ? static_cast<double>(x[source[j]]) : 0.0;
    fir(out, src_.data(), plan_.h->taps.data(), src_.size(), to_size(plan_.count));
  }

 private:
  const AnalysisPlan& plan_;
  std::size_t half_;
  std::vector<double> phase_;
  std::vector<const double*> src_;
};

/// One synthesis step along one axis: output k = Σ over terms[k] of coef · (coefficient row `row` of channel c).
struct SynthesisPlan {
  struct Term {
    int channel, row;
    double coef;
  };
  std::array<int, 2> lo{}, count{};
  std::vector<std::vector<Term>> terms;
};

SynthesisPlan plan_synthesis(const WaveletPair& w, int n) {
  const Filter* s[2] = {&w.synthesis_low, &w.synthesis_high};
  SynthesisPlan p;
  for (std::size_t c = 0; c < 2; ++c) {
    const auto r = kept_range(*s[c], n);
    p.lo[c] = r[0];
    p.count[c] = r[1] - r[0] + 1;
  }
  p.terms.resize(to_size(n));
  for (int k = 0; k < n; ++k)
    for (std::size_t c = 0; c < 2; ++c)
      for (int m = p.lo[c]; m < p.lo[c] + p.count[c]; ++m)
        if (const double g = s[c]->at(k - 2 * m); g != 0.0)
          p.terms[to_size(k)].push_back({static_cast<int>(c), m - p.lo[c], g});
  return p;
}

/// Synthesis along x of single lines: each channel is zero-stuffed, stuffed[c][2m + s.last] = coefficient m, so
/// that out[k] = Σ_t s_t stuffed[c][k + s.last − s.first − t] is the contiguous kernel again (half its products are
/// by zero, which is cheaper than per-sample index logic).
class LineSynthesizer {
 public:
  LineSynthesizer(const WaveletPair& w, const SynthesisPlan& p, int n) : plan_(p), n_(to_size(n)) {
    const Filter* s[2] = {&w.synthesis_low, &w.synthesis_high};
    for (std::size_t c = 0; c < 2; ++c) {
      last_[c] = s[c]->last();
      const std::size_t span = to_size(s[c]->last() - s[c]->first);
      stuffed_[c].assign(n_ + span, 0.0);
      for (std::size_t t = 0; t < s[c]->taps.size(); ++t) {
        src_.push_back(stuffed_[c].data() + span - t);
        coef_.push_back(s[c]->taps[t]);
      }
    }
  }
  LineSynthesizer(const LineSynthesizer&) = delete;  // src_ points into stuffed_
  template <class Out>
  void run(const double* approx, const double* detail, Out* out) {
    const double* in[2] = {approx, detail};
    for (std::size_t c = 0; c < 2; ++c)
      for (int e = 0; e < plan_.count[c]; ++e) stuffed_[c][to_size(2 * (plan_.lo[c] + e) + last_[c])] = in[c][e];
    fir(out, src_.data(), coef_.data(), src_.size(), n_);
  }

 private:
  const SynthesisPlan& plan_;
  std::size_t n_;
  std::array<int, 2> last_{};
  std::vector<double> stuffed_[2];
  std::vector<const double*> src_;
  std::vector<double> coef_;
};

void check_dims(const Dims& dims, const char* fn) {
  for (int d : dims)
    if (d < 1 || d > INT_MAX / 4)
      throw std::invalid_argument(std::string(fn) + ": every dimension must be in [1, INT_MAX/4]");
}

template <class T>
void check_input(const Array3<T>& x, const char* fn) {
  check_dims(x.dims, fn);
  if (x.data.size() != volume_of(x.dims)) throw std::invalid_argument(std::string(fn) + ": data size does not match dims");
}

/// Fused analysis into the bands b = cx + 2cy + 4cz with every channel c < channels (1: the approximation only;
/// 2: all eight). out[b] must already have its dims.
template <class T>
void analyze_fused(const ConstView3<T>& x, const WaveletPair& w, Border border, std::size_t channels,
                   const std::array<Array3<T>*, 8>& out) {
  const Filter* h[2] = {&w.analysis_low, &w.analysis_high};
  const Filter* s[2] = {&w.synthesis_low, &w.synthesis_high};
  const std::size_t ny = to_size(x.dims[1]);
  std::vector<AnalysisPlan> px, py, pz;
  for (std::size_t c = 0; c < channels; ++c) {
    px.push_back(plan_analysis(*h[c], *s[c], x.dims[0], border));
    py.push_back(plan_analysis(*h[c], *s[c], x.dims[1], border));
    pz.push_back(plan_analysis(*h[c], *s[c], x.dims[2], border));
  }
  // A cached slice holds the x-then-y results of one input z-slice, for every xy channel pair q = cx + 2cy.
  const std::size_t pairs = channels * channels;
  std::array<std::size_t, 4> offset{}, area{};
  std::size_t slice_size = 0;
  for (std::size_t q = 0; q < pairs; ++q) {
    area[q] = to_size(px[q % channels].count) * to_size(py[q / channels].count);
    offset[q] = slice_size;
    slice_size += area[q];
  }
  // Output coefficients m over the union of the z channels' ranges; coefficient m reads extended z positions in
  // 2m + [min first, max last], so that many slices cover any one m.
  int m_lo = INT_MAX, m_hi = INT_MIN, reach_lo = INT_MAX, reach_hi = INT_MIN;
  for (std::size_t c = 0; c < channels; ++c) {
    m_lo = std::min(m_lo, pz[c].lo);
    m_hi = std::max(m_hi, pz[c].lo + pz[c].count - 1);
    reach_lo = std::min(reach_lo, h[c]->first);
    reach_hi = std::max(reach_hi, h[c]->last());
  }
  const std::size_t capacity = to_size(reach_hi - reach_lo + 1);
  const std::size_t m_count = to_size(m_hi - m_lo + 1);
  std::size_t max_taps = 0;
  for (std::size_t c = 0; c < channels; ++c) max_taps = std::max(max_taps, h[c]->taps.size());
  const double work = static_cast<double>(volume_of(x.dims)) * static_cast<double>(max_taps * channels);
  // Each task recomputes the few slices its first outputs need; two tasks per thread keep that overhead small.
  const std::size_t tasks = task_count(m_count, work, 2);

  for_chunks(m_count, tasks, [&](std::size_t begin, std::size_t end) {
    std::vector<LineAnalyzer> line;
    line.reserve(channels);
    std::vector<std::vector<double>> after_x(channels);
    for (std::size_t c = 0; c < channels; ++c) {
      line.emplace_back(px[c]);
      after_x[c].resize(to_size(px[c].count) * ny);
    }
    std::vector<double> cache(capacity * slice_size);
    std::vector<int> held(capacity, -1);  // input z-slice in each cache slot, −1 for free
    std::vector<const double*> src(max_taps), pair_src(max_taps);
    std::vector<double> coef(max_taps);

    auto make_slice = [&](int z, double* slot) {
      const T* in = x.data + to_size(z) * x.stride_z;
      for (std::size_t cx = 0; cx < channels; ++cx) {
        const std::size_t row = to_size(px[cx].count);
        for (std::size_t j = 0; j < ny; ++j) line[cx].run(in + j * x.stride_y, after_x[cx].data() + j * row);
        for (std::size_t cy = 0; cy < channels; ++cy) {
          double* dst = slot + offset[cx + channels * cy];
          for (std::size_t e = 0; e < to_size(py[cy].count); ++e) {
            const std::size_t used = gather_taps<double>(py[cy], e, after_x[cx].data(), row, src.data(), coef.data());
            fir(dst + e * row, src.data(), coef.data(), used, row);
          }
        }
      }
    };

    std::vector<int> needed;
    for (std::size_t i = begin; i < end; ++i) {
      const int m = m_lo + static_cast<int>(i);
      needed.clear();
      for (std::size_t c = 0; c < channels; ++c) {
        if (m < pz[c].lo || m >= pz[c].lo + pz[c].count) continue;
        for (std::size_t t = 0; t < h[c]->taps.size(); ++t) {
          const int z = pz[c].source[2 * to_size(m - pz[c].lo) + t];
          if (z >= 0 && std::find(needed.begin(), needed.end(), z) == needed.end()) needed.push_back(z);
        }
      }
      for (int& slot : held)
        if (std::find(needed.begin(), needed.end(), slot) == needed.end()) slot = -1;
      for (int z : needed) {
        if (std::find(held.begin(), held.end(), z) != held.end()) continue;
        const std::size_t slot = to_size(std::find(held.begin(), held.end(), -1) - held.begin());
        make_slice(z, cache.data() + slot * slice_size);
        held[slot] = z;
      }
      for (std::size_t cz = 0; cz < channels; ++cz) {
        if (m < pz[cz].lo || m >= pz[cz].lo + pz[cz].count) continue;
        const std::size_t e = to_size(m - pz[cz].lo);
        // Tap t reads the cached slice of input z-slice source[2e + t]; each xy pair is one kernel call.
        std::size_t used = 0;
        for (std::size_t t = 0; t < h[cz]->taps.size(); ++t) {
          const int z = pz[cz].source[2 * e + t];
          if (z < 0) continue;
          const std::size_t slot = to_size(std::find(held.begin(), held.end(), z) - held.begin());
          src[used] = cache.data() + slot * slice_size;
          coef[used++] = h[cz]->taps[t];
        }
        for (std::size_t q = 0; q < pairs; ++q) {
          for (std::size_t t = 0; t < used; ++t) pair_src[t] = src[t] + offset[q];
          T* dst = out[q + pairs * cz]->data.data() + e * area[q];
          fir(dst, pair_src.data(), coef.data(), used, area[q]);
        }
      }
    }
  });
}

}  // namespace

template <class T>
Dwt3D<T> analyze_3d(const Array3<T>& x, const WaveletPair& w, Border border) {
  check_input(x, "analyze_3d");
  const Filter* s[2] = {&w.synthesis_low, &w.synthesis_high};
  Dwt3D<T> r;
  r.fine_dims = x.dims;
  std::array<Array3<T>*, 8> out{};
  for (std::size_t b = 0; b < 8; ++b) {
    Dims d{};
    for (std::size_t a = 0; a < 3; ++a) {
      const auto k = kept_range(*s[(b >> a) & 1], x.dims[a]);
      r.first[b][a] = k[0];
      d[a] = k[1] - k[0] + 1;
    }
    r.band[b] = Array3<T>(d);
    out[b] = &r.band[b];
  }
  analyze_fused(view_of(x), w, border, 2, out);
  return r;
}

template <class T>
Array3<T> analyze_lowpass_3d(const Array3<T>& x, const WaveletPair& w, Border border, std::array<int, 3>& first) {
  check_input(x, "analyze_lowpass_3d");
  return analyze_lowpass_3d(view_of(x), w, border, first);
}

template <class T>
Array3<T> analyze_lowpass_3d(const ConstView3<T>& x, const WaveletPair& w, Border border, std::array<int, 3>& first) {
  check_dims(x.dims, "analyze_lowpass_3d");
  Dims d{};
  for (std::size_t a = 0; a < 3; ++a) {
    const auto k = kept_range(w.synthesis_low, x.dims[a]);
    first[a] = k[0];
    d[a] = k[1] - k[0] + 1;
  }
  Array3<T> r(d);
  analyze_fused(x, w, border, 1, {&r, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr});
  return r;
}

template <class T>
Array3<T> synthesize_3d(const Dwt3D<T>& c, const WaveletPair& w) {
  const Dims& fine = c.fine_dims;
  for (int d : fine)
    if (d < 1 || d > INT_MAX / 4) throw std::invalid_argument("synthesize_3d: fine dims must be in [1, INT_MAX/4]");
  const SynthesisPlan plan[3] = {plan_synthesis(w, fine[0]), plan_synthesis(w, fine[1]), plan_synthesis(w, fine[2])};
  for (std::size_t b = 0; b < 8; ++b) {
    const auto& band = c.band[b];
    for (std::size_t a = 0; a < 3; ++a) {
      const std::size_t ch = (b >> a) & 1;
      if (band.dims[a] != plan[a].count[ch] || c.first[b][a] != plan[a].lo[ch])
        throw std::invalid_argument("synthesize_3d: band " + std::to_string(b) + " does not match a " + w.name() +
                                    " analysis of " + std::to_string(fine[0]) + "x" + std::to_string(fine[1]) + "x" +
                                    std::to_string(fine[2]));
    }
    if (band.data.size() != volume_of(band.dims))
      throw std::invalid_argument("synthesize_3d: band " + std::to_string(b) + " data size does not match its dims");
  }
  const std::size_t nx = to_size(fine[0]), ny = to_size(fine[1]);
  std::array<std::size_t, 2> cx{to_size(plan[0].count[0]), to_size(plan[0].count[1])};
  std::array<std::size_t, 2> cy{to_size(plan[1].count[0]), to_size(plan[1].count[1])};
  Array3<T> x(fine);
  const double work = static_cast<double>(volume_of(fine)) * static_cast<double>(w.synthesis_low.taps.size() * 6);

  // Each output z-slice is independent: z merges bands q and q|4 into slice-sized xy pairs q, y merges pairs cx
  // and cx|2 into x-filtered rows, and x merges those two into the output lines.
  for_chunks(to_size(fine[2]), task_count(to_size(fine[2]), work, 4), [&](std::size_t begin, std::size_t end) {
    std::vector<double> after_z[4], after_y[2];
    for (std::size_t q = 0; q < 4; ++q) after_z[q].resize(cx[q & 1] * cy[q >> 1]);
    for (std::size_t q = 0; q < 2; ++q) after_y[q].resize(cx[q] * ny);
    LineSynthesizer line(w, plan[0], fine[0]);
    std::vector<const double*> src;
    std::vector<const T*> band_src;
    std::vector<double> coef;
    for (std::size_t k = begin; k < end; ++k) {
      for (std::size_t q = 0; q < 4; ++q) {
        band_src.clear();
        coef.clear();
        for (const auto& t : plan[2].terms[k]) {
          band_src.push_back(c.band[q + 4 * to_size(t.channel)].data.data() + to_size(t.row) * after_z[q].size());
          coef.push_back(t.coef);
        }
        fir(after_z[q].data(), band_src.data(), coef.data(), coef.size(), after_z[q].size());
      }
      for (std::size_t q = 0; q < 2; ++q)
        for (std::size_t j = 0; j < ny; ++j) {
          src.clear();
          coef.clear();
          for (const auto& t : plan[1].terms[j]) {
            src.push_back(after_z[q + 2 * to_size(t.channel)].data() + to_size(t.row) * cx[q]);
            coef.push_back(t.coef);
          }
          fir(after_y[q].data() + j * cx[q], src.data(), coef.data(), coef.size(), cx[q]);
        }
      for (std::size_t j = 0; j < ny; ++j)
        line.run(after_y[0].data() + j * cx[0], after_y[1].data() + j * cx[1], x.data.data() + (k * ny + j) * nx);
    }
  });
  return x;
}

template Dwt3D<float> analyze_3d<float>(const Array3<float>&, const WaveletPair&, Border);
template Dwt3D<double> analyze_3d<double>(const Array3<double>&, const WaveletPair&, Border);
template Array3<float> analyze_lowpass_3d<float>(const Array3<float>&, const WaveletPair&, Border, std::array<int, 3>&);
template Array3<float> analyze_lowpass_3d<float>(const ConstView3<float>&, const WaveletPair&, Border, std::array<int, 3>&);
template Array3<double> analyze_lowpass_3d<double>(const ConstView3<double>&, const WaveletPair&, Border,
                                                   std::array<int, 3>&);
template Array3<double> analyze_lowpass_3d<double>(const Array3<double>&, const WaveletPair&, Border,
                                                   std::array<int, 3>&);
template Array3<float> synthesize_3d<float>(const Dwt3D<float>&, const WaveletPair&);
template Array3<double> synthesize_3d<double>(const Dwt3D<double>&, const WaveletPair&);

}  // namespace iso
