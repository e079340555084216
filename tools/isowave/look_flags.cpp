// The looking-inside flags of `isowave render` and `bench` (look_flags.h).
#include "isowave/look_flags.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace iso::cli {
namespace {

/// Comma-separated finite numbers, exactly `count` of them; `what` says the expected form in the error.
std::vector<double> numbers(const std::string& text, std::size_t count, const std::string& flag, const std::string& what) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string part;
  auto bad = [&](const std::string& why) {
    return CLI::ValidationError(flag, "expected " + what + ", got '" + text + "'" + (why.empty() ? "" : ": " + why));
  };
  while (std::getline(ss, part, ',')) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(part, &used);
    } catch (const std::exception&) {
      throw bad("'" + part + "' is not a number");
    }
    if (used != part.size()) throw bad("'" + part + "' is not a number");
    if (!std::isfinite(v)) throw bad("'" + part + "' is not finite");
    out.push_back(v);
  }
  // getline drops a trailing empty field: "1,2,3," must not pass as three numbers.
  if (out.size() != count || (!text.empty() && text.back() == ',')) throw bad("");
  return out;
}

}  // namespace

ClipPlane parse_clip(const std::string& input) {
  const std::string form = "nx,ny,nz,offset or AXIS=P (AXIS one of x y z -x -y -z), optionally ending in :nocap";
  ClipPlane p;
  std::string text = input;
  if (const auto colon = text.find(':'); colon != std::string::npos) {
    if (text.substr(colon + 1) != "nocap")
      throw CLI::ValidationError("--clip", "unknown suffix ':" + text.substr(colon + 1) + "' in '" + input +
                                               "' (only :nocap)");
    p.cap = false;
    text = text.substr(0, colon);
  }
  if (const auto eq = text.find('='); eq != std::string::npos) {
    const std::string axis = text.substr(0, eq);
    const bool negative = !axis.empty() && axis[0] == '-';
    const std::string a = negative ? axis.substr(1) : axis;
    if (a.size() != 1 || a[0] < 'x' || a[0] > 'z')
      throw CLI::ValidationError("--clip", "unknown axis '" + axis + "' in '" + input + "' (x, y, z, -x, -y, -z)");
    const double pos = numbers(text.substr(eq + 1), 1, "--clip", form)[0];
    p.normal = {0, 0, 0};
    p.normal[static_cast<std::size_t>(a[0] - 'x')] = negative ? -1.0 : 1.0;
    p.offset = negative ? -pos : pos;  // −x ≤ −P keeps x ≥ P
    return p;
  }
  const auto v = numbers(text, 4, "--clip", form);
  if (!(std::hypot(v[0], v[1], v[2]) >= 1e-12))
    throw CLI::ValidationError("--clip", "the normal of '" + input + "' is the zero vector");
  p.normal = {v[0], v[1], v[2]};
  p.offset = v[3];
  return p;
}

CropBox parse_crop(const std::string& text, bool cap) {
  const auto v = numbers(text, 6, "--crop", "x0,y0,z0,x1,y1,z1 (world units)");
  CropBox b;
  b.enabled = true;
  b.cap = cap;
  for (std::size_t a = 0; a < 3; ++a) {
    b.lo[a] = v[a];
    b.hi[a] = v[a + 3];
    if (b.hi[a] < b.lo[a])
      throw CLI::ValidationError("--crop", "the box's " + std::string(1, char('x' + a)) + " max is below its min in '" +
                                               text + "'");
  }
  return b;
}

std::array<double, 2> parse_color_range(const std::string& text) {
  const auto v = numbers(text, 2, "--color-range", "lo,hi");
  if (!(v[0] < v[1])) throw CLI::ValidationError("--color-range", "lo must be below hi in '" + text + "'");
  return {v[0], v[1]};
}

void LookArgs::add_to(CLI::App& app) {
  app.add_option("--clip", clip,
                 "Clip plane, repeat for up to 6: nx,ny,nz,offset keeps n.x <= offset (offset along the unit normal); "
                 "x=P keeps x <= P, -x=P keeps x >= P (y, z too); append :nocap for no cap where it cuts the solid");
  app.add_option("--crop", crop, "Crop box x0,y0,z0,x1,y1,z1 in world units: keep what lies inside it");
  app.add_flag("--no-crop-cap", no_crop_cap, "No caps on the crop box's faces");
  app.add_option("--inside", inside, "Which side of the isovalue is the solid (caps, curvature sign; default above)")
      ->check(CLI::IsMember({"above", "below"}));
  app.add_option("--color-by", color_by,
                 "Colour surfaces by: fixed (the --iso colour), value, mean_curvature, gaussian_curvature "
                 "(curvature needs --degree 2 or 3), second_dataset (the --second volume at each hit)");
  app.add_option("--colormap", colormap, "viridis, grey (gray) or coolwarm (default: coolwarm for curvature, else viridis)");
  app.add_option("--color-range", color_range,
                 "lo,hi: the values at the colour map's ends (default: the value range, or +-1/(4 x finest spacing) "
                 "for mean curvature, its square for Gaussian)");
}

void LookArgs::apply(FrameRequest& r, int degree) const {
  if (clip.size() > static_cast<std::size_t>(kMaxClipPlanes))
    throw CLI::ValidationError("--clip", "at most " + std::to_string(kMaxClipPlanes) + " planes, got " +
                                             std::to_string(clip.size()));
  r.clip.clear();
  for (const auto& text : clip) r.clip.push_back(parse_clip(text));
  if (no_crop_cap && crop.empty()) throw CLI::ValidationError("--no-crop-cap", "needs --crop");
  r.crop = crop.empty() ? CropBox{} : parse_crop(crop, !no_crop_cap);
  // The renderer's parsers throw std::invalid_argument listing the accepted names; here they name the flag.
  auto named = [](const std::string& flag, auto parse, const std::string& text) {
    try {
      return parse(text);
    } catch (const std::invalid_argument& e) {
      throw CLI::ValidationError(flag, e.what());
    }
  };
  r.inside = inside.empty() ? Inside::above : named("--inside", parse_inside, inside);
  r.color = Coloring{};
  if (!color_by.empty()) r.color.by = named("--color-by", parse_color_by, color_by);
  if ((r.color.by == ColorBy::mean_curvature || r.color.by == ColorBy::gaussian_curvature) && degree < 2)
    throw CLI::ValidationError("--color-by", to_string(r.color.by) + " needs --degree 2 or 3: a tri-linear field's "
                                             "gradient jumps at every cell face and its second derivatives along the "
                                             "axes are zero, so its isosurfaces have no curvature to show");
  r.color.map = colormap.empty() ? default_colormap(r.color.by) : named("--colormap", parse_colormap, colormap);
  if (!color_range.empty()) {
    const auto lh = parse_color_range(color_range);
    r.color.auto_range = false;
    r.color.lo = lh[0];
    r.color.hi = lh[1];
  }
}

}  // namespace iso::cli
