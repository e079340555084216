// `isowave bench`'s sweep: speed against error. A sweep over datasets × degree × coefficient width × level ×
// culling × precision × root finder, each configuration timed over N frames and compared pixel by pixel with the
// one float64 reference of its scene (level 0, float32 coefficients, Bernstein, culling on). The writers for
// bench.json, bench.md and speed_vs_error.svg live in bench_report.cpp, the flags in cmd_bench.cpp.
#include "isowave/bench_sweep.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <tuple>

#include "iso/cpu_renderer.h"
#include "iso/depth_compare.h"
#include "iso/volume_stats.h"
#include "isowave/cli_common.h"
#include "isowave/render_setup.h"

namespace iso::cli {
namespace {

// The seed paper's foot, relative to the repository root (where the lead runs the benchmarks from).
constexpr const char* kFoot = "../shared/data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz";
constexpr double kFootIso = 80;
constexpr double kFovy = 40;

// The reference every configuration is compared with (and what the reports say it is).
constexpr int kReferenceLevel = 0;
constexpr int kReferenceCoefBits = 32;

// ------------------------------------------------------------------------------------------ parsing the lists

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

int parse_int(const std::string& text, const std::string& flag, int lo, int hi) {
  try {
    std::size_t used = 0;
    const int v = std::stoi(text, &used);
    if (used == text.size() && v >= lo && v <= hi) return v;
  } catch (const std::exception&) {
  }
  throw CLI::ValidationError(flag, "expected an integer in " + std::to_string(lo) + ".." + std::to_string(hi) + ", got '" + text + "'");
}

/// Looks `text` up among `names`; the error lists what is accepted, since a typo in a long sweep costs hours.
template <class T>
T parse_name(const std::string& text, const std::string& flag, const std::vector<std::pair<std::string, T>>& names) {
  std::vector<std::string> accepted;
  for (const auto& [name, value] : names) {
    if (name == text) return value;
    accepted.push_back(name);
  }
  throw CLI::ValidationError(flag, "unknown value '" + text + "' (accepted: " + joined(accepted) + ")");
}

template <class T, class F>
std::vector<T> parse_list(const std::vector<std::string>& items, F&& parse_one) {
  std::vector<T> out;
  for (const auto& s : items) {
    T v = parse_one(s);
    if (std::find(out.begin(), out.end(), v) == out.end()) out.push_back(v);
  }
  return out;
}

const std::vector<std::pair<std::string, RootMethod>> kRootNames{
    {"bernstein", RootMethod::bernstein}, {"sturm", RootMethod::sturm}, {"march", RootMethod::march}};
const std::vector<std::pair<std::string, Precision>> kPrecisionNames{{"float", Precision::f32}, {"double", Precision::f64}};
const std::vector<std::pair<std::string, bool>> kCullingNames{{"on", true}, {"off", false}};
const std::vector<std::pair<std::string, int>> kCoefBitsNames{{"32", 32}, {"16", 16}, {"8", 8}};

std::vector<BenchGroup> preset_groups(const std::string& name) {
  BenchGroup table1;
  table1.datasets = {{kFoot, 4}, {kFoot, 2}};  // the paper's 64³ and 128³ foot
  table1.cullings = {true, false};
  table1.iso = kFootIso;
  BenchGroup quick;
  quick.datasets = {{kFoot, 2}};
  quick.roots = {RootMethod::bernstein, RootMethod::sturm, RootMethod::march};
  quick.frames = 3;
  quick.iso = kFootIso;
  if (name == "table1") return {table1};
  if (name == "quick") return {quick};
  BenchGroup full_res = table1;  // the 256³ foot at the degree and finder the paper recommends
  full_res.datasets = {{kFoot, 1}};
  full_res.degrees = {3};
  full_res.cullings = {true};
  // Multiresolution against error, at the 512x384: the fixed levels, and the error-bounded auto level at
  // its default budget and without a bound, each at every coefficient width.
  BenchGroup lod = full_res;
  lod.levels = {0, 1, 2, kAutoLevel};
  lod.lod_pixels = {kDefaultLodPixels, HUGE_VAL};
  lod.lod_biases = {1.0, 16.0};  // at bias 1 every tile of this image starts at level 0; at 16 they start coarse
  lod.coef_bits = {32, 16, 8};
  lod.size = {512, 384};
  return {table1, quick, full_res, lod};
}

/// "fastest" or a budget in (0, kMaxLodPixels] pixels.
double parse_lod_pixels(const std::string& s) {
  if (s == "fastest") return HUGE_VAL;
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size() && v > 0 && v <= kMaxLodPixels) return v;
  } catch (const std::exception&) {
  }
  throw CLI::ValidationError("--lod-pixels", "expected an error budget in (0, 64] pixels or 'fastest', got '" + s + "'");
}

}  // namespace

