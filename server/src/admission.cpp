// Frame cost estimates and the refusal's wording (admission.h).
#include "iso/server/admission.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace iso::server {

FrameCost estimate_frame_cost(const FrameRequest& r, const std::array<int, 3>& dims, int levels) {
  FrameCost c;
  c.pixels = double(r.camera.width) * double(r.camera.height);
  double diag = 0;
  for (int d : dims) diag += double(std::max(1, d - 1)) * double(std::max(1, d - 1));
  diag = std::sqrt(diag);  // voxels along the longest ray through the box
  if (r.roots == RootMethod::march) {
    c.samples_per_ray = diag / std::max(r.march_step_voxels, kMinServedMarchStepVoxels);
    c.field = "march_step";
  } else if (!r.culling) {
    c.samples_per_ray = diag;
    c.field = "culling";
  } else {
    c.samples_per_ray = 1;
    c.field = "width";
  }
  c.precision_factor = r.precision == Precision::f64 ? 2.0 : 1.0;
  if (r.level == kAutoLevel && std::isfinite(r.lod_pixels) && levels > 1) {
    const double added = std::clamp(std::ceil(std::log2(std::max(r.lod_bias, 1.0))), 0.0, double(levels - 1));
    c.lod_factor = 1.0 + 3.0 * added;
  }
  c.total = c.pixels * c.samples_per_ray * c.precision_factor * c.lod_factor;
  return c;
}

std::string describe_refusal(const FrameRequest& r, const FrameCost& c, double limit) {
  char lod_text[96] = "";
  if (c.lod_factor > 1) std::snprintf(lod_text, sizeof(lod_text), " x %.0f for the auto level's refinements (lod_bias)", c.lod_factor);
  char text[640];
  std::snprintf(text, sizeof(text),
                "estimated cost %.3g (%dx%d pixels x %.0f samples per ray%s%s) is over --max-frame-cost %.3g: ask for "
                "fewer pixels%s%s",
                c.total, r.camera.width, r.camera.height, c.samples_per_ray,
                c.precision_factor > 1 ? " x 2 for double" : "",
                lod_text, limit,
                r.roots == RootMethod::march ? ", a coarser march_step or the bernstein finder" : "",
                !r.culling ? ", culling on" : "");
  return text;
}

}  // namespace iso::server
