#pragma once
/// \file cli_common.h
/// Options shared by the isowave subcommands: how to load a volume and how to build its render tree.

#include <CLI/CLI.hpp>

#include <array>
#include <memory>
#include <optional>
#include <string>

#include "iso/render_tree.h"
#include "iso/volume.h"

namespace iso::cli {

/// VOLUME and the loader flags (--dims, --dtype, --spacing, --endian).
struct VolumeArgs {
  std::string path;
  std::string dims, dtype, spacing, endian, series;
  int downsample = 1;
  void add_to(CLI::App& app);
  LoadOptions load_options() const;
};

/// --degree, --mode, --levels, --dual, --border, --keep, --threshold.
struct BuildArgs {
  int degree = 3;
  std::string mode = "interpolate";
  int levels = -1;
  int dual = 0;
  std::string border = "mirror";
  std::optional<double> keep, threshold;
  bool no_cell_ranges = false;
  int coef_bits = 32;  ///< --coef-bits 32|16|8
  void add_to(CLI::App& app);
  BuildOptions build_options() const;
};

/// "1,2,3" → {1,2,3}; throws CLI::ValidationError naming the flag.
std::array<double, 3> parse_vec3(const std::string& text, const std::string& flag);

/// A progress line on stderr when it is a terminal (silent otherwise, so scripts and logs stay clean).
class Progress {
 public:
  explicit Progress(bool enabled);
  ~Progress();
  void update(const std::string& stage, double fraction);
  void finish();

 private:
  bool enabled_;
  bool dirty_ = false;
  std::string last_stage_;
  int last_percent_ = -1;
};

/// Loads the volume and builds its tree, with progress on a terminal. Returns the volume too (for defaults).
struct Loaded {
  Volume volume;
  std::shared_ptr<const RenderTree> tree;
  double load_ms = 0;
};
Loaded load_and_build(const VolumeArgs& v, const BuildArgs& b, bool keep_samples);

}  // namespace iso::cli