const std::vector<std::string>& bench_presets() {
  static const std::vector<std::string> presets{"table1", "quick", "full"};
  return presets;
}

std::vector<BenchGroup> plan_groups(const BenchArgs& a) {
  const std::string preset = a.preset.empty() ? "quick" : a.preset;
  const auto& presets = bench_presets();
  if (std::find(presets.begin(), presets.end(), preset) == presets.end())
    throw CLI::ValidationError("--preset", "unknown preset '" + preset + "' (accepted: " + joined(presets) + ")");
  std::vector<BenchGroup> groups = preset_groups(preset);

  const auto factors = parse_list<int>(a.downsamples, [](const std::string& s) { return parse_int(s, "--downsample", 1, 16); });
  const auto degrees = parse_list<int>(a.degrees, [](const std::string& s) { return parse_int(s, "--degrees", 1, 3); });
  const auto coef_bits = parse_list<int>(a.coef_bits, [](const std::string& s) {
    try {
      return parse_name(s, "--coef-bits", kCoefBitsNames);
    } catch (const CLI::ValidationError&) {
      throw CLI::ValidationError("--coef-bits", "expected coefficient widths 32 (float), 16 or 8 (fixed point), got '" + s + "'");
    }
  });
  const auto roots = parse_list<RootMethod>(a.roots, [](const std::string& s) { return parse_name(s, "--roots", kRootNames); });
  const auto precisions =
      parse_list<Precision>(a.precisions, [](const std::string& s) { return parse_name(s, "--precision", kPrecisionNames); });
  const auto cullings = parse_list<bool>(a.cullings, [](const std::string& s) { return parse_name(s, "--culling", kCullingNames); });
  const auto levels = parse_list<int>(a.levels, [](const std::string& s) {
    if (s == "auto") return kAutoLevel;
    try {
      return parse_int(s, "--levels", 0, 30);
    } catch (const CLI::ValidationError&) {
      throw CLI::ValidationError("--levels", "expected a level number 0..30 or 'auto', got '" + s + "'");
    }
  });
  const auto lod_pixels = parse_list<double>(a.lod_pixels, parse_lod_pixels);
  const auto lod_biases = parse_list<double>(a.lod_biases, [](const std::string& s) {
    try {
      std::size_t used = 0;
      const double v = std::stod(s, &used);
      if (used == s.size() && v > 0 && v <= 1024) return v;
    } catch (const std::exception&) {
    }
    throw CLI::ValidationError("--lod-bias", "expected a positive bias up to 1024, got '" + s + "'");
  });
  const auto steps = parse_list<double>(a.steps, [](const std::string& s) {
    try {
      std::size_t used = 0;
      const double v = std::stod(s, &used);
      if (used == s.size() && v >= 1e-4 && v <= 16) return v;
    } catch (const std::exception&) {
    }
    throw CLI::ValidationError("--steps", "expected a march step in voxels in [0.0001, 16], got '" + s + "'");
  });
  std::optional<std::array<int, 2>> size;
  if (!a.size.empty()) size = parse_size(a.size);

  for (auto& g : groups) {
    if (!a.datasets.empty() || !factors.empty()) {
      // --dataset × --downsample: --downsample alone re-samples the preset's datasets, --dataset alone loads the
      // given ones at full resolution.
      std::vector<std::string> paths = a.datasets;
      if (paths.empty())
        for (const auto& d : g.datasets)
          if (std::find(paths.begin(), paths.end(), d.path) == paths.end()) paths.push_back(d.path);
      std::vector<int> fs = factors;
      if (fs.empty()) fs = {1};
      g.datasets.clear();
      for (const auto& p : paths)
        for (int f : fs) g.datasets.push_back({p, f});
    }
    if (!degrees.empty()) g.degrees = degrees;
    if (!coef_bits.empty()) g.coef_bits = coef_bits;
    if (!roots.empty()) g.roots = roots;
    if (!precisions.empty()) g.precisions = precisions;
    if (!cullings.empty()) g.cullings = cullings;
    if (!levels.empty()) g.levels = levels;
    if (!lod_pixels.empty()) g.lod_pixels = lod_pixels;
    if (!lod_biases.empty()) g.lod_biases = lod_biases;
    if (!steps.empty()) g.steps = steps;
    if (size) g.size = *size;
    if (a.frames) g.frames = *a.frames;
    // The preset's isovalue belongs to the foot; datasets of the user's own get --iso or Otsu's threshold.
    if (a.iso) g.iso = a.iso;
    else if (!a.datasets.empty()) g.iso.reset();
  }
  return groups;
}

