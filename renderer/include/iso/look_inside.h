#pragma once
/// \file look_inside.h
/// What a frame request may add to look inside a volume and colour what it shows: clip planes, a crop box, the
/// caps where they cut the solid, and the colouring of hits (a fixed colour, the field value or the surface's
/// curvature through a colour map). Host-side request types only; the per-ray code is in clip_ray.h and
/// surface_color.h. Everything here changes per frame and costs no rebuild.

#include <array>
#include <string>
#include <vector>

namespace iso {

class RenderTree;
struct FrameRequest;

constexpr int kMaxClipPlanes = 6;

/// A plane that keeps the points x (world units) with n̂·x ≤ offset, n̂ = normal/|normal|: the normal points out
/// of the kept part, and offset is the plane's signed distance from the world origin along n̂. (The axis form
/// x = p keeping x ≤ p is normal (1,0,0), offset p; keeping x ≥ p is normal (−1,0,0), offset −p.)
struct ClipPlane {
  std::array<double, 3> normal{0, 0, 1};
  double offset = 0;
  /// Where a ray enters the kept part through this plane inside the solid (the field there on the inside of an
  /// isovalue, FrameRequest::inside), the hit is the cut itself: a cap, with the plane's normal.
  bool cap = true;
};

/// An axis-aligned box in world units that keeps what lies inside it (faces included).
struct CropBox {
  bool enabled = false;
  std::array<double, 3> lo{0, 0, 0}, hi{0, 0, 0};
  bool cap = true;  ///< caps on the box's faces, as ClipPlane::cap
};

/// Which side of an isovalue is the solid: "above" (CT, MR: tissue is brighter than air) or "below" (a distance
/// or |x|² field). It decides where a cap is drawn and the sign of curvature (positive on a convex solid).
enum class Inside { above, below };

/// What colours a hit. Caps always show the field value: through `map` and `range` when `by` is value, through
/// the grey ramp over the dataset's value range otherwise (a section then reads like a slice); with
/// second_dataset, surfaces and caps show the second dataset's field at the hit (FrameRequest::second_tree: a
/// dose or PET volume on the same grid) through `map` and `range`.
enum class ColorBy { fixed, value, mean_curvature, gaussian_curvature, second_dataset };
enum class Colormap { viridis, grey, coolwarm };

struct Coloring {
  ColorBy by = ColorBy::fixed;
  Colormap map = Colormap::viridis;
  bool auto_range = true;  ///< range from the dataset (value) or the finest spacing (curvature): color_legend
  double lo = 0, hi = 1;   ///< the values mapped to the ends of the map, lo < hi (used unless auto_range)
};

/// Parsers for the names used by the CLI and the protocol; each throws std::invalid_argument naming the accepted
/// names.
Inside parse_inside(const std::string& s);                ///< "above" | "below"
ColorBy parse_color_by(const std::string& s);  ///< "fixed" | "value" | "mean_curvature" | "gaussian_curvature" | "second_dataset"
Colormap parse_colormap(const std::string& s);            ///< "viridis" | "grey" (also "gray") | "coolwarm"
std::string to_string(Inside v);
std::string to_string(ColorBy v);
std::string to_string(Colormap v);
/// The colour map a colouring uses when the request names none: coolwarm for curvature, viridis for value.
Colormap default_colormap(ColorBy by);

/// What a frame's colours mean, for a legend: the surfaces' colouring (map and range resolved), and the caps'.
struct ColorLegend {
  ColorBy by = ColorBy::fixed;
  Colormap map = Colormap::viridis;
  double lo = 0, hi = 1;            ///< the surfaces' range (when by != fixed)
  bool caps = false;                ///< some plane or the crop box may draw caps
  Colormap cap_map = Colormap::grey;
  double cap_lo = 0, cap_hi = 1;
};

/// The legend of `request`'s frame over `tree`: auto ranges become the dataset's value range (value), the
/// second dataset's (second_dataset) or ±1/(4·finest spacing) (mean curvature; its square for Gaussian
/// curvature), in world units.
ColorLegend color_legend(const RenderTree& tree, const FrameRequest& request);

/// Whether any clip plane or the crop box is active.
bool clips(const FrameRequest& request);

/// Checks the clip planes, crop box and colouring of a request (called by validate_request); throws
/// std::invalid_argument naming the field.
void validate_look_inside(const FrameRequest& request, const RenderTree& tree);

}  // namespace iso
