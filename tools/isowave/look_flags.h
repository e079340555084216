#pragma once
/// \file look_flags.h
/// The command-line flags that look inside a volume (look_inside.h): clip planes, a crop box, the inside side and
/// the colouring, for `isowave render` and `isowave bench`. Parsed before the (possibly long) load and build, so
/// a typo fails at once, naming its flag. A library of its own (iso_cli_flags) so the tool tests can link it.

#include <CLI/CLI.hpp>

#include <array>
#include <string>
#include <vector>

#include "iso/frame.h"

namespace iso::cli {

/// "nx,ny,nz,offset" (keeps n̂·x ≤ offset, offset along the unit normal) or "x=P" / "-x=P" (y, z too: keeps
/// x ≤ P, resp. x ≥ P), either with an optional ":nocap" suffix; throws CLI::ValidationError naming --clip.
ClipPlane parse_clip(const std::string& text);
/// "x0,y0,z0,x1,y1,z1" (world units, min ≤ max per axis) → an enabled box; throws CLI::ValidationError naming --crop.
CropBox parse_crop(const std::string& text, bool cap);
/// "lo,hi", finite, lo < hi; throws CLI::ValidationError naming --color-range.
std::array<double, 2> parse_color_range(const std::string& text);

/// --clip (repeatable, ≤ 6), --crop, --no-crop-cap, --inside, --color-by, --colormap, --color-range.
struct LookArgs {
  std::vector<std::string> clip;
  std::string crop;
  bool no_crop_cap = false;
  std::string inside, color_by, colormap, color_range;

  void add_to(CLI::App& app);
  /// Fills the request's clip, crop, inside and colouring from the flags; `degree` is the tree's (curvature
  /// needs 2 or 3). Throws CLI::ValidationError naming the flag.
  void apply(FrameRequest& request, int degree) const;
};

}  // namespace iso::cli