std::vector<BenchConfig> expand(const std::vector<BenchGroup>& groups) {
  std::vector<BenchConfig> out;
  const auto add = [&](BenchConfig c) {
    if (std::none_of(out.begin(), out.end(), [&](const BenchConfig& o) { return o.key() == c.key(); })) out.push_back(c);
  };
  for (const auto& g : groups)
    for (const auto& ds : g.datasets)
      for (int degree : g.degrees)
        for (int coef_bits : g.coef_bits)
          for (int level : g.levels) {
            // The auto level's budgets and biases; a fixed level has neither (0, so that it deduplicates).
            const bool is_auto = level == kAutoLevel;
            for (double budget : is_auto ? g.lod_pixels : std::vector<double>{0.0})
              for (double bias : is_auto ? g.lod_biases : std::vector<double>{0.0})
                for (bool culling : g.cullings)
                  for (Precision precision : g.precisions)
                    for (RootMethod roots : g.roots)
                      for (double step : roots == RootMethod::march ? g.steps : std::vector<double>{0.0}) {
                        BenchConfig c{ds,   degree,  coef_bits, roots,     step,      precision, level,
                                      budget, bias,  culling,   g.size[0], g.size[1], g.frames,  g.iso};
                        // Culling off is the slow "no optimisation" baseline: fewer frames keep the sweep bearable.
                        if (!culling) c.frames = std::max(1, g.frames / 2);
                        add(c);
                      }
          }
  return out;
}

