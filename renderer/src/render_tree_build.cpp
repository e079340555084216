// Building the render tree: prefilter → level 0 → wavelet levels (optionally compressed) → stored grids with
// their border extension → min/max bounds. Everything here runs once per dataset; nothing depends on the isovalue.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "iso/bspline.h"
#include "iso/render_tree.h"
#include "iso/thread_pool.h"
#include "render_tree_detail.h"

namespace iso {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// Whole-sample mirror index into [0, n): the contract's border rule, applied repeatedly for far indices.
int mirror_index(int i, int n) {
  if (n == 1) return 0;
  const int period = 2 * (n - 1);
  i %= period;
  if (i < 0) i += period;
  return i <= n - 1 ? i : period - i;
}

// A level before storage: coefficients indexed 0..dims−1, coefficient e centred at origin + e·h (level-0 index).
struct RawLevel {
  Array3<float> coef;
  std::array<double, 3> origin{0, 0, 0};
  double h = 1.0;
};

int automatic_levels(const std::array<int, 3>& dims) {
  // Stop when the smallest axis would drop below ~8 coefficients: coarser levels only cost traversal time.
  int smallest = std::min({dims[0], dims[1], dims[2]});
  int levels = 0;
  while (levels < 8 && (smallest >> (levels + 1)) >= 8) ++levels;
  return levels;
}

// Where a raw level sits in its render grid, which covers the domain [0, n−1] of every axis: stored element e
// is raw coefficient e + s_lo (per axis), extended beyond the raw range by whole-sample mirroring.
struct StoredGeometry {
  std::array<int, 3> dims{}, ncells{}, s_lo{};
  std::array<double, 3> cell_lo{};
};

StoredGeometry stored_geometry(const std::array<double, 3>& origin, double h, int degree, const std::array<int, 3>& domain_dims) {
  StoredGeometry g;
  for (int ax = 0; ax < 3; ++ax) {
    const double half_lo = 0.5 * (degree - 1), half_hi = 0.5 * (degree + 1);
    // Cell with lowest coefficient s spans origin + (s + (d−1)/2 .. s + (d+1)/2)·h.
    int lo = static_cast<int>(std::floor((0.0 - origin[ax]) / h - half_lo));
    int hi = static_cast<int>(std::ceil((domain_dims[ax] - 1 - origin[ax]) / h - half_hi));
    hi = std::max(hi, lo);
    g.s_lo[ax] = lo;
    g.ncells[ax] = hi - lo + 1;
    g.dims[ax] = g.ncells[ax] + degree;
    g.cell_lo[ax] = origin[ax] + (lo + half_lo) * h;
  }
  return g;
}

// A level's one buffer, sized for its coefficients, bounds and (degree ≥ 2, when asked for) cell ranges. Degree
// 1's coefficients are its Bernstein coefficients: the per-ray code's own cell test is as tight as a range.
Level empty_level(const StoredGeometry& g, int j, double h, int degree, bool cell_ranges) {
  Level out;
  out.level = j;
  out.h = h;
  out.cell_lo = g.cell_lo;
  out.allocate(g.dims, g.ncells, cell_ranges && degree >= 2, /*error_bounds=*/j >= 1);
  return out;
}

// Stores a raw level as its render grid (a copy with the mirrored border).
Level store_level(const RawLevel& raw, int j, int degree, bool cell_ranges, const std::array<int, 3>& domain_dims) {
  const StoredGeometry g = stored_geometry(raw.origin, raw.h, degree, domain_dims);
  Level out = empty_level(g, j, raw.h, degree, cell_ranges);
  const auto& src = raw.coef;
  std::vector<int> mx(static_cast<std::size_t>(out.dims[0]));
  for (int e = 0; e < out.dims[0]; ++e) mx[static_cast<std::size_t>(e)] = mirror_index(e + g.s_lo[0], src.dims[0]);
  parallel_for(0, static_cast<std::size_t>(out.dims[2]), 1, [&](std::size_t kz) {
    const int sz = mirror_index(static_cast<int>(kz) + g.s_lo[2], src.dims[2]);
    for (int ky = 0; ky < out.dims[1]; ++ky) {
      const int sy = mirror_index(ky + g.s_lo[1], src.dims[1]);
      const float* row = &src.data[src.index(0, sy, sz)];
      float* dst = &out.coef[static_cast<std::size_t>(out.dims[0]) * (ky + static_cast<std::size_t>(out.dims[1]) * kz)];
      for (int e = 0; e < out.dims[0]; ++e) dst[e] = row[mx[static_cast<std::size_t>(e)]];
    }
  });
  return out;
}

// Level 0 built inside its own render grid: the samples go to the grid's interior, the prefilter runs there in
// place and the border is mirrored from it, so the build never holds the level twice (raw and stored). Level 0
// is the largest buffer of the tree: at 512³ this saves 512 MiB of peak memory and a copy. Returns false (and
// leaves `out` alone) where the grid does not contain every sample, which level 0's geometry never gives.
bool level0_in_place(const Volume& volume, const BuildOptions& opt, Level& out, ConstView3<float>& interior) {
  const StoredGeometry g = stored_geometry({0.0, 0.0, 0.0}, 1.0, opt.degree, volume.dims);
  for (int ax = 0; ax < 3; ++ax)
    if (g.s_lo[ax] > 0 || g.s_lo[ax] + g.dims[ax] < volume.dims[ax]) return false;
  out = empty_level(g, 0, 1.0, opt.degree, opt.cell_ranges);
  const std::size_t sy = static_cast<std::size_t>(g.dims[0]), sz = sy * static_cast<std::size_t>(g.dims[1]);
  // Stored index of sample (i, j, k) is (i, j, k) − s_lo.
  float* base = out.coef.data() + static_cast<std::size_t>(-g.s_lo[0]) + sy * static_cast<std::size_t>(-g.s_lo[1]) +
                sz * static_cast<std::size_t>(-g.s_lo[2]);
  const int nx = volume.dims[0], ny = volume.dims[1], nz = volume.dims[2];
  parallel_for(0, static_cast<std::size_t>(nz), 1, [&](std::size_t k) {
    for (int j = 0; j < ny; ++j)
      std::copy_n(&volume.samples[volume.index(0, j, static_cast<int>(k))], nx, base + k * sz + static_cast<std::size_t>(j) * sy);
  });
  if (opt.mode == SplineMode::interpolate) prefilter_inplace(base, volume.dims, sy, sz, opt.degree);
  // The border, axis by axis: x in the sample rows, then whole y rows in the sample planes, then whole planes.
  // Each pass reads only elements that earlier passes completed, so stored(e) = raw(mirror(e + s_lo)) per axis.
  auto src = [&](int ax, int e) { return mirror_index(e + g.s_lo[ax], volume.dims[ax]) - g.s_lo[ax]; };
  float* c = out.coef.data();
  parallel_for(0, static_cast<std::size_t>(nz), 1, [&](std::size_t k) {
    const std::size_t kz = k - static_cast<std::size_t>(g.s_lo[2]);
    for (int j = -g.s_lo[1]; j < ny - g.s_lo[1]; ++j) {
      float* row = c + kz * sz + static_cast<std::size_t>(j) * sy;
      for (int e = 0; e < g.dims[0]; ++e)
        if (e < -g.s_lo[0] || e >= nx - g.s_lo[0]) row[e] = row[src(0, e)];
    }
    for (int j = 0; j < g.dims[1]; ++j)
      if (j < -g.s_lo[1] || j >= ny - g.s_lo[1])
        std::copy_n(c + kz * sz + static_cast<std::size_t>(src(1, j)) * sy, sy, c + kz * sz + static_cast<std::size_t>(j) * sy);
  });
  for (int k = 0; k < g.dims[2]; ++k)
    if (k < -g.s_lo[2] || k >= nz - g.s_lo[2])
      std::copy_n(c + static_cast<std::size_t>(src(2, k)) * sz, sz, c + static_cast<std::size_t>(k) * sz);
  interior = ConstView3<float>{base, volume.dims, sy, sz};
  return true;
}

// Level-0 field at the integer sample points against the samples. A sample sits at the same local coordinate
// of its cell on every axis (u = 0 for odd degrees, ½ for even ones), so the field there is one small filter per
// axis whose taps are the basis weights at that u (bspline_weights, the per-ray code's own basis), applied
// separably: d=1 [1], d=2 [1,6,1]/8, d=3 [1,4,1]/6.
FieldError sample_error(const Level& l0, int degree, const Volume& v, std::array<float, 2> range) {
  // Level 0 has h = 1 and the same cell_lo on every axis: sample i lies in cell i + first, at local u.
  const int first = static_cast<int>(std::floor(-l0.cell_lo[0]));
  float w[4] = {0, 0, 0, 0};
  bspline_weights<float>(degree, static_cast<float>(-l0.cell_lo[0] - first), w);
  int taps = degree + 1;
  while (taps > 1 && w[taps - 1] == 0.0f) --taps;  // odd degrees: the last weight vanishes at u = 0
  const int nx = v.dims[0], ny = v.dims[1], nz = v.dims[2];
  const int dx = l0.dims[0], dy = l0.dims[1];
  auto filter = [&](const float* src, std::size_t stride) {
    float f = 0;
    for (int t = 0; t < taps; ++t) f += w[t] * src[static_cast<std::size_t>(t) * stride];
    return f;
  };
  // Streamed over chunks of sample planes: per stored plane the x then y pass into a ring of `taps` planes, then
  // the z pass with the comparison. (Whole-volume x and xy buffers doubled the build's peak memory at 512³.)
  std::vector<double> sq(static_cast<std::size_t>(nz)), mx(static_cast<std::size_t>(nz));
  const std::size_t plane = static_cast<std::size_t>(nx) * ny;
  const int chunk = 8;
  parallel_for(0, static_cast<std::size_t>((nz + chunk - 1) / chunk), 1, [&](std::size_t task) {
    const int k0 = static_cast<int>(task) * chunk, k1 = std::min(nz, k0 + chunk);
    // Per-thread scratch, reused across tasks and builds (fresh pages cost more than the arithmetic).
    thread_local std::vector<float> ax, ring;
    ax.resize(static_cast<std::size_t>(nx) * dy);
    ring.resize(static_cast<std::size_t>(taps) * plane);
    auto slot = [&](int stored_z) { return ring.data() + plane * static_cast<std::size_t>(stored_z % taps); };
    for (int zs = k0 + first; zs < k1 + first + taps - 1; ++zs) {
      for (int j = 0; j < dy; ++j) {
        const float* src = &l0.coef[static_cast<std::size_t>(dx) * (j + static_cast<std::size_t>(dy) * zs) + first];
        float* dst = &ax[static_cast<std::size_t>(nx) * j];
        for (int i = 0; i < nx; ++i) dst[i] = filter(src + i, 1);
      }
      float* xy = slot(zs);
      for (int j = 0; j < ny; ++j) {
        const float* c = &ax[static_cast<std::size_t>(nx) * (j + first)];
        for (int i = 0; i < nx; ++i) xy[static_cast<std::size_t>(nx) * j + i] = filter(c + i, static_cast<std::size_t>(nx));
      }
      const int k = zs - first - (taps - 1);  // the sample plane whose last z tap this was
      if (k < k0) continue;
      const float* s = &v.samples[plane * static_cast<std::size_t>(k)];
      double s2 = 0, m = 0;
      for (std::size_t p = 0; p < plane; ++p) {
        double f = 0;
        for (int t = 0; t < taps; ++t) f += static_cast<double>(w[t]) * slot(k + first + t)[p];
        double e = f - s[p];
        s2 += e * e;
        m = std::max(m, std::fabs(e));
      }
      sq[static_cast<std::size_t>(k)] = s2;
      mx[static_cast<std::size_t>(k)] = m;
    }
  });
  FieldError fe;
  double total = 0;
  for (int k = 0; k < nz; ++k) {
    total += sq[static_cast<std::size_t>(k)];
    fe.max_abs = std::max(fe.max_abs, mx[static_cast<std::size_t>(k)]);
  }
  fe.rmse = std::sqrt(total / static_cast<double>(v.voxel_count()));
  const double peak = static_cast<double>(range[1]) - range[0];
  fe.psnr_db = fe.rmse > 0 && peak > 0 ? 20.0 * std::log10(peak / fe.rmse) : std::numeric_limits<double>::infinity();
  return fe;
}

}  // namespace

