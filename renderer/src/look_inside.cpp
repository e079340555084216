// Clip planes, crop box and colouring of a request: names, validation and the legend (look_inside.h).
#include "iso/look_inside.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "iso/frame.h"
#include "iso/render_tree.h"

namespace iso {

Inside parse_inside(const std::string& s) {
  if (s == "above") return Inside::above;
  if (s == "below") return Inside::below;
  throw std::invalid_argument("unknown inside side \"" + s + "\" (above, below)");
}

ColorBy parse_color_by(const std::string& s) {
  if (s == "fixed") return ColorBy::fixed;
  if (s == "value") return ColorBy::value;
  if (s == "mean_curvature") return ColorBy::mean_curvature;
  if (s == "gaussian_curvature") return ColorBy::gaussian_curvature;
  if (s == "second_dataset") return ColorBy::second_dataset;
  throw std::invalid_argument("unknown colouring \"" + s +
                              "\" (fixed, value, mean_curvature, gaussian_curvature, second_dataset)");
}

Colormap parse_colormap(const std::string& s) {
  if (s == "viridis") return Colormap::viridis;
  if (s == "grey" || s == "gray") return Colormap::grey;
  if (s == "coolwarm") return Colormap::coolwarm;
  throw std::invalid_argument("unknown colour map \"" + s + "\" (viridis, grey, coolwarm)");
}

std::string to_string(Inside v) { return v == Inside::above ? "above" : "below"; }

std::string to_string(ColorBy v) {
  switch (v) {
    case ColorBy::fixed: return "fixed";
    case ColorBy::value: return "value";
    case ColorBy::mean_curvature: return "mean_curvature";
    case ColorBy::gaussian_curvature: return "gaussian_curvature";
    case ColorBy::second_dataset: return "second_dataset";
  }
  return "fixed";
}

std::string to_string(Colormap v) {
  switch (v) {
    case Colormap::viridis: return "viridis";
    case Colormap::grey: return "grey";
    case Colormap::coolwarm: return "coolwarm";
  }
  return "viridis";
}

Colormap default_colormap(ColorBy by) {
  return by == ColorBy::mean_curvature || by == ColorBy::gaussian_curvature ? Colormap::coolwarm : Colormap::viridis;
}

bool clips(const FrameRequest& r) { return !r.clip.empty() || r.crop.enabled; }

namespace {

bool any_cap(const FrameRequest& r) {
  for (const ClipPlane& p : r.clip)
    if (p.cap) return true;
  return r.crop.enabled && r.crop.cap;
}

/// The dataset's value range, widened to a unit interval when it is a single value (a legend needs lo < hi).
std::array<double, 2> value_range(const RenderTree& tree) {
  const auto vr = tree.value_range();
  double lo = vr[0], hi = vr[1];
  if (!(hi > lo)) {
    lo -= 0.5;
    hi = lo + 1.0;
  }
  return {lo, hi};
}

}  // namespace

ColorLegend color_legend(const RenderTree& tree, const FrameRequest& r) {
  ColorLegend g;
  g.by = r.color.by;
  g.map = r.color.map;
  const auto vr = value_range(tree);
  if (r.color.auto_range) {
    const auto sp = tree.spacing();
    const double k = 0.25 / std::min({sp[0], sp[1], sp[2]});
    switch (r.color.by) {
      case ColorBy::fixed:
      case ColorBy::value: g.lo = vr[0]; g.hi = vr[1]; break;
      case ColorBy::mean_curvature: g.lo = -k; g.hi = k; break;
      case ColorBy::gaussian_curvature: g.lo = -k * k; g.hi = k * k; break;
      case ColorBy::second_dataset: {
        const auto sr = r.second_tree ? value_range(*r.second_tree) : vr;
        g.lo = sr[0];
        g.hi = sr[1];
        break;
      }
    }
  } else {
    g.lo = r.color.lo;
    g.hi = r.color.hi;
  }
  g.caps = any_cap(r);
  if (r.color.by == ColorBy::value || r.color.by == ColorBy::second_dataset) {
    g.cap_map = g.map;
    g.cap_lo = g.lo;
    g.cap_hi = g.hi;
  } else {
    g.cap_map = Colormap::grey;
    g.cap_lo = vr[0];
    g.cap_hi = vr[1];
  }
  return g;
}

void validate_look_inside(const FrameRequest& r, const RenderTree& tree) {
  auto fail = [](const std::string& m) { throw std::invalid_argument(m); };
  if (static_cast<int>(r.clip.size()) > kMaxClipPlanes)
    fail("clip: at most " + std::to_string(kMaxClipPlanes) + " planes, not " + std::to_string(r.clip.size()));
  for (std::size_t i = 0; i < r.clip.size(); ++i) {
    const ClipPlane& p = r.clip[i];
    const std::string at = "clip[" + std::to_string(i) + "]";
    const double n = std::hypot(p.normal[0], p.normal[1], p.normal[2]);
    if (!std::isfinite(n) || !std::isfinite(p.offset)) fail(at + ": normal and offset must be finite");
    // Far below any spacing a client means: a normal that short is a mistake, and 1/|n| would amplify noise.
    if (!(n >= 1e-12)) fail(at + ": normal must not be the zero vector");
  }
  if (r.crop.enabled) {
    for (int ax = 0; ax < 3; ++ax) {
      const double lo = r.crop.lo[static_cast<std::size_t>(ax)], hi = r.crop.hi[static_cast<std::size_t>(ax)];
      if (!std::isfinite(lo) || !std::isfinite(hi)) fail("crop: min and max must be finite");
      if (!(lo <= hi)) fail("crop: min must not exceed max on the " + std::string(1, char('x' + ax)) + " axis");
    }
  }
  const Coloring& c = r.color;
  if (!c.auto_range && !(std::isfinite(c.lo) && std::isfinite(c.hi) && c.lo < c.hi))
    fail("color range must be two finite numbers, low < high");
  if (c.by == ColorBy::second_dataset && !r.second_tree)
    fail("color_by second_dataset needs a second dataset (second_dataset)");
  if (r.second_tree) {
    const RenderTree& s2 = *r.second_tree;
    const auto d1 = tree.dims(), d2 = s2.dims();
    const auto s1 = tree.spacing(), sp2 = s2.spacing();
    auto grid = [](std::array<int, 3> d) {
      return std::to_string(d[0]) + "x" + std::to_string(d[1]) + "x" + std::to_string(d[2]);
    };
    if (d1 != d2)
      fail("second_dataset: its grid " + grid(d2) + " is not the dataset's " + grid(d1) +
           " (the two are sampled at the same points)");
    for (int ax = 0; ax < 3; ++ax)
      if (std::abs(s1[static_cast<std::size_t>(ax)] - sp2[static_cast<std::size_t>(ax)]) >
          1e-6 * std::abs(s1[static_cast<std::size_t>(ax)]))
        fail("second_dataset: its spacing differs from the dataset's on the " + std::string(1, char('x' + ax)) +
             " axis");
  }
  if ((c.by == ColorBy::mean_curvature || c.by == ColorBy::gaussian_curvature) && tree.degree() < 2)
    fail("color_by " + to_string(c.by) +
         " needs a degree 2 or 3 field: a tri-linear field's gradient jumps at every cell face and its second "
         "derivatives along the axes are zero, so its isosurfaces have no curvature to show");
}

}  // namespace iso
