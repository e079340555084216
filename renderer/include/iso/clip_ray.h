#pragma once
/// \file clip_ray.h
/// The per-ray side of clip planes and the crop box (look_inside.h): each ray's interval is cut to the kept
/// half-spaces before any traversal, so what is clipped away costs nothing. The kept region (the domain box ∩
/// the crop box ∩ every plane's half-space) is convex, so a ray keeps one interval, whose entry tells whether a
/// cap may be drawn there and with which normal. World space throughout: the ray parameter is world distance
/// in every level's cell coordinates too (raycast.h's level_ray), so the interval applies unchanged.

#include "iso/camera.h"
#include "iso/hd.h"
#include "iso/vec.h"

namespace iso {

constexpr int kClipPlaneSlots = 6;  ///< look_inside.h's kMaxClipPlanes (pixel_kernel_setup.cpp checks)

/// A frame's planes (unit normals, keeping n·x ≤ offset) and crop box, in world units.
template <class T>
struct ClipParams {
  int planes = 0;
  T normal[kClipPlaneSlots][3] = {};
  T offset[kClipPlaneSlots] = {};
  bool cap[kClipPlaneSlots] = {};
  bool crop = false;
  bool crop_cap = false;
  T crop_lo[3] = {T(0), T(0), T(0)}, crop_hi[3] = {T(0), T(0), T(0)};

  ISO_HD_INLINE bool active() const { return planes > 0 || crop; }
};

/// Where a clipped ray's interval begins: through a capped plane or crop face (cap, with that face's outward
/// normal), or elsewhere (the domain box, the eye).
template <class T>
struct ClipEntry {
  bool cap = false;
  Vec3<T> normal{T(0), T(0), T(0)};
};

/// Cuts [t0, t1] (world distance along `ray`, already clipped to the domain box) to the kept region; false when
/// nothing is left. A constraint that moves the entry forward records it in `entry`; ties keep the earlier one
/// (the domain box first), so a crop box equal to the domain changes nothing.
template <class T>
ISO_HD_INLINE bool clip_interval(const ClipParams<T>& c, const Ray<T>& ray, T& t0, T& t1, ClipEntry<T>& entry) {
  if (c.crop) {
    for (int ax = 0; ax < 3; ++ax) {
      const T o = ray.origin[ax], d = ray.dir[ax];
      if (d == T(0)) {
        if (o < c.crop_lo[ax] || o > c.crop_hi[ax]) return false;
        continue;
      }
      const T inv = T(1) / d;
      const T a = (c.crop_lo[ax] - o) * inv, b = (c.crop_hi[ax] - o) * inv;
      const T near = a < b ? a : b, far = a < b ? b : a;
      if (near > t0) {
        t0 = near;
        entry.cap = c.crop_cap;
        entry.normal = Vec3<T>{T(0), T(0), T(0)};
        entry.normal[ax] = d > T(0) ? T(-1) : T(1);  // the face the ray enters through faces it
      }
      t1 = far < t1 ? far : t1;
    }
  }
  for (int i = 0; i < c.planes; ++i) {
    const Vec3<T> n{c.normal[i][0], c.normal[i][1], c.normal[i][2]};
    const T nd = dot(n, ray.dir);
    const T gap = c.offset[i] - dot(n, ray.origin);  // ≥ 0: the origin is on the kept side
    if (nd == T(0)) {
      if (gap < T(0)) return false;
      continue;
    }
    const T s = gap / nd;
    if (nd > T(0)) {
      t1 = s < t1 ? s : t1;  // heading out of the kept side: it ends there
    } else if (s > t0) {
      t0 = s;  // heading into the kept side: it begins there
      entry.cap = c.cap[i];
      entry.normal = n;
    }
  }
  return t0 <= t1;
}

}  // namespace iso