namespace {

std::string short_name(const std::string& path) {
  if (path.rfind("synth:", 0) == 0) return path;
  std::string base = std::filesystem::path(path).filename().string();
  const auto cut = base.find('_');
  return cut == std::string::npos || cut == 0 ? base : base.substr(0, cut);
}

// ------------------------------------------------------------------------------------------------- measuring

/// The float64 reference frame of one (tree, camera, isovalue), with each pixel's voxels per world unit.
struct Reference {
  FrameBuffer<float> depth;
  std::vector<double> voxels_per_unit;  // |dir ⊘ spacing|: turns a depth difference along the ray into voxels
  double ms = 0;
};

/// The float32 depth buffer's own resolution: median (nearest rank) over the pixels where both hit of
/// ulp(s_ref)·|dir ⊘ spacing|. Errors within a few of these are rounding of the stored depth, not the finder.
double depth_resolution(const Reference& ref, std::span<const float> depth) {
  std::vector<double> ulps;
  for (std::size_t i = 0; i < depth.size(); ++i) {
    const float s_ref = ref.depth[i];
    if (!std::isfinite(s_ref) || !std::isfinite(depth[i])) continue;
    ulps.push_back((static_cast<double>(std::nextafter(s_ref, INFINITY)) - static_cast<double>(s_ref)) * ref.voxels_per_unit[i]);
  }
  std::sort(ulps.begin(), ulps.end());
  return nearest_rank(ulps, 0.5);
}

/// Errors against the float64 reference by the one comparison the golden tests use too (iso/depth_compare.h:
/// nearest-rank median and p99, in voxels); the bench has no marginal mask and no thin-sheet check.
DepthError compare_depth(const Reference& ref, std::span<const float> depth) {
  const std::vector<double> reference(ref.depth.begin(), ref.depth.end());
  DepthCompareInput in;
  in.depth = depth;
  in.reference = reference;
  in.voxels_per_unit = ref.voxels_per_unit;
  const DepthComparison c = compare_depth_maps(in);
  DepthError e;
  e.compared = c.compared;
  e.holes = c.holes;
  e.false_hits = c.false_hits;
  e.reference_hits = c.reference_hits;
  e.over_tolerance = c.over(kBadPixelVoxels);
  const std::size_t surface = e.reference_hits + e.false_hits;
  e.bad_fraction = surface ? static_cast<double>(e.over_tolerance + e.holes + e.false_hits) / static_cast<double>(surface) : 0.0;
  e.median = c.median;  // NaN when nothing was compared
  e.p99 = c.p99;
  e.max = c.max;
  e.resolution = depth_resolution(ref, depth);
  return e;
}

std::string level_name(const BenchConfig& c) {
  if (c.level != kAutoLevel) return std::to_string(c.level);
  char buf[64];
  if (std::isfinite(c.lod_pixels)) std::snprintf(buf, sizeof buf, "auto %gpx bias %g", c.lod_pixels, c.lod_bias);
  else std::snprintf(buf, sizeof buf, "auto fastest bias %g", c.lod_bias);
  return buf;
}

std::string describe(const BenchConfig& c, const std::array<int, 3>& dims) {
  std::string s = short_name(c.dataset.path) + " " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                  std::to_string(dims[2]) + " d" + std::to_string(c.degree) + " c" + std::to_string(c.coef_bits) + " " +
                  to_string(c.roots);
  if (c.roots == RootMethod::march) {
    char buf[32];
    std::snprintf(buf, sizeof buf, " s%g", c.step);
    s += buf;
  }
  s += " " + to_string(c.precision) + " L" + level_name(c) + " cull " + (c.culling ? "on" : "off") + " " +
       std::to_string(c.width) + "x" + std::to_string(c.height);
  return s;
}

// The report's header: the machine, and the preset marked when the command line changed any of its axes.
BenchReport start_report(const BenchArgs& a) {
  BenchReport report;
  report.machine = probe_machine();
  report.preset = a.preset.empty() ? "quick" : a.preset;
  if (!a.datasets.empty() || !a.downsamples.empty() || !a.degrees.empty() || !a.coef_bits.empty() || !a.roots.empty() ||
      !a.precisions.empty() || !a.levels.empty() || !a.lod_pixels.empty() || !a.lod_biases.empty() || !a.cullings.empty() ||
      !a.steps.empty() ||
      a.iso || !a.size.empty() || a.frames)
    report.preset += " (with overrides)";
  return report;
}

template <class T, class F>
std::vector<T> in_order(const std::vector<BenchConfig>& configs, F&& value) {
  std::vector<T> out;
  for (const auto& c : configs) {
    const std::optional<T> v = value(c);
    if (v && std::find(out.begin(), out.end(), *v) == out.end()) out.push_back(*v);
  }
  return out;
}

struct LoadedDataset {
  Volume volume;
  double load_ms = 0;  // loading and downsampling
};

LoadedDataset load_dataset(const BenchDataset& ds, Progress& progress, bool verbose) {
  VolumeArgs va;
  va.path = ds.path;
  va.downsample = ds.downsample;
  const auto t0 = std::chrono::steady_clock::now();
  LoadedDataset d;
  d.volume = load_volume(va.path, va.load_options(), [&](double f) { progress.update("loading", f); });
  if (ds.downsample > 1) d.volume = downsample_average(d.volume, ds.downsample);
  d.load_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  progress.finish();
  if (verbose)
    std::fprintf(stderr, "  %s: %dx%dx%d after downsample %d, loaded in %.0f ms\n", ds.path.c_str(), d.volume.dims[0],
                 d.volume.dims[1], d.volume.dims[2], ds.downsample, d.load_ms);
  return d;
}

// Built with automatic levels, so that fixed levels and "auto" both work.
std::shared_ptr<const RenderTree> build_bench_tree(const Volume& volume, const BenchDataset& ds, int degree, int coef_bits,
                                                   Progress& progress, bool verbose) {
  BuildArgs ba;
  ba.degree = degree;
  ba.levels = -1;
  ba.coef_bits = coef_bits;
  BuildOptions opts = ba.build_options();
  opts.progress = [&](const std::string& stage, double f) { progress.update(stage, f); };
  std::shared_ptr<const RenderTree> tree = RenderTree::build(volume, opts);
  progress.finish();
  const auto dims = tree->dims();
  if (verbose)
    std::fprintf(stderr, "  %s %dx%dx%d degree %d, %d-bit coefficients: tree built in %.0f ms, %d levels, %.1f MiB\n",
                 short_name(ds.path).c_str(), dims[0], dims[1], dims[2], degree, coef_bits, tree->stats().total_ms,
                 tree->level_count(), static_cast<double>(tree->resident_bytes()) / (1024.0 * 1024.0));
  return tree;
}

/// A (dataset, degree)'s references by (width, height, isovalue): every configuration of that scene shares one,
/// whatever its level, coefficient width, finder or precision.
using ReferenceKey = std::tuple<int, int, double>;
using ReferenceCache = std::map<ReferenceKey, Reference>;

/// The scene's request: the default camera of the tree (dims and spacing only, the same for every coefficient
/// width) and the isovalue.
FrameRequest scene_request(const RenderTree& tree, int width, int height, double iso) {
  FrameRequest req;
  req.camera = default_camera(tree, width, height, kFovy);
  IsoSurface surface;
  surface.value = iso;
  req.isos = {surface};
  req.want_depth = true;
  return req;
}

// The reference: the scene solved exactly in float64 with culling on, at level 0 of the float32 tree.
Reference render_reference(CpuRenderer& renderer, const RenderTree& tree, const ReferenceKey& key) {
  FrameRequest rq = scene_request(tree, std::get<0>(key), std::get<1>(key), std::get<2>(key));
  rq.level = kReferenceLevel;
  rq.roots = RootMethod::bernstein;
  rq.precision = Precision::f64;
  rq.culling = true;
  Frame rf;
  Reference ref;
  ref.ms = renderer.render(rq, rf).render_ms;
  ref.depth = std::move(rf.depth);
  ref.voxels_per_unit = voxels_per_unit(rq.camera, tree.spacing());
  return ref;
}

// One configuration: a warm-up, then c.frames timed frames, compared with the reference.
BenchResult measure(const BenchConfig& c, const LoadedDataset& data, const RenderTree& tree, CpuRenderer& renderer,
                    FrameRequest req, const Reference& reference) {
  req.level = c.level;
  if (c.level == kAutoLevel) {
    req.lod_pixels = c.lod_pixels;
    req.lod_bias = c.lod_bias;
  }
  req.roots = c.roots;
  if (c.roots == RootMethod::march) req.march_step_voxels = c.step;
  req.precision = c.precision;
  req.culling = c.culling;
  Frame frame;
  FrameStats stats = renderer.render(req, frame);  // the warm-up: caches, page faults, thread start
  BenchResult r;
  for (int i = 0; i < c.frames; ++i) {
    stats = renderer.render(req, frame);
    r.frame_ms.push_back(stats.render_ms);
  }
  r.dataset = c.dataset.path;
  r.dataset_name = short_name(c.dataset.path);
  r.downsample = c.dataset.downsample;
  r.dims = tree.dims();
  r.spacing = tree.spacing();
  r.load_ms = data.load_ms;
  r.build_ms = tree.stats().total_ms;
  r.resident_bytes = tree.resident_bytes();
  r.tree_levels = tree.level_count();
  r.degree = c.degree;
  r.coef_bits = c.coef_bits;
  r.roots = to_string(c.roots);
  r.step = c.step;
  r.precision = to_string(c.precision);
  r.level = c.level == kAutoLevel ? "auto" : std::to_string(c.level);
  r.lod_pixels = c.level == kAutoLevel ? c.lod_pixels : 0.0;
  r.lod_bias = c.level == kAutoLevel ? c.lod_bias : 0.0;
  r.culling = c.culling;
  r.width = c.width;
  r.height = c.height;
  r.iso = req.isos.front().value;
  r.is_reference = c.roots == RootMethod::bernstein && c.precision == Precision::f64 && c.culling &&
                   c.level == kReferenceLevel && c.coef_bits == kReferenceCoefBits;
  r.time = summarize(r.frame_ms);
  r.rays = stats.rays;
  r.mrays_per_s = r.time.median > 0 ? static_cast<double>(stats.rays) / (r.time.median * 1e3) : 0.0;
  r.hit_pixels = stats.hit_pixels;
  r.nodes = stats.nodes;
  r.cells = stats.cells;
  r.polys = stats.polys;
  r.roots_found = stats.roots;
  r.level_min = stats.level_min;
  r.level_max = stats.level_max;
  for (int lv = 0; lv < tree.level_count() && lv < LodErrorStats::kLevels; ++lv)
    r.hit_pixels_by_level.push_back(stats.lod.level_pixels[static_cast<std::size_t>(lv)]);
  r.lod_max_px = stats.lod.max_px;
  r.error = compare_depth(reference, frame.depth);
  r.reference_ms = reference.ms;
  return r;
}

}  // namespace

