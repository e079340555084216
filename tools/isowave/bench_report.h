#pragma once
/// \file bench_report.h
/// What `isowave bench` measured, and the writers that turn it into bench.json, bench.md and speed_vs_error.svg.
/// The sweep (cmd_bench.cpp) fills these records; nothing here renders.

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "isowave/render_setup.h"

namespace iso::cli {

/// The machine the numbers came from: timings mean little without it.
struct MachineInfo {
  std::string cpu_model;  ///< /proc/cpuinfo "model name" ("unknown" where there is none)
  std::string hostname;
  unsigned threads = 0;   ///< std::thread::hardware_concurrency()
  std::string date;       ///< UTC, ISO 8601
};
MachineInfo probe_machine();

/// The one reference of a scene (dataset, degree, camera, isovalue) that every configuration is compared with,
/// whatever its level, coefficient width, finder or precision, in the words the reports use.
constexpr const char* kReferenceDescription =
    "bernstein, double, level 0, 32-bit (float) coefficients, culling on, same dataset/degree/camera/isovalue";

/// Depth error of one configuration against its scene's float64 reference frame, in level-0 voxels.
/// The statistics cover pixels where both hit; they are NaN when there are none (written as null / "—").
/// The depth error above which a pixel counts as wrong in bad_fraction (the 1e-3 voxel).
constexpr double kBadPixelVoxels = 1e-3;

struct DepthError {
  double median = 0, p99 = 0, max = 0;
  std::size_t compared = 0;        ///< pixels where both the reference and the configuration hit
  std::size_t holes = 0;           ///< the reference hit, the configuration missed
  std::size_t false_hits = 0;      ///< the configuration hit, the reference missed
  std::size_t reference_hits = 0;
  /// Pixels whose depth is off by more than kBadPixelVoxels (of those where both hit).
  std::size_t over_tolerance = 0;
  /// (over_tolerance + holes + false hits) / (reference hits + false hits): the share of the surface that is wrong.
  double bad_fraction = 0;
  /// The float32 depth buffer's own resolution: median over compared pixels of ulp(s_ref)·|dir ⊘ spacing|.
  /// Errors within a few of these are rounding of the stored depth, not the root finder.
  double resolution = 0;
};

/// One configuration of the sweep and everything measured for it.
struct BenchResult {
  // The dataset and its tree.
  std::string dataset;       ///< the path (or synth: name) as given
  std::string dataset_name;  ///< a short name for tables ("foot")
  int downsample = 1;
  std::array<int, 3> dims{};
  std::array<double, 3> spacing{};
  double load_ms = 0, build_ms = 0;
  std::size_t resident_bytes = 0;
  int tree_levels = 0;
  // The configuration.
  int degree = 3;
  int coef_bits = 32;         ///< the tree's coefficients: 32 (float), 16 or 8 (fixed point)
  std::string roots;          ///< bernstein | sturm | march
  double step = 0;            ///< march step in voxels; meaningful only for march
  std::string precision;      ///< float | double
  std::string level;          ///< "0", "1", … or "auto"
  double lod_pixels = 0;      ///< auto: the error budget in pixels (+inf: "fastest", no bound); 0 for fixed levels
  double lod_bias = 0;        ///< auto: the start level's bias (FrameRequest::lod_bias); 0 for fixed levels
  bool culling = true;
  int width = 0, height = 0;
  double iso = 0;
  bool is_reference = false;  ///< this configuration is its scene's reference itself (error 0 by construction)
  // The measurements.
  std::vector<double> frame_ms;  ///< every timed frame, in order
  TimeSummary time;
  double mrays_per_s = 0;
  std::size_t rays = 0, hit_pixels = 0, nodes = 0, cells = 0, polys = 0, roots_found = 0;
  int level_min = 0, level_max = 0;  ///< the tiles' start levels (differ under auto)
  std::vector<std::size_t> hit_pixels_by_level;  ///< hit pixels by the level of their first hit (the last frame)
  double lod_max_px = 0;             ///< the renderer's own bound of the auto level's displacement, pixels
  DepthError error;
  double reference_ms = 0;           ///< the one untimed reference frame this was compared with

  bool is_march() const { return roots == "march"; }
  double fps() const { return time.median > 0 ? 1000.0 / time.median : 0.0; }
};

struct BenchReport {
  MachineInfo machine;
  std::string preset;                  ///< the preset the sweep started from
  std::vector<BenchResult> results;    ///< in the order they ran
  std::vector<std::string> skipped;    ///< configurations that could not run, with the reason
  double elapsed_s = 0;
  bool complete = false;               ///< false while the sweep is still running (the files are rewritten as it goes)
};

/// The three outputs. Each is written to NAME.tmp and renamed, so a reader never sees half a file.
void write_bench_json(const BenchReport& report, const std::string& path);
void write_bench_markdown(const BenchReport& report, const std::string& path);
void write_speed_vs_error_svg(const BenchReport& report, const std::string& path);

/// The p99 the reports quote: nearest rank, the value at sorted index ceil(0.99·n) − 1. Sorts `v` partially.
double percentile_nearest_rank(std::vector<double>& v, double q);

}  // namespace iso::cli