SplineMode parse_spline_mode(const std::string& s) {
  if (s == "interpolate" || s == "interpolating") return SplineMode::interpolate;
  if (s == "approximate" || s == "approximating") return SplineMode::approximate;
  throw std::invalid_argument("unknown spline mode '" + s + "' (use interpolate or approximate)");
}

std::string to_string(SplineMode m) { return m == SplineMode::interpolate ? "interpolate" : "approximate"; }

std::shared_ptr<const RenderTree> RenderTree::build(const Volume& volume, const BuildOptions& opt) {
  if (opt.degree < 1 || opt.degree > 3) throw std::invalid_argument("degree must be 1, 2 or 3, not " + std::to_string(opt.degree));
  if (!(opt.keep_fraction > 0.0 && opt.keep_fraction <= 1.0))
    throw std::invalid_argument("keep fraction must be in (0, 1], not " + std::to_string(opt.keep_fraction));
  if (!(opt.threshold >= 0.0) || !std::isfinite(opt.threshold))
    throw std::invalid_argument("threshold must be a finite value ≥ 0");
  if (opt.levels < -1 || opt.levels > 12) throw std::invalid_argument("--levels must be in 0..12, or -1 for automatic, not " + std::to_string(opt.levels));
  if (opt.coef_bits != 32 && opt.coef_bits != 16 && opt.coef_bits != 8)
    throw std::invalid_argument("--coef-bits must be 32, 16 or 8, not " + std::to_string(opt.coef_bits));
  for (int ax = 0; ax < 3; ++ax)
    if (volume.dims[ax] < 2) throw std::invalid_argument("every axis needs at least 2 samples");
  if (volume.samples.size() != volume.voxel_count()) throw std::invalid_argument("volume sample count does not match its dims");

  const auto t_start = Clock::now();
  auto tree = std::shared_ptr<RenderTree>(new RenderTree());
  tree->degree_ = opt.degree;
  tree->mode_ = opt.mode;
  tree->wavelet_ = opt.dual_order > 0 ? make_cdf_wavelet(opt.degree, opt.dual_order) : default_wavelet(opt.degree);
  tree->dims_ = volume.dims;
  tree->spacing_ = volume.spacing;
  tree->value_range_ = volume.value_range();
  tree->source_ = volume.source;
  BuildStats& st = tree->stats_;
  // The build's parallel loops (over planes) check the flag per index; so do the stages between them.
  const CancelScope cancel_scope(opt.cancel);
  auto report = [&](const char* stage, double f) {
    if (opt.cancel != nullptr && opt.cancel->load()) throw Cancelled();
    if (opt.progress) opt.progress(stage, f);
  };

  // Level 0: the spline coefficients. Without compression they are made in place in level 0's stored grid;
  // compression rebuilds level 0 from the coarsest level and the kept details, so it keeps a raw copy.
  const bool compress = opt.keep_fraction < 1.0 || opt.threshold > 0.0;
  auto t0 = Clock::now();
  report("prefilter", 0.0);
  std::vector<RawLevel> raw(1);
  Level level0;
  ConstView3<float> level0_samples;
  const bool in_place = !compress && level0_in_place(volume, opt, level0, level0_samples);
  if (!in_place) {
    raw[0].coef = Array3<float>(volume.dims);
    std::copy(volume.samples.begin(), volume.samples.end(), raw[0].coef.data.begin());
    if (opt.mode == SplineMode::interpolate) prefilter_inplace(raw[0].coef, opt.degree);
  }
  st.prefilter_ms = ms_since(t0);

  // Coarser levels from the wavelet transform's approximation bands.
  const int levels = opt.levels < 0 ? automatic_levels(volume.dims) : opt.levels;
  const WaveletPair& w = tree->wavelet_;
  t0 = Clock::now();
  std::vector<Dwt3D<float>> details;  // only with compression
  for (int j = 1; j <= levels; ++j) {
    report("wavelet", static_cast<double>(j - 1) / levels);
    const RawLevel& fine = raw.back();
    RawLevel coarse;
    std::array<int, 3> first{};
    if (compress) {
      details.push_back(analyze_3d(fine.coef, w, opt.border));
      first = details.back().first[0];
      coarse.coef = details.back().band[0];
    } else if (j == 1 && in_place) {
      coarse.coef = analyze_lowpass_3d(level0_samples, w, opt.border, first);
    } else {
      coarse.coef = analyze_lowpass_3d(fine.coef, w, opt.border, first);
    }
    coarse.h = fine.h * 2.0;
    for (int ax = 0; ax < 3; ++ax) coarse.origin[ax] = fine.origin[ax] + (2.0 * first[ax] + w.coarse_shift) * fine.h;
    raw.push_back(std::move(coarse));
  }
  st.dwt_ms = ms_since(t0);

  if (compress) {
    t0 = Clock::now();
    report("compress", 0.0);
    detail::threshold_details(details, opt.keep_fraction, opt.threshold, st);
    // Rebuild every level from the coarsest approximation and the kept details.
    for (int j = levels; j >= 1; --j) {
      auto& d = details[static_cast<std::size_t>(j - 1)];
      d.band[0] = raw[static_cast<std::size_t>(j)].coef;
      raw[static_cast<std::size_t>(j - 1)].coef = synthesize_3d(d, w);
    }
    st.compressed = true;
    st.compress_ms = ms_since(t0);
  }

  // Stored grids and bounds.
  t0 = Clock::now();
  for (int j = 0; j <= levels; ++j) {
    report("bounds", static_cast<double>(j) / (levels + 1));
    Level l = j == 0 && in_place ? std::move(level0)
                                 : store_level(raw[static_cast<std::size_t>(j)], j, opt.degree, opt.cell_ranges, volume.dims);
    raw[static_cast<std::size_t>(j)].coef = Array3<float>();  // release as we go
    // Rounded before any bound is computed: the bounds are those of the stored field.
    if (opt.coef_bits != 32) detail::quantize_in_place(l, opt.coef_bits);
    detail::build_bounds(l, opt.degree);
    tree->levels_.push_back(std::move(l));
  }
  st.bounds_ms = ms_since(t0);
  t0 = Clock::now();
  report("error bounds", 0.0);
  detail::build_error_bounds(tree->levels_, opt.degree);
  st.lod_error_ms = ms_since(t0);
  st.total_ms = ms_since(t_start);
  // The error report is not part of the build: it only reads what was built.
  t0 = Clock::now();
  st.error = sample_error(tree->levels_[0], opt.degree, volume, tree->value_range_);
  st.error_ms = ms_since(t0);
  if (opt.coef_bits != 32) {
    st.quantize_step = tree->levels_[0].q_step;
    t0 = Clock::now();
    report("compact bounds", 0.0);
    for (Level& l : tree->levels_) detail::pack_compact(l, opt.degree);
    st.pack_ms = ms_since(t0);
    st.total_ms += st.pack_ms;
  }
  report("done", 1.0);
  return tree;
}

}  // namespace iso