void run_sweep(const std::vector<BenchConfig>& configs, BenchReport& report,
               const std::function<void(const BenchReport&)>& after_each, bool verbose) {
  // Datasets in order of first use; per dataset one load, per (degree, coefficient width) one tree, released
  // before the next so that only one tree is resident at a time. The float32 tree comes first: it renders the
  // references of every configuration of its degree, whichever widths they use.
  std::size_t done = 0;
  for (const BenchDataset& ds : in_order<BenchDataset>(configs, [](const BenchConfig& c) { return std::optional(c.dataset); })) {
    Progress progress(verbose);
    const LoadedDataset data = load_dataset(ds, progress, verbose);
    std::optional<double> otsu;
    const auto iso_of = [&](const BenchConfig& c) {
      if (c.iso) return *c.iso;
      if (!otsu) {
        otsu = suggest_isovalue(data.volume);
        if (verbose) std::fprintf(stderr, "  no --iso given: using Otsu's threshold %g for %s\n", *otsu, ds.path.c_str());
      }
      return *otsu;
    };
    const auto degrees = in_order<int>(configs, [&](const BenchConfig& c) {
      return c.dataset == ds ? std::optional(c.degree) : std::nullopt;
    });
    for (int degree : degrees) {
      const auto of_scene = [&](const BenchConfig& c) { return c.dataset == ds && c.degree == degree; };
      std::vector<int> widths = in_order<int>(configs, [&](const BenchConfig& c) {
        return of_scene(c) ? std::optional(c.coef_bits) : std::nullopt;
      });
      widths.erase(std::remove(widths.begin(), widths.end(), kReferenceCoefBits), widths.end());
      widths.insert(widths.begin(), kReferenceCoefBits);  // built even when no configuration uses it

      ReferenceCache references;
      std::map<ReferenceKey, std::string> refused;  // references the renderer refused (validate_request)
      for (int coef_bits : widths) {
        std::shared_ptr<const RenderTree> tree = build_bench_tree(data.volume, ds, degree, coef_bits, progress, verbose);
        CpuRenderer renderer(tree);
        if (coef_bits == kReferenceCoefBits)
          for (const auto& c : configs) {
            if (!of_scene(c)) continue;
            const ReferenceKey key{c.width, c.height, iso_of(c)};
            if (references.count(key) || refused.count(key)) continue;
            try {
              references.emplace(key, render_reference(renderer, *tree, key));
            } catch (const std::invalid_argument& e) {
              refused.emplace(key, std::string("the reference frame: ") + e.what());
            }
          }
        for (const auto& c : configs) {
          if (!of_scene(c) || c.coef_bits != coef_bits) continue;
          ++done;
          const std::string what = describe(c, tree->dims());
          if (c.level != kAutoLevel && c.level >= tree->level_count()) {
            report.skipped.push_back(what + ": level " + std::to_string(c.level) + " does not exist (the tree has " +
                                     std::to_string(tree->level_count()) + ")");
            if (verbose) std::fprintf(stderr, "[%zu/%zu] %s: skipped, no such level\n", done, configs.size(), what.c_str());
            continue;
          }
          const double iso = iso_of(c);
          try {
            const ReferenceKey key{c.width, c.height, iso};
            if (refused.count(key)) throw std::invalid_argument(refused.at(key));
            const Reference& reference = references.at(key);
            BenchResult r = measure(c, data, *tree, renderer, scene_request(*tree, c.width, c.height, iso), reference);
            if (verbose)
              std::fprintf(stderr,
                           "[%zu/%zu] %s: %.2f ms (%.2f..%.2f, %zu frames), %.2f Mrays/s, err median %.3g p99 %.3g max "
                           "%.3g voxels, holes %zu, false hits %zu\n",
                           done, configs.size(), what.c_str(), r.time.median, r.time.min, r.time.max, r.frame_ms.size(),
                           r.mrays_per_s, r.error.median, r.error.p99, r.error.max, r.error.holes, r.error.false_hits);
            report.results.push_back(std::move(r));
          } catch (const std::invalid_argument& e) {
            // A request the renderer rejects (validate_request) costs that configuration, not the whole sweep.
            report.skipped.push_back(what + ": " + e.what());
            if (verbose) std::fprintf(stderr, "[%zu/%zu] %s: skipped, %s\n", done, configs.size(), what.c_str(), e.what());
          }
          if (after_each) after_each(report);
        }
      }
    }
  }
}

