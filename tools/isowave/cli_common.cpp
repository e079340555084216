#include "isowave/cli_common.h"

#include "iso/volume_stats.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <sstream>

namespace iso::cli {

std::array<double, 3> parse_vec3(const std::string& text, const std::string& flag) {
  std::array<double, 3> v{};
  std::stringstream ss(text);
  std::string part;
  int n = 0;
  while (std::getline(ss, part, ',')) {
    if (n >= 3) throw CLI::ValidationError(flag, "expected three comma-separated numbers, got '" + text + "'");
    try {
      std::size_t used = 0;
      v[static_cast<std::size_t>(n)] = std::stod(part, &used);
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      throw CLI::ValidationError(flag, "'" + part + "' is not a number (in '" + text + "')");
    }
    ++n;
  }
  if (n != 3) throw CLI::ValidationError(flag, "expected three comma-separated numbers, got '" + text + "'");
  return v;
}

void VolumeArgs::add_to(CLI::App& app) {
  app.add_option("VOLUME", path,
                 "Volume: name_XxYxZ_dtype.raw[.gz], .nrrd/.nhdr, .nii[.gz], a DICOM series (a folder, a .zip of one, "
                 "or a multi-frame .dcm), or synth:NAME[:N] (sphere, torus, marschner-lobb, shepp-logan, ramp)")
      ->required();
  app.add_option("--dims", dims, "Raw files: X,Y,Z samples (overrides the file name)");
  app.add_option("--dtype", dtype, "Raw files: uint8 int8 uint16 int16 uint32 int32 float32 float64");
  app.add_option("--spacing", spacing, "World spacing sx,sy,sz (overrides the file's)");
  app.add_option("--endian", endian, "Raw files: little or big")->check(CLI::IsMember({"little", "big"}));
  app.add_option("--series", series, "DICOM: the series to load, N (1-based, as `info` lists them) or its SeriesInstanceUID");
  app.add_option("--downsample", downsample, "Average blocks of F³ samples first (the paper's 64³/128³ foot)")
      ->check(CLI::Range(1, 16));
}

LoadOptions VolumeArgs::load_options() const {
  LoadOptions o;
  if (!dims.empty()) {
    auto d = parse_vec3(dims, "--dims");
    std::array<int, 3> di{};
    for (int i = 0; i < 3; ++i) {
      if (d[static_cast<std::size_t>(i)] != static_cast<int>(d[static_cast<std::size_t>(i)]) || d[static_cast<std::size_t>(i)] < 1)
        throw CLI::ValidationError("--dims", "dimensions must be positive integers, got '" + dims + "'");
      di[static_cast<std::size_t>(i)] = static_cast<int>(d[static_cast<std::size_t>(i)]);
    }
    o.dims = di;
  }
  if (!dtype.empty()) o.dtype = parse_sample_type(dtype);
  if (!spacing.empty()) o.spacing = parse_vec3(spacing, "--spacing");
  if (!endian.empty()) o.endian = endian == "big" ? Endian::big : Endian::little;
  if (!series.empty()) o.series = series;
  return o;
}

void BuildArgs::add_to(CLI::App& app) {
  app.add_option("--degree", degree, "Spline degree: 1 tri-linear, 2 tri-quadratic, 3 tri-cubic")
      ->check(CLI::Range(1, 3))
      ->capture_default_str();
  app.add_option("--mode", mode, "interpolate (F = samples at the grid points) or approximate (c = samples)")
      ->check(CLI::IsMember({"interpolate", "approximate"}))
      ->capture_default_str();
  app.add_option("--levels", levels, "Coarse wavelet levels beyond level 0 (-1: automatic)")->capture_default_str();
  app.add_option("--dual", dual, "Vanishing moments of the dual wavelet (0: the default pair for the degree)");
  app.add_option("--border", border, "DWT border rule")->check(CLI::IsMember({"mirror", "periodic", "zero"}))->capture_default_str();
  // Neither saves memory: the kept details are synthesized back into dense levels (README, Measured results).
  auto* k = app.add_option("--keep", keep,
                           "Compression: keep this fraction of the largest detail coefficients (saves no memory)")
                ->check(CLI::Range(0.0, 1.0));
  auto* t = app.add_option("--threshold", threshold,
                           "Compression: drop detail coefficients below this magnitude (saves no memory)")
                ->check(CLI::NonNegativeNumber);
  k->excludes(t);
  app.add_flag("--no-cell-ranges", no_cell_ranges,
               "Build without the per-cell ranges: ~19% less memory, 15-25% slower frames, the same images");
  app.add_option("--coef-bits", coef_bits,
                 "Coefficients as float32 (32) or 16- or 8-bit fixed point over each level's range (less memory; "
                 "the rounding shows in info's error)")
      ->check(CLI::IsMember({32, 16, 8}))
      ->capture_default_str();
}

BuildOptions BuildArgs::build_options() const {
  BuildOptions o;
  o.degree = degree;
  o.mode = parse_spline_mode(mode);
  o.levels = levels;
  o.dual_order = dual;
  o.border = parse_border(border);
  if (keep) o.keep_fraction = *keep;
  if (threshold) o.threshold = *threshold;
  o.cell_ranges = !no_cell_ranges;
  o.coef_bits = coef_bits;
  return o;
}

Progress::Progress(bool enabled) : enabled_(enabled && isatty(fileno(stderr))) {}
Progress::~Progress() { finish(); }

void Progress::update(const std::string& stage, double fraction) {
  if (!enabled_) return;
  const int percent = static_cast<int>(fraction * 100.0 + 0.5);
  if (stage == last_stage_ && percent == last_percent_) return;
  last_stage_ = stage;
  last_percent_ = percent;
  std::fprintf(stderr, "\r  %-10s %3d%%", stage.c_str(), percent);
  std::fflush(stderr);
  dirty_ = true;
}

void Progress::finish() {
  if (enabled_ && dirty_) {
    std::fprintf(stderr, "\r%-40s\r", "");
    std::fflush(stderr);
    dirty_ = false;
  }
}

Loaded load_and_build(const VolumeArgs& v, const BuildArgs& b, bool keep_samples) {
  Loaded out;
  Progress progress(true);
  const auto t0 = std::chrono::steady_clock::now();
  out.volume = load_volume(v.path, v.load_options(), [&](double f) { progress.update("loading", f); });
  progress.finish();
  for (const auto& w : out.volume.warnings) std::fprintf(stderr, "isowave: warning: %s\n", w.c_str());
  if (v.downsample > 1) out.volume = downsample_average(out.volume, v.downsample);
  out.load_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  BuildOptions opts = b.build_options();
  opts.progress = [&](const std::string& stage, double f) { progress.update(stage, f); };
  out.tree = RenderTree::build(out.volume, opts);
  progress.finish();
  if (!keep_samples) out.volume.samples = {};
  return out;
}

}  // namespace iso::cli
