// FrameRequest → PixelKernel: the camera frames, the surfaces and their styles, the root finder, the world box
// and the auto-LOD inputs, once per frame.
#include "iso/pixel_kernel_setup.h"

#include <algorithm>
#include <cmath>

namespace iso {
namespace {
constexpr double kPi = 3.14159265358979323846;
}

LodParams make_lod_params(const RenderTree& tree, const FrameRequest& r) {
  const Camera& c = r.camera;
  const auto sp = tree.spacing();
  LodParams p;
  p.orthographic = c.orthographic;
  p.ortho_height = c.ortho_height;
  p.two_tan_half = 2.0 * std::tan(c.fovy_deg * kPi / 360.0);
  p.height = c.height;
  p.bias = r.lod_bias;
  p.min_spacing = std::min({sp[0], sp[1], sp[2]});
  p.level_count = tree.level_count();
  return p;
}

static_assert(kClipPlaneSlots == kMaxClipPlanes, "clip_ray.h and look_inside.h disagree on the plane count");
static_assert(kColorSecond == static_cast<int>(ColorBy::second_dataset) &&
                  kMapCoolwarm == static_cast<int>(Colormap::coolwarm),
              "surface_color.h's indices follow look_inside.h's enums");

template <class T>
void set_look_inside(TraceParams<T>& params, const RenderTree& tree, const FrameRequest& r) {
  ClipParams<T>& c = params.clip;
  c.planes = static_cast<int>(r.clip.size());
  for (int i = 0; i < c.planes; ++i) {
    const ClipPlane& plane = r.clip[static_cast<std::size_t>(i)];
    // Unit normal in double, then rounded: offset is a distance along the unit normal (look_inside.h).
    const double len = std::hypot(plane.normal[0], plane.normal[1], plane.normal[2]);
    for (int ax = 0; ax < 3; ++ax) c.normal[i][ax] = static_cast<T>(plane.normal[static_cast<std::size_t>(ax)] / len);
    c.offset[i] = static_cast<T>(plane.offset);
    c.cap[i] = plane.cap;
  }
  c.crop = r.crop.enabled;
  c.crop_cap = r.crop.enabled && r.crop.cap;
  for (int ax = 0; ax < 3; ++ax) {
    c.crop_lo[ax] = static_cast<T>(r.crop.lo[static_cast<std::size_t>(ax)]);
    c.crop_hi[ax] = static_cast<T>(r.crop.hi[static_cast<std::size_t>(ax)]);
  }
  const ColorLegend legend = color_legend(tree, r);
  ColorParams<T>& k = params.color;
  k.by = static_cast<int>(legend.by);
  k.map = static_cast<int>(legend.map);
  k.lo = static_cast<T>(legend.lo);
  k.inv_range = static_cast<T>(1.0 / (legend.hi - legend.lo));
  k.cap_map = static_cast<int>(legend.cap_map);
  k.cap_lo = static_cast<T>(legend.cap_lo);
  k.cap_inv_range = static_cast<T>(1.0 / (legend.cap_hi - legend.cap_lo));
  k.inside_below = r.inside == Inside::below;
  if (r.second_tree) k.second = sample_view(r.second_tree->view(0));  // host memory: a GPU backend repoints it
}

SampleView sample_view(const LevelView& v) {
  SampleView s;
  s.coef = v.coef;
  s.coef16 = v.coef16;
  s.coef8 = v.coef8;
  s.q_lo = v.q_lo;
  s.q_step = v.q_step;
  for (int ax = 0; ax < 3; ++ax) {
    s.dims[ax] = v.dims[ax];
    s.ncells[ax] = v.ncells[ax];
    s.cell_lo[ax] = v.cell_lo[ax];
  }
  s.degree = v.degree;
  return s;
}

template void set_look_inside<float>(TraceParams<float>&, const RenderTree&, const FrameRequest&);
template void set_look_inside<double>(TraceParams<double>&, const RenderTree&, const FrameRequest&);

template <class T>
PixelKernel<T> make_pixel_kernel(const RenderTree& tree, const FrameRequest& r) {
  PixelKernel<T> k;
  k.camera = make_frame<T>(r.camera);
  k.camera_d = make_frame<double>(r.camera);
  TraceParams<T>& params = k.params;
  params.isos.count = static_cast<int>(r.isos.size());
  for (int i = 0; i < params.isos.count; ++i) {
    const IsoSurface& iso = r.isos[static_cast<std::size_t>(i)];
    params.isos.value[i] = static_cast<T>(iso.value);
    for (int ch = 0; ch < 3; ++ch) params.style[i].color[ch] = static_cast<T>(iso.color[static_cast<std::size_t>(ch)]);
    params.style[i].opacity = static_cast<T>(iso.opacity);
  }
  params.method = r.roots;
  params.cull = r.culling;
  const auto sp = tree.spacing();
  const auto dims = tree.dims();
  params.spacing = Vec3<T>{T(sp[0]), T(sp[1]), T(sp[2])};
  params.domain_hi = Vec3<T>{T(dims[0] - 1), T(dims[1] - 1), T(dims[2] - 1)};
  // The request counts the step in voxels of the finest spacing; the per-ray code works in world units.
  params.march_step = static_cast<T>(r.march_step_voxels * std::min({sp[0], sp[1], sp[2]}));
  set_look_inside(params, tree, r);
  k.level = r.level;
  k.lod = make_lod_params(tree, r);
  if (r.level == kAutoLevel && std::isfinite(r.lod_pixels) && tree.level_count() > 1) {
    // The error-bounded auto level's budget; +inf ("fastest") leaves it off: each tile's start level as it is.
    LodBudget<T>& b = params.lod;
    b.budget_px = static_cast<T>(r.lod_pixels);
    const Camera& c = r.camera;
    if (c.orthographic) b.pixel_world = static_cast<T>(c.ortho_height / c.height);
    else b.pixel_per_dist = static_cast<T>(k.lod.two_tan_half / c.height);
    b.forward = k.camera.f;
  }
  for (int ax = 0; ax < 3; ++ax) k.box_hi[ax] = (dims[ax] - 1) * sp[ax];
  k.width = r.camera.width;
  k.height = r.camera.height;
  return k;
}

template PixelKernel<float> make_pixel_kernel<float>(const RenderTree&, const FrameRequest&);
template PixelKernel<double> make_pixel_kernel<double>(const RenderTree&, const FrameRequest&);

}  // namespace iso
