// Picking: one ray in double precision, at the level the frame used for that pixel's tile.
#include "iso/pick.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "iso/cpu_renderer.h"
#include "iso/pixel_kernel_setup.h"
#include "iso/raycast.h"

namespace iso {
namespace {

template <int D>
TraceResult<double> trace_pixel(const RenderTree& tree, const FrameRequest& r, int level, int px, int py) {
  const CameraFrame<double> frame = make_frame<double>(r.camera);
  TraceParams<double> params;
  params.isos.count = static_cast<int>(r.isos.size());
  for (int i = 0; i < params.isos.count; ++i) {
    params.isos.value[i] = r.isos[static_cast<std::size_t>(i)].value;
    // Opaque styles: the pick reports the first surface along the ray whatever its opacity.
    params.style[i].opacity = 1.0;
  }
  params.method = RootMethod::bernstein;
  params.cull = true;
  const auto sp = tree.spacing();
  const auto dims = tree.dims();
  params.spacing = Vec3<double>{sp[0], sp[1], sp[2]};
  params.domain_hi = Vec3<double>{double(dims[0] - 1), double(dims[1] - 1), double(dims[2] - 1)};
  set_look_inside(params, tree, r);
  const LevelView view = tree.view(level);
  return trace_ray<double, D>(view, params, pixel_ray(frame, double(px), double(py)));
}

/// Mean and Gaussian curvature of the level set through `voxel` (level-0 index space) of level `level`, in
/// world units, by the per-ray code's own Hessian and curvature formulas.
template <int D>
bool curvature_at(const RenderTree& tree, int level, const std::array<double, 3>& voxel, bool inside_below,
                  double& mean, double& gaussian) {
  const LevelView v = tree.view(level);
  double q[3], u[3];
  int cell[3];
  for (int ax = 0; ax < 3; ++ax) q[ax] = (voxel[static_cast<std::size_t>(ax)] - v.cell_lo[ax]) / v.h;
  locate_cell<double>(q, v.ncells, cell, u);
  double c[(D + 1) * (D + 1) * (D + 1)];
  gather_cell<double, D>(v, cell[0], cell[1], cell[2], c);
  const auto sp = tree.spacing();
  const double inv_scale[3] = {1.0 / (v.h * sp[0]), 1.0 / (v.h * sp[1]), 1.0 / (v.h * sp[2])};
  return cell_curvature<double, D>(c, u, inv_scale, inside_below, mean, gaussian);
}

}  // namespace

PickHit pick_pixel(const RenderTree& tree, const FrameRequest& r, int px, int py) {
  validate_request(r, tree);
  if (px < 0 || py < 0 || px >= r.camera.width || py >= r.camera.height)
    throw std::invalid_argument("pixel (" + std::to_string(px) + ", " + std::to_string(py) + ") is outside the " +
                                std::to_string(r.camera.width) + "x" + std::to_string(r.camera.height) + " image");
  PickHit out;
  int level = r.level;
  if (level == kAutoLevel) {
    // The frame chose per tile from the nearest box entry; the ray's own entry is close to that choice.
    const CameraFrame<double> frame = make_frame<double>(r.camera);
    const Ray<double> ray = pixel_ray(frame, double(px), double(py));
    const auto sp = tree.spacing();
    const auto dims = tree.dims();
    const Vec3<double> hi{(dims[0] - 1) * sp[0], (dims[1] - 1) * sp[1], (dims[2] - 1) * sp[2]};
    double ta = 0, tb = 0;
    const bool inside = slab(make_cell_ray(ray.origin, ray.dir), Vec3<double>{0, 0, 0}, hi, 0.0,
                             std::numeric_limits<double>::infinity(), ta, tb);
    level = inside ? CpuRenderer::auto_level(tree, r, ta) : 0;
  }
  out.level = level;
  TraceResult<double> res;
  switch (tree.degree()) {
    case 1: res = trace_pixel<1>(tree, r, level, px, py); break;
    case 2: res = trace_pixel<2>(tree, r, level, px, py); break;
    default: res = trace_pixel<3>(tree, r, level, px, py); break;
  }
  if (!res.hit) return out;
  const CameraFrame<double> frame = make_frame<double>(r.camera);
  const Ray<double> ray = pixel_ray(frame, double(px), double(py));
  const auto sp = tree.spacing();
  out.hit = true;
  out.depth = res.depth;
  for (int a = 0; a < 3; ++a) {
    out.world[static_cast<std::size_t>(a)] = ray.origin[a] + res.depth * ray.dir[a];
    out.voxel[static_cast<std::size_t>(a)] = out.world[static_cast<std::size_t>(a)] / sp[static_cast<std::size_t>(a)];
  }
  out.normal = {res.normal.x, res.normal.y, res.normal.z};
  out.cap = res.first_cap;
  // The domain clip keeps the hit inside [0, n−1]; clamp rounding so evaluate stays in range.
  const auto dims = tree.dims();
  for (int a = 0; a < 3; ++a)
    out.voxel[static_cast<std::size_t>(a)] = std::clamp(out.voxel[static_cast<std::size_t>(a)], 0.0, double(dims[static_cast<std::size_t>(a)] - 1));
  out.value = tree.evaluate(level, out.voxel[0], out.voxel[1], out.voxel[2]);
  if (r.second_tree) {
    out.has_second = true;
    out.second_value = r.second_tree->evaluate(0, out.voxel[0], out.voxel[1], out.voxel[2]);
  }
  if (out.cap) return out;  // a cut through the solid: its value is the field's, no isosurface's
  const bool below = r.inside == Inside::below;
  if (tree.degree() == 2)
    out.has_curvature = curvature_at<2>(tree, level, out.voxel, below, out.mean_curvature, out.gaussian_curvature);
  else if (tree.degree() == 3)
    out.has_curvature = curvature_at<3>(tree, level, out.voxel, below, out.mean_curvature, out.gaussian_curvature);
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < r.isos.size(); ++i) {
    const double d = std::abs(r.isos[i].value - out.value);
    if (d < best) {
      best = d;
      out.surface = static_cast<int>(i);
    }
  }
  return out;
}

}  // namespace iso
