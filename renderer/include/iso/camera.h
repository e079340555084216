#pragma once
/// \file camera.h
/// The pinhole and orthographic cameras of CONVENTIONS §4, shared by the CPU and GPU backends.

#include <cmath>

#include "iso/hd.h"
#include "iso/vec.h"

namespace iso {

/// A camera in world space. Pixel (px, py) has py = 0 at the top of the image.
struct Camera {
  Vec3<double> eye{0, 0, 0}, target{0, 0, -1}, up{0, 1, 0};
  double fovy_deg = 40.0;      ///< vertical field of view (perspective)
  bool orthographic = false;
  double ortho_height = 1.0;   ///< world units spanned by the image height (orthographic)
  int width = 800, height = 600;
};

/// The orthonormal frame of a camera, precomputed once per frame, in the precision T of the ray code.
template <class T>
struct CameraFrame {
  Vec3<T> eye, f, r, u;
  T tan_half = 0, aspect = 1, ortho_half_h = 0;
  bool orthographic = false;
  int width = 1, height = 1;
};

/// f = normalize(t − e), r = normalize(f × u), u' = r × f (CONVENTIONS §4). Computed in double, stored in T.
template <class T>
inline CameraFrame<T> make_frame(const Camera& c) {
  Vec3<double> f = normalize(c.target - c.eye);
  Vec3<double> r = normalize(cross(f, c.up));
  Vec3<double> u = cross(r, f);
  CameraFrame<T> fr;
  fr.eye = cast<T>(c.eye);
  fr.f = cast<T>(f);
  fr.r = cast<T>(r);
  fr.u = cast<T>(u);
  fr.tan_half = static_cast<T>(std::tan(c.fovy_deg * 0.5 * 3.14159265358979323846 / 180.0));
  fr.aspect = static_cast<T>(static_cast<double>(c.width) / static_cast<double>(c.height));
  fr.ortho_half_h = static_cast<T>(0.5 * c.ortho_height);
  fr.orthographic = c.orthographic;
  fr.width = c.width;
  fr.height = c.height;
  return fr;
}

/// A world-space ray p(s) = origin + s·dir with |dir| = 1.
template <class T>
struct Ray {
  Vec3<T> origin, dir;
};

/// The ray through pixel centre (px + ½, py + ½), exactly as CONVENTIONS §4 writes it.
template <class T>
ISO_HD_INLINE Ray<T> pixel_ray(const CameraFrame<T>& fr, T px, T py) {
  T a = (T(2) * (px + T(0.5)) / T(fr.width) - T(1));
  T b = (T(1) - T(2) * (py + T(0.5)) / T(fr.height));
  Ray<T> ray;
  if (fr.orthographic) {
    // Parallel rays from the image plane through the eye: offsets in world units.
    T half_h = fr.ortho_half_h;
    ray.origin = fr.eye + fr.r * (a * half_h * fr.aspect) + fr.u * (b * half_h);
    ray.dir = fr.f;
  } else {
    a *= fr.tan_half * fr.aspect;
    b *= fr.tan_half;
    ray.origin = fr.eye;
    ray.dir = normalize(fr.f + fr.r * a + fr.u * b);
  }
  return ray;
}

}  // namespace iso
