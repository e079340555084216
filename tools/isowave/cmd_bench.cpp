// `isowave bench`: speed against error. A sweep over datasets × degree × root finder × precision × level × culling,
// each configuration timed over N frames and compared pixel by pixel with a float64 Bernstein reference frame.
// The writers for bench.json, bench.md and speed_vs_error.svg live in bench_report.cpp.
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

#include "iso/depth_compare.h"
#include "iso/volume_stats.h"
#include "isowave/bench_report.h"
#include "isowave/cli_common.h"
#include "isowave/commands.h"
#include "isowave/render_setup.h"

namespace iso::cli {
namespace {

// The seed paper's foot, relative to the repository root (where the lead runs the benchmarks from).
constexpr const char* kFoot = "../shared/data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz";
constexpr double kFootIso = 80;
constexpr double kFovy = 40;

struct DatasetSpec {
  std::string path;
  int downsample = 1;
  auto key() const { return std::tie(path, downsample); }
  bool operator==(const DatasetSpec& o) const { return key() == o.key(); }
};

/// One cross product of the sweep; a preset is a list of these, and the command-line lists replace its axes.
struct Group {
  std::vector<DatasetSpec> datasets;
  std::vector<int> degrees{1, 2, 3};
  std::vector<RootMethod> roots{RootMethod::bernstein};
  std::vector<double> steps{0.5, 0.25, 0.1};
  std::vector<Precision> precisions{Precision::f32};
  std::vector<int> levels{0};
  std::vector<bool> cullings{true};
  std::array<int, 2> size{800, 600};
  int frames = 5;
  std::optional<double> iso;
};

struct Config {
  DatasetSpec dataset;
  int degree = 3;
  RootMethod roots = RootMethod::bernstein;
  double step = 0;  // march only; 0 for the other finders so that they deduplicate across --steps
  Precision precision = Precision::f32;
  int level = 0;
  bool culling = true;
  int width = 800, height = 600;
  int frames = 5;
  std::optional<double> iso;
  auto key() const { return std::tie(dataset.path, dataset.downsample, degree, roots, step, precision, level, culling, width, height); }
};

struct BenchArgs {
  std::string preset;
  std::vector<std::string> datasets, downsamples, degrees, roots, precisions, levels, cullings, steps;
  std::optional<double> iso;
  std::string size;
  std::optional<int> frames;
  std::string out = "out/bench";  // not bench/results: a run must not overwrite the committed figures unasked
};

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
const std::vector<std::string> kPresets{"table1", "quick", "full"};

std::vector<Group> preset_groups(const std::string& name) {
  Group table1;
  table1.datasets = {{kFoot, 4}, {kFoot, 2}};  // the paper's 64³ and 128³ foot
  table1.cullings = {true, false};
  table1.iso = kFootIso;
  Group quick;
  quick.datasets = {{kFoot, 2}};
  quick.roots = {RootMethod::bernstein, RootMethod::sturm, RootMethod::march};
  quick.frames = 3;
  quick.iso = kFootIso;
  if (name == "table1") return {table1};
  if (name == "quick") return {quick};
  Group full_res = table1;  // the 256³ foot at the degree and finder the paper recommends
  full_res.datasets = {{kFoot, 1}};
  full_res.degrees = {3};
  full_res.cullings = {true};
  Group auto_lod = full_res;  // automatic level of detail, at a smaller image where coarse levels are chosen
  auto_lod.levels = {kAutoLevel};
  auto_lod.size = {512, 384};
  return {table1, quick, full_res, auto_lod};
}

/// The preset's groups with every axis the command line names replaced.
std::vector<Group> plan_groups(const BenchArgs& a) {
  const std::string preset = a.preset.empty() ? "quick" : a.preset;
  if (std::find(kPresets.begin(), kPresets.end(), preset) == kPresets.end())
    throw CLI::ValidationError("--preset", "unknown preset '" + preset + "' (accepted: " + joined(kPresets) + ")");
  std::vector<Group> groups = preset_groups(preset);

  const auto factors = parse_list<int>(a.downsamples, [](const std::string& s) { return parse_int(s, "--downsample", 1, 16); });
  const auto degrees = parse_list<int>(a.degrees, [](const std::string& s) { return parse_int(s, "--degrees", 1, 3); });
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
    if (!roots.empty()) g.roots = roots;
    if (!precisions.empty()) g.precisions = precisions;
    if (!cullings.empty()) g.cullings = cullings;
    if (!levels.empty()) g.levels = levels;
    if (!steps.empty()) g.steps = steps;
    if (size) g.size = *size;
    if (a.frames) g.frames = *a.frames;
    // The preset's isovalue belongs to the foot; datasets of the user's own get --iso or Otsu's threshold.
    if (a.iso) g.iso = a.iso;
    else if (!a.datasets.empty()) g.iso.reset();
  }
  return groups;
}

/// Expands the groups, drops duplicates (full = table1 ∪ quick overlaps), keeps the first occurrence's order.
std::vector<Config> expand(const std::vector<Group>& groups) {
  std::vector<Config> out;
  for (const auto& g : groups)
    for (const auto& ds : g.datasets)
      for (int degree : g.degrees)
        for (int level : g.levels)
          for (bool culling : g.cullings)
            for (Precision precision : g.precisions)
              for (RootMethod roots : g.roots) {
                const std::vector<double> steps = roots == RootMethod::march ? g.steps : std::vector<double>{0.0};
                for (double step : steps) {
                  Config c{ds, degree, roots, step, precision, level, culling, g.size[0], g.size[1], g.frames, g.iso};
                  // Culling off is the slow "no optimisation" baseline: fewer frames keep the sweep bearable.
                  if (!culling) c.frames = std::max(1, g.frames / 2);
                  if (std::none_of(out.begin(), out.end(), [&](const Config& o) { return o.key() == c.key(); }))
                    out.push_back(c);
                }
              }
  return out;
}

std::string short_name(const std::string& path) {
  if (path.rfind("synth:", 0) == 0) return path;
  std::string base = std::filesystem::path(path).filename().string();
  const auto cut = base.find('_');
  return cut == std::string::npos || cut == 0 ? base : base.substr(0, cut);
}

// ------------------------------------------------------------------------------------------------- measuring

/// The float64 reference frame of one (tree, level, camera, isovalue), with each pixel's voxels per world unit.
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

std::string describe(const Config& c, const std::array<int, 3>& dims) {
  std::string s = short_name(c.dataset.path) + " " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                  std::to_string(dims[2]) + " d" + std::to_string(c.degree) + " " + to_string(c.roots);
  if (c.roots == RootMethod::march) {
    char buf[32];
    std::snprintf(buf, sizeof buf, " s%g", c.step);
    s += buf;
  }
  s += " " + to_string(c.precision) + " L" + (c.level == kAutoLevel ? std::string("auto") : std::to_string(c.level)) +
       " cull " + (c.culling ? "on" : "off") + " " + std::to_string(c.width) + "x" + std::to_string(c.height);
  return s;
}

// The report's header: the machine, and the preset marked when the command line changed any of its axes.
BenchReport start_report(const BenchArgs& a) {
  BenchReport report;
  report.machine = probe_machine();
  report.preset = a.preset.empty() ? "quick" : a.preset;
  if (!a.datasets.empty() || !a.downsamples.empty() || !a.degrees.empty() || !a.roots.empty() || !a.precisions.empty() ||
      !a.levels.empty() || !a.cullings.empty() || !a.steps.empty() || a.iso || !a.size.empty() || a.frames)
    report.preset += " (with overrides)";
  return report;
}

std::vector<DatasetSpec> datasets_in_order(const std::vector<Config>& configs) {
  std::vector<DatasetSpec> datasets;
  for (const auto& c : configs)
    if (std::find(datasets.begin(), datasets.end(), c.dataset) == datasets.end()) datasets.push_back(c.dataset);
  return datasets;
}

std::vector<int> degrees_in_order(const std::vector<Config>& configs, const DatasetSpec& ds) {
  std::vector<int> degrees;
  for (const auto& c : configs)
    if (c.dataset == ds && std::find(degrees.begin(), degrees.end(), c.degree) == degrees.end()) degrees.push_back(c.degree);
  return degrees;
}

struct LoadedDataset {
  Volume volume;
  double load_ms = 0;  // loading and downsampling
};

LoadedDataset load_dataset(const DatasetSpec& ds, Progress& progress) {
  VolumeArgs va;
  va.path = ds.path;
  va.downsample = ds.downsample;
  const auto t0 = std::chrono::steady_clock::now();
  LoadedDataset d;
  d.volume = load_volume(va.path, va.load_options(), [&](double f) { progress.update("loading", f); });
  if (ds.downsample > 1) d.volume = downsample_average(d.volume, ds.downsample);
  d.load_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  progress.finish();
  std::fprintf(stderr, "  %s: %dx%dx%d after downsample %d, loaded in %.0f ms\n", ds.path.c_str(), d.volume.dims[0],
               d.volume.dims[1], d.volume.dims[2], ds.downsample, d.load_ms);
  return d;
}

// Built with automatic levels, so that fixed levels and "auto" both work.
std::shared_ptr<const RenderTree> build_bench_tree(const Volume& volume, const DatasetSpec& ds, int degree, Progress& progress) {
  BuildArgs ba;
  ba.degree = degree;
  ba.levels = -1;
  BuildOptions opts = ba.build_options();
  opts.progress = [&](const std::string& stage, double f) { progress.update(stage, f); };
  std::shared_ptr<const RenderTree> tree = RenderTree::build(volume, opts);
  progress.finish();
  const auto dims = tree->dims();
  std::fprintf(stderr, "  %s %dx%dx%d degree %d: tree built in %.0f ms, %d levels, %.1f MiB\n", short_name(ds.path).c_str(),
               dims[0], dims[1], dims[2], degree, tree->stats().total_ms, tree->level_count(),
               static_cast<double>(tree->resident_bytes()) / (1024.0 * 1024.0));
  return tree;
}

/// References by (level, width, height, isovalue): every finder and precision at those settings shares one.
using ReferenceCache = std::map<std::tuple<int, int, int, double>, Reference>;

// The reference: the same frame solved exactly in float64 with culling on.
const Reference& reference_for(ReferenceCache& references, CpuRenderer& renderer, const RenderTree& tree,
                               const FrameRequest& req, double iso) {
  const auto key = std::make_tuple(req.level, req.camera.width, req.camera.height, iso);
  auto it = references.find(key);
  if (it != references.end()) return it->second;
  FrameRequest rq = req;
  rq.roots = RootMethod::bernstein;
  rq.precision = Precision::f64;
  rq.culling = true;
  Frame rf;
  Reference ref;
  ref.ms = renderer.render(rq, rf).render_ms;
  ref.depth = std::move(rf.depth);
  ref.voxels_per_unit = voxels_per_unit(rq.camera, tree.spacing());
  return references.emplace(key, std::move(ref)).first->second;
}

// One configuration: a warm-up, then c.frames timed frames, compared with the reference.
BenchResult measure(const Config& c, const DatasetSpec& ds, const LoadedDataset& data, const RenderTree& tree,
                    CpuRenderer& renderer, FrameRequest req, const Reference& reference) {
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
  r.dataset = ds.path;
  r.dataset_name = short_name(ds.path);
  r.downsample = ds.downsample;
  r.dims = tree.dims();
  r.spacing = tree.spacing();
  r.load_ms = data.load_ms;
  r.build_ms = tree.stats().total_ms;
  r.resident_bytes = tree.resident_bytes();
  r.tree_levels = tree.level_count();
  r.degree = c.degree;
  r.roots = to_string(c.roots);
  r.step = c.step;
  r.precision = to_string(c.precision);
  r.level = c.level == kAutoLevel ? "auto" : std::to_string(c.level);
  r.culling = c.culling;
  r.width = c.width;
  r.height = c.height;
  r.iso = req.isos.front().value;
  r.is_reference = c.roots == RootMethod::bernstein && c.precision == Precision::f64 && c.culling;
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
  r.error = compare_depth(reference, frame.depth);
  r.reference_ms = reference.ms;
  return r;
}

void run_bench(const BenchArgs& a) {
  const auto t_start = std::chrono::steady_clock::now();
  const std::vector<Config> configs = expand(plan_groups(a));

  // Fail before hours of work, not in the middle: a missing file raises the loader's own message here.
  for (const auto& c : configs)
    if (c.dataset.path.rfind("synth:", 0) != 0 && !std::filesystem::exists(c.dataset.path)) (void)load_volume(c.dataset.path);

  std::filesystem::create_directories(a.out);
  const std::string out = (std::filesystem::path(a.out) / "").string();
  BenchReport report = start_report(a);
  const auto write_reports = [&] {
    report.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    write_bench_json(report, out + "bench.json");
    write_bench_markdown(report, out + "bench.md");
    write_speed_vs_error_svg(report, out + "speed_vs_error.svg");
  };
  std::fprintf(stderr, "isowave bench: %zu configurations on %s (%u threads) -> %s\n", configs.size(),
               report.machine.cpu_model.c_str(), report.machine.threads, a.out.c_str());

  // Datasets in order of first use; per dataset one load, per degree one tree, released before the next so only
  // one tree is resident at a time.
  std::size_t done = 0;
  for (const auto& ds : datasets_in_order(configs)) {
    Progress progress(true);
    const LoadedDataset data = load_dataset(ds, progress);
    std::optional<double> otsu;
    for (int degree : degrees_in_order(configs, ds)) {
      std::shared_ptr<const RenderTree> tree = build_bench_tree(data.volume, ds, degree, progress);
      CpuRenderer renderer(tree);
      ReferenceCache references;
      for (const auto& c : configs) {
        if (!(c.dataset == ds && c.degree == degree)) continue;
        ++done;
        const std::string what = describe(c, tree->dims());
        if (c.level != kAutoLevel && c.level >= tree->level_count()) {
          report.skipped.push_back(what + ": level " + std::to_string(c.level) + " does not exist (the tree has " +
                                   std::to_string(tree->level_count()) + ")");
          std::fprintf(stderr, "[%zu/%zu] %s: skipped, no such level\n", done, configs.size(), what.c_str());
          continue;
        }
        double iso = 0;
        if (c.iso) {
          iso = *c.iso;
        } else {
          if (!otsu) {
            otsu = suggest_isovalue(data.volume);
            std::fprintf(stderr, "  no --iso given: using Otsu's threshold %g for %s\n", *otsu, ds.path.c_str());
          }
          iso = *otsu;
        }
        FrameRequest req;
        req.camera = default_camera(*tree, c.width, c.height, kFovy);
        IsoSurface surface;
        surface.value = iso;
        req.isos = {surface};
        req.level = c.level;
        req.want_depth = true;
        try {
          const Reference& reference = reference_for(references, renderer, *tree, req, iso);
          BenchResult r = measure(c, ds, data, *tree, renderer, req, reference);
          std::fprintf(stderr,
                       "[%zu/%zu] %s: %.2f ms (%.2f..%.2f, %zu frames), %.2f Mrays/s, err median %.3g p99 %.3g max %.3g "
                       "voxels, holes %zu, false hits %zu\n",
                       done, configs.size(), what.c_str(), r.time.median, r.time.min, r.time.max, r.frame_ms.size(),
                       r.mrays_per_s, r.error.median, r.error.p99, r.error.max, r.error.holes, r.error.false_hits);
          report.results.push_back(std::move(r));
        } catch (const std::invalid_argument& e) {
          // A request the renderer rejects (validate_request) costs that configuration, not the whole sweep.
          report.skipped.push_back(what + ": " + e.what());
          std::fprintf(stderr, "[%zu/%zu] %s: skipped, %s\n", done, configs.size(), what.c_str(), e.what());
        }
        // Rewritten after every configuration so an interrupted sweep still leaves usable results.
        write_reports();
      }
    }
  }
  report.complete = true;
  write_reports();
  std::fprintf(stderr, "isowave bench: %zu configurations in %.0f s (%zu skipped) -> %sbench.{json,md}, %sspeed_vs_error.svg\n",
               report.results.size(), report.elapsed_s, report.skipped.size(), out.c_str(), out.c_str());
}

}  // namespace

