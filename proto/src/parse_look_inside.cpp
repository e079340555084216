// Parsing a render request's clip planes, crop box, inside side, colouring and second dataset (protocol.md
// "Looking inside").
// The same rigour as the other fields: every bad value is a ProtocolError naming its JSON path. Unlike the top
// level, the clip and crop objects refuse unknown keys: a misspelt "ofset" would otherwise mean offset 0, a cut
// through the world origin that looks plausible and is wrong.
#include <cmath>
#include <stdexcept>
#include <string>

#include "reader.h"

namespace iso::proto::detail {
namespace {

/// The axis form's names: "x" keeps x ≤ position (normal +x), "-x" keeps x ≥ position (normal −x).
bool axis_normal(const std::string& axis, std::array<double, 3>& normal) {
  const bool negative = !axis.empty() && axis[0] == '-';
  const std::string a = negative ? axis.substr(1) : axis;
  if (a.size() != 1 || a[0] < 'x' || a[0] > 'z') return false;
  normal = {0, 0, 0};
  normal[static_cast<std::size_t>(a[0] - 'x')] = negative ? -1.0 : 1.0;
  return true;
}

ClipPlane read_plane(const json& e, Reader& r, const std::string& p) {
  if (!e.is_object())
    r.fail(p, "must be an object: {\"normal\":[x,y,z],\"offset\":d} or {\"axis\":\"x\",\"position\":p}");
  r.only_keys(e, p, {"normal", "offset", "axis", "position", "cap"});
  const json* normal = Reader::find(e, "normal");
  const json* offset = Reader::find(e, "offset");
  const json* axis = Reader::find(e, "axis");
  const json* position = Reader::find(e, "position");
  ClipPlane plane;
  if ((normal || offset) && (axis || position)) {
    // Named after the axis-form key: the plane form was given too, so that one is the extra.
    r.fail(p + (axis ? ".axis" : ".position"),
           "cannot be combined with \"normal\"/\"offset\" in one plane: give one form or the other");
  }
  if (axis || position) {
    if (!axis) r.fail(p + ".axis", "is required with \"position\" (\"x\", \"y\", \"z\", \"-x\", \"-y\" or \"-z\")");
    if (!position) r.fail(p + ".position", "is required with \"axis\"");
    const std::string a = r.string(*axis, p + ".axis");
    if (!axis_normal(a, plane.normal))
      r.fail(p + ".axis", "unknown axis \"" + a.substr(0, 20) + "\" (x, y, z, -x, -y, -z)");
    const double pos = r.number(*position, p + ".position");
    // n̂·x ≤ offset: "x" keeps x ≤ p (offset p); "-x" keeps −x ≤ −p, i.e. x ≥ p.
    plane.offset = a[0] == '-' ? -pos : pos;
  } else {
    if (!normal) r.fail(p + ".normal", "is required (or give \"axis\" and \"position\")");
    if (!offset) r.fail(p + ".offset", "is required with \"normal\"");
    const Vec3<double> n = r.vec3(*normal, p + ".normal");
    const double len = std::hypot(n.x, n.y, n.z);
    if (!std::isfinite(len)) r.fail(p + ".normal", "is too large (its length overflows)");
    // The renderer's threshold (look_inside.cpp): a shorter normal is a mistake, and 1/|n| would amplify noise.
    if (!(len >= 1e-12)) r.fail(p + ".normal", "must not be the zero vector");
    plane.normal = {n.x, n.y, n.z};
    plane.offset = r.number(*offset, p + ".offset");
  }
  if (const json* c = Reader::find(e, "cap")) plane.cap = r.boolean(*c, p + ".cap");
  return plane;
}

void read_clip(const json& o, Reader& r, std::vector<ClipPlane>& clip) {
  clip.clear();
  const json* v = Reader::find(o, "clip");
  if (!v) return;
  if (!v->is_array()) r.fail("clip", "must be an array of plane objects");
  if (v->size() > static_cast<std::size_t>(kMaxClipPlanes))
    r.fail("clip", "at most " + std::to_string(kMaxClipPlanes) + " planes, not " + std::to_string(v->size()));
  for (std::size_t i = 0; i < v->size(); ++i) clip.push_back(read_plane((*v)[i], r, "clip[" + std::to_string(i) + "]"));
}

void read_crop(const json& o, Reader& r, CropBox& crop) {
  crop = CropBox{};
  const json* v = Reader::find(o, "crop");
  if (!v) return;
  if (!v->is_object()) r.fail("crop", "must be an object {\"min\":[x,y,z],\"max\":[x,y,z],\"cap\":true}");
  r.only_keys(*v, "crop", {"min", "max", "cap"});
  const json* lo = Reader::find(*v, "min");
  const json* hi = Reader::find(*v, "max");
  if (!lo) r.fail("crop.min", "is required");
  if (!hi) r.fail("crop.max", "is required");
  const Vec3<double> a = r.vec3(*lo, "crop.min"), b = r.vec3(*hi, "crop.max");
  crop.lo = {a.x, a.y, a.z};
  crop.hi = {b.x, b.y, b.z};
  for (std::size_t ax = 0; ax < 3; ++ax)
    if (crop.hi[ax] < crop.lo[ax])
      r.fail("crop.max[" + std::to_string(ax) + "]",
             "must be at least crop.min[" + std::to_string(ax) + "] (" + Reader::fmt(crop.lo[ax]) + ")");
  if (const json* c = Reader::find(*v, "cap")) crop.cap = r.boolean(*c, "crop.cap");
  crop.enabled = true;
}

/// One of the renderer's names (look_inside.h parsers), its refusal naming the field.
template <class T>
T read_name(const json& v, Reader& r, const char* field, T (*parse)(const std::string&)) {
  const std::string s = r.string(v, field);
  try {
    return parse(s);
  } catch (const std::invalid_argument& e) {
    r.fail(field, e.what());
  }
}

void read_coloring(const json& o, Reader& r, int degree, Coloring& c) {
  c = Coloring{};
  if (const json* v = Reader::find(o, "color_by")) c.by = read_name(*v, r, "color_by", parse_color_by);
  if ((c.by == ColorBy::mean_curvature || c.by == ColorBy::gaussian_curvature) && degree < 2)
    r.fail("color_by", to_string(c.by) + " needs degree 2 or 3, not " + std::to_string(degree) +
                           ": a tri-linear field's gradient jumps at every cell face and its second derivatives along "
                           "the axes are zero, so its isosurfaces have no curvature to show");
  c.map = default_colormap(c.by);
  if (const json* v = Reader::find(o, "colormap")) c.map = read_name(*v, r, "colormap", parse_colormap);
  if (const json* v = Reader::find(o, "color_range")) {
    if (!v->is_array() || v->size() != 2) r.fail("color_range", "must be an array of 2 numbers [low, high]");
    c.lo = r.number((*v)[0], "color_range[0]");
    c.hi = r.number((*v)[1], "color_range[1]");
    if (!(c.lo < c.hi)) r.fail("color_range[1]", "must be greater than color_range[0] (" + Reader::fmt(c.lo) + ")");
    c.auto_range = false;
  }
}

/// `second_dataset`: a name only here (the server resolves it to a tree, and the renderer checks its grid). Named
/// like `dataset`, by the same rule; required by color_by second_dataset, which would otherwise have nothing to
/// show and be refused only once the frame reached the renderer.
void read_second_dataset(const json& o, Reader& r, RenderRequest& q) {
  q.second_dataset.clear();
  if (const json* v = Reader::find(o, "second_dataset")) {
    q.second_dataset = r.string(*v, "second_dataset");
    if (!is_valid_dataset_name(q.second_dataset))
      r.fail("second_dataset", "must be 1..64 characters of A-Z a-z 0-9 _ . - (not starting with '.', no '..')");
  }
  if (q.frame.color.by == ColorBy::second_dataset && q.second_dataset.empty())
    r.fail("second_dataset", "is required with color_by \"second_dataset\": the name of a dataset on the same grid");
}

}  // namespace

void read_look_inside(const json& o, Reader& r, RenderRequest& q) {
  FrameRequest& f = q.frame;
  read_clip(o, r, f.clip);
  read_crop(o, r, f.crop);
  f.inside = Inside::above;
  if (const json* v = Reader::find(o, "inside")) f.inside = read_name(*v, r, "inside", parse_inside);
  read_coloring(o, r, q.degree, f.color);
  read_second_dataset(o, r, q);
}

}  // namespace iso::proto::detail