void run_bench(const BenchArgs& a) {
  const auto t_start = std::chrono::steady_clock::now();
  const std::vector<BenchConfig> configs = expand(plan_groups(a));

  // Fail before hours of work, not in the middle: a missing file raises the loader's own message here.
  for (const auto& c : configs)
    if (c.dataset.path.rfind("synth:", 0) != 0 && !std::filesystem::exists(c.dataset.path)) (void)load_volume(c.dataset.path);

  std::filesystem::create_directories(a.out);
  const std::string out = (std::filesystem::path(a.out) / "").string();
  BenchReport report = start_report(a);
  const auto write_reports = [&](const BenchReport& rep) {
    report.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    write_bench_json(rep, out + "bench.json");
    write_bench_markdown(rep, out + "bench.md");
    write_speed_vs_error_svg(rep, out + "speed_vs_error.svg");
  };
  std::fprintf(stderr, "isowave bench: %zu configurations on %s (%u threads) -> %s\n", configs.size(),
               report.machine.cpu_model.c_str(), report.machine.threads, a.out.c_str());
  // Rewritten after every configuration so an interrupted sweep still leaves usable results.
  run_sweep(configs, report, write_reports);
  report.complete = true;
  write_reports(report);
  std::fprintf(stderr, "isowave bench: %zu configurations in %.0f s (%zu skipped) -> %sbench.{json,md}, %sspeed_vs_error.svg\n",
               report.results.size(), report.elapsed_s, report.skipped.size(), out.c_str(), out.c_str());
}

}  // namespace iso::cli