void register_bench(CLI::App& app) {
  auto a = std::make_shared<BenchArgs>();
  CLI::App* sub = app.add_subcommand("bench", "Speed against error: time a sweep of renderer settings and compare each "
                                              "frame with a float64 reference");
  sub->add_option("--preset", a->preset, "table1 (the paper's Table 1), quick (the default), full (both and more)");
  sub->add_option("--dataset", a->datasets, "Volume file(s) or synth:NAME[:N] (replaces the preset's foot)");
  sub->add_option("--downsample", a->downsamples, "Block-average factor(s), each crossed with every dataset")->delimiter(',');
  sub->add_option("--degrees", a->degrees, "Spline degrees, e.g. 1,2,3")->delimiter(',');
  sub->add_option("--roots", a->roots, "Root finders: bernstein,sturm,march")->delimiter(',');
  sub->add_option("--precision", a->precisions, "Per-ray arithmetic: float,double")->delimiter(',');
  sub->add_option("--levels", a->levels, "Resolution levels: numbers and/or auto")->delimiter(',');
  sub->add_option("--culling", a->cullings, "Min/max culling: on,off")->delimiter(',');
  sub->add_option("--steps", a->steps, "March steps in voxels (march configurations only), e.g. 0.5,0.25,0.1")->delimiter(',');
  sub->add_option("--iso", a->iso, "Isovalue (default: 80 for the foot presets, Otsu's threshold for --dataset)");
  sub->add_option("--size", a->size, "Image size WxH (default 800x600; full's auto-level run 512x384)");
  sub->add_option("--frames", a->frames, "Timed frames per configuration after one warm-up (default 5, quick 3; "
                                         "halved with culling off)")
      ->check(CLI::Range(1, 100000));
  sub->add_option("--out", a->out, "Output directory for bench.json, bench.md, speed_vs_error.svg")->capture_default_str();
  sub->callback([a] { run_bench(*a); });
}

}  // namespace iso::cli
