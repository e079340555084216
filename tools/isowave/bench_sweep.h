#pragma once
/// \file bench_sweep.h
/// The sweep behind `isowave bench`: the presets and the command line's lists turned into configurations
/// (dataset × degree × coefficient width × level × culling × precision × root finder, march steps and the auto
/// level's budgets and biases), and each configuration timed and compared with the one reference of its scene. A library of its own
/// (with bench_report.h's writers) so that iso_tool_tests can run a small sweep; cmd_bench.cpp adds the flags.

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "iso/frame.h"
#include "isowave/bench_report.h"

namespace iso::cli {

struct BenchDataset {
  std::string path;
  int downsample = 1;
  auto key() const { return std::tie(path, downsample); }
  bool operator==(const BenchDataset& o) const { return key() == o.key(); }
};

/// One cross product of the sweep; a preset is a list of these, and the command-line lists replace its axes.
struct BenchGroup {
  std::vector<BenchDataset> datasets;
  std::vector<int> degrees{1, 2, 3};
  std::vector<int> coef_bits{32};  ///< BuildOptions::coef_bits: 32 (float), 16 or 8 (fixed point)
  std::vector<RootMethod> roots{RootMethod::bernstein};
  std::vector<double> steps{0.5, 0.25, 0.1};
  std::vector<Precision> precisions{Precision::f32};
  std::vector<int> levels{0};                         ///< level numbers and/or kAutoLevel
  std::vector<double> lod_pixels{kDefaultLodPixels};  ///< auto configurations only; +inf = "fastest"
  std::vector<double> lod_biases{1.0};                ///< auto only: FrameRequest::lod_bias (start level)
  std::vector<bool> cullings{true};
  std::array<int, 2> size{800, 600};
  int frames = 5;
  std::optional<double> iso;
};

struct BenchConfig {
  BenchDataset dataset;
  int degree = 3;
  int coef_bits = 32;
  RootMethod roots = RootMethod::bernstein;
  double step = 0;  ///< march only; 0 for the other finders so that they deduplicate across --steps
  Precision precision = Precision::f32;
  int level = 0;
  double lod_pixels = 0;  ///< auto only; 0 for fixed levels so that they deduplicate across --lod-pixels
  double lod_bias = 0;    ///< auto only; 0 for fixed levels (likewise)
  bool culling = true;
  int width = 800, height = 600;
  int frames = 5;
  std::optional<double> iso;
  auto key() const {
    return std::tie(dataset.path, dataset.downsample, degree, coef_bits, roots, step, precision, level, lod_pixels, lod_bias,
                    culling, width, height);
  }
};

/// The command line's text, parsed by plan_groups (so that a typo fails before any work).
struct BenchArgs {
  std::string preset;
  std::vector<std::string> datasets, downsamples, degrees, coef_bits, roots, precisions, levels, lod_pixels, lod_biases,
      cullings, steps;
  std::optional<double> iso;
  std::string size;
  std::optional<int> frames;
  std::string out = "out/bench";  // not bench/results: a run must not overwrite the committed figures unasked
};

/// The presets' names, in --help's order.
const std::vector<std::string>& bench_presets();

/// The preset's groups with every axis the command line names replaced. Throws CLI::ValidationError naming the
/// flag and what it accepts.
std::vector<BenchGroup> plan_groups(const BenchArgs& a);

/// Expands the groups, drops duplicates (full = table1 ∪ quick overlaps), keeps the first occurrence's order.
std::vector<BenchConfig> expand(const std::vector<BenchGroup>& groups);

/// Runs `configs` into `report` (results and skipped ones, in the order they ran), calling `after_each` after every
/// configuration (the CLI rewrites its files there). Every configuration is compared with one reference per
/// (dataset, degree, camera, isovalue): the float64, culled Bernstein frame at level 0 of the float32-coefficient
/// tree, so that coarse levels, auto and narrow coefficients show their error against the finest field.
/// `verbose`: a line per configuration on stderr.
void run_sweep(const std::vector<BenchConfig>& configs, BenchReport& report,
               const std::function<void(const BenchReport&)>& after_each = {}, bool verbose = true);

/// The whole command: plan, run, and write bench.json, bench.md and speed_vs_error.svg to a.out.
void run_bench(const BenchArgs& a);

}  // namespace iso::cli
