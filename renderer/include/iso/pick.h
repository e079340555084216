#pragma once
/// \file pick.h
/// What lies under one pixel of a frame: the first hit of that pixel's ray, traced in double precision by the
/// same per-ray code as the frame, with the field value there and which isosurface it belongs to.

#include <array>

#include "iso/frame.h"
#include "iso/render_tree.h"

namespace iso {

struct PickHit {
  bool hit = false;
  double depth = 0;                ///< s along the ray, world units
  std::array<double, 3> world{};   ///< e + s·dir
  std::array<double, 3> voxel{};   ///< world / spacing (index space)
  std::array<double, 3> normal{};  ///< −∇F/|∇F|, world space
  double value = 0;                ///< F at the hit, at the level the ray was traced at
  int surface = -1;                ///< index into request.isos: the isovalue closest to `value` (−1 on a cap)
  int level = 0;
  /// The hit is a cap (look_inside.h): where a clip plane or the crop box cuts the solid; normal is the plane's.
  bool cap = false;
  /// Curvatures of the isosurface through the hit (world units⁻¹, positive on a convex solid: the sign follows
  /// FrameRequest::inside), from the spline's gradient and Hessian; computed for surface hits at degree 2 and 3.
  bool has_curvature = false;
  double mean_curvature = 0, gaussian_curvature = 0;
  /// The second dataset's field at the hit (level 0), when the request has one (FrameRequest::second_tree).
  bool has_second = false;
  double second_value = 0;
};

/// Traces the ray through pixel (px, py) (pixel centres at +0.5, as CONVENTIONS §4) of `request`'s image.
/// Throws std::invalid_argument for a bad request or a pixel outside the image.
PickHit pick_pixel(const RenderTree& tree, const FrameRequest& request, int px, int py);

}  // namespace iso
