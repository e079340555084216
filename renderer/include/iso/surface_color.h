#pragma once
/// \file surface_color.h
/// The per-ray side of colouring (look_inside.h): colour maps, the spline's Hessian in a cell, and the mean and
/// Gaussian curvature of the isosurface through a point from the field's gradient and Hessian (Kindlmann et
/// al., "Curvature-based transfer functions for direct volume rendering", 2003: the geometry tensor
/// G = −P H P / |∇f|, P = I − n nᵀ; its trace is κ₁ + κ₂ and its Frobenius norm √(κ₁² + κ₂²)).

#include <cmath>

#include "iso/bspline.h"
#include "iso/cell_poly.h"
#include "iso/hd.h"

namespace iso {

/// Colour-map indices (look_inside.h's Colormap, in order).
enum : int { kMapViridis = 0, kMapGrey = 1, kMapCoolwarm = 2 };
/// Colouring indices (look_inside.h's ColorBy, in order).
enum : int { kColorFixed = 0, kColorValue = 1, kColorMeanCurvature = 2, kColorGaussianCurvature = 3, kColorSecond = 4 };

/// A second dataset's level 0, sampled at hits (look_inside.h's FrameRequest::second_tree): its coefficients and
/// grid, on the device where the kernel runs (the CUDA backend points it at the resident copy).
struct SampleView {
  const float* coef = nullptr;  ///< or fixed point, as in LevelView
  const std::uint16_t* coef16 = nullptr;
  const std::uint8_t* coef8 = nullptr;
  float q_lo = 0, q_step = 0;
  int dims[3] = {0, 0, 0};
  int ncells[3] = {0, 0, 0};
  double cell_lo[3] = {0, 0, 0};
  int degree = 0;  ///< 0: none
};

/// The field of `s` at level-0 index-space point p (clamped into its domain's cells, as the per-ray code's own).
template <class T, int D>
ISO_HD_INLINE T sample_field_degree(const SampleView& s, const T* p) {
  T q[3], u[3];
  int cell[3];
  for (int ax = 0; ax < 3; ++ax) q[ax] = p[ax] - T(s.cell_lo[ax]);  // level 0: h = 1
  locate_cell<T>(q, s.ncells, cell, u);
  T c[(D + 1) * (D + 1) * (D + 1)];
  gather_grid_cell<T, D>(s, cell[0], cell[1], cell[2], c);
  return cell_value<T, D>(c, u);
}

/// sample_field_degree at the second dataset's own degree.
template <class T>
ISO_HD_INLINE T sample_field(const SampleView& s, const T* p) {
  if (s.degree == 1) return sample_field_degree<T, 1>(s, p);
  if (s.degree == 2) return sample_field_degree<T, 2>(s, p);
  return sample_field_degree<T, 3>(s, p);
}

/// sample_field kept out of line (ISO_HD_COLD): for callers on the hot path of every ray (a cap), whose
/// registers it would otherwise add to on the device.
template <class T>
ISO_HD_COLD T sample_field_out_of_line(const SampleView& s, const T* p) {
  return sample_field<T>(s, p);
}

/// What the colouring of a frame needs per hit.
template <class T>
struct ColorParams {
  int by = kColorFixed;
  int map = kMapViridis;
  T lo = T(0), inv_range = T(1);      ///< x ↦ (x − lo)·inv_range ∈ [0, 1] along the map
  int cap_map = kMapGrey;
  T cap_lo = T(0), cap_inv_range = T(1);
  bool inside_below = false;          ///< the solid is where the field is below the isovalue
  SampleView second;                  ///< kColorSecond: the field the colours show
};

/// Stop i of a map (viridis: 0..10, cool-warm: 0..4). A switch of constants rather than a table: a local
/// array in device code lives on the thread's stack (ptxas counted 3304 B against the 3200 B budget with
/// tables), where constants stay immediates.
ISO_HD_INLINE void colormap_stop(bool coolwarm, int i, float* c) {
  auto set = [c](float r, float g, float b) {
    c[0] = r;
    c[1] = g;
    c[2] = b;
  };
  if (coolwarm) {
    switch (i) {
      case 0: set(0.230f, 0.299f, 0.754f); return;
      case 1: set(0.552f, 0.690f, 0.996f); return;
      case 2: set(0.865f, 0.865f, 0.865f); return;
      case 3: set(0.956f, 0.604f, 0.486f); return;
      default: set(0.706f, 0.016f, 0.150f); return;
    }
  }
  switch (i) {
    case 0: set(0.267f, 0.005f, 0.329f); return;
    case 1: set(0.283f, 0.141f, 0.458f); return;
    case 2: set(0.254f, 0.265f, 0.530f); return;
    case 3: set(0.208f, 0.372f, 0.553f); return;
    case 4: set(0.165f, 0.471f, 0.558f); return;
    case 5: set(0.128f, 0.567f, 0.551f); return;
    case 6: set(0.135f, 0.659f, 0.518f); return;
    case 7: set(0.267f, 0.749f, 0.441f); return;
    case 8: set(0.478f, 0.821f, 0.318f); return;
    case 9: set(0.741f, 0.873f, 0.150f); return;
    default: set(0.993f, 0.906f, 0.144f); return;
  }
}

/// The colour of map `map` at x ∈ [0, 1] (clamped; NaN as 0): piecewise linear through the maps' published
/// stops (matplotlib's viridis at tenths; Moreland's cool-warm at quarters; a linear grey ramp).
template <class T>
ISO_HD_INLINE void colormap_rgb(int map, T x, T* rgb) {
  x = x > T(0) ? (x < T(1) ? x : T(1)) : T(0);
  if (map == kMapGrey) {
    rgb[0] = rgb[1] = rgb[2] = T(0.08) + T(0.92) * x;  // not pure black: a shaded cap stays readable
    return;
  }
  const bool cw = map == kMapCoolwarm;
  const int segments = cw ? 4 : 10;
  const T f = x * T(segments);
  int i = static_cast<int>(f);
  i = i >= segments ? segments - 1 : i;
  const T w = f - T(i);
  float a[3], b[3];
  colormap_stop(cw, i, a);
  colormap_stop(cw, i + 1, b);
  for (int ch = 0; ch < 3; ++ch) rgb[ch] = T(a[ch]) + w * (T(b[ch]) - T(a[ch]));
}

/// Second derivatives d²w[0..d]/du² of the basis at u (zero for degree 1: a tri-linear cell is linear along
/// each axis).
template <class T>
ISO_HD_INLINE void bspline_second_derivatives(int degree, T u, T* d2w) {
  if (degree == 1) {
    d2w[0] = d2w[1] = T(0);
  } else if (degree == 2) {
    d2w[0] = T(1);
    d2w[1] = T(-2);
    d2w[2] = T(1);
  } else {
    d2w[0] = T(1) - u;
    d2w[1] = T(3) * u - T(2);
    d2w[2] = T(1) - T(3) * u;
    d2w[3] = u;
  }
}

/// The Hessian of a gathered cell at local coordinates u (local units; divide by h² for index space), as
/// H = {xx, yy, zz, xy, xz, yz}.
template <class T, int D>
ISO_HD_INLINE void cell_hessian(const T* c, const T* u, T* H) {
  T w[3][D + 1], dw[3][D + 1], d2w[3][D + 1];
  for (int ax = 0; ax < 3; ++ax) {
    bspline_weights<T>(D, u[ax], w[ax]);
    bspline_derivatives<T>(D, u[ax], dw[ax]);
    bspline_second_derivatives<T>(D, u[ax], d2w[ax]);
  }
  T xx = 0, yy = 0, zz = 0, xy = 0, xz = 0, yz = 0;
  int n = 0;
  for (int cz = 0; cz <= D; ++cz) {
    T pxx = 0, pyy = 0, pzz = 0, pxy = 0, pxz = 0, pyz = 0;  // summed over y, still to weigh by z
    for (int cy = 0; cy <= D; ++cy) {
      T sv = 0, sd = 0, s2 = 0;
      for (int cx = 0; cx <= D; ++cx, ++n) {
        sv += c[n] * w[0][cx];
        sd += c[n] * dw[0][cx];
        s2 += c[n] * d2w[0][cx];
      }
      pxx += s2 * w[1][cy];
      pxy += sd * dw[1][cy];
      pxz += sd * w[1][cy];
      pyy += sv * d2w[1][cy];
      pyz += sv * dw[1][cy];
      pzz += sv * w[1][cy];
    }
    xx += pxx * w[2][cz];
    xy += pxy * w[2][cz];
    xz += pxz * dw[2][cz];
    yy += pyy * w[2][cz];
    yz += pyz * dw[2][cz];
    zz += pzz * d2w[2][cz];
  }
  H[0] = xx;
  H[1] = yy;
  H[2] = zz;
  H[3] = xy;
  H[4] = xz;
  H[5] = yz;
}

/// Mean and Gaussian curvature of the level set through a point with world gradient g and world Hessian
/// H = {xx, yy, zz, xy, xz, yz}, positive on a solid that is convex there when the solid is where the field is
/// above the isovalue (negate `mean` for a solid below it; Gaussian curvature does not change). False where the
/// gradient vanishes (no surface normal).
template <class T>
ISO_HD_INLINE bool level_set_curvature(const T* g, const T* H, T& mean, T& gaussian) {
  const T g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
  if (!(g2 > T(0))) return false;
  const T inv_len = T(1) / std::sqrt(g2);
  const T n[3] = {g[0] * inv_len, g[1] * inv_len, g[2] * inv_len};
  // Hn, nᵀHn, tr H and ‖H‖²: tr(PHP) = tr H − nᵀHn and ‖PHP‖² = ‖H‖² − 2‖Hn‖² + (nᵀHn)² (P is a projector).
  const T hn[3] = {H[0] * n[0] + H[3] * n[1] + H[4] * n[2], H[3] * n[0] + H[1] * n[1] + H[5] * n[2],
                   H[4] * n[0] + H[5] * n[1] + H[2] * n[2]};
  const T nhn = n[0] * hn[0] + n[1] * hn[1] + n[2] * hn[2];
  const T trace = H[0] + H[1] + H[2] - nhn;
  const T h_norm2 = H[0] * H[0] + H[1] * H[1] + H[2] * H[2] + T(2) * (H[3] * H[3] + H[4] * H[4] + H[5] * H[5]);
  const T frob2 = h_norm2 - T(2) * (hn[0] * hn[0] + hn[1] * hn[1] + hn[2] * hn[2]) + nhn * nhn;
  // G = −PHP/|g|: κ₁ + κ₂ = −trace/|g|, κ₁² + κ₂² = frob2/|g|², so κ₁κ₂ = ((κ₁+κ₂)² − (κ₁²+κ₂²))/2.
  const T sum = -trace * inv_len;
  mean = T(0.5) * sum;
  gaussian = T(0.5) * (sum * sum - frob2 * inv_len * inv_len);
  return true;
}

/// Mean and Gaussian curvature, in world units, of the level set through local point u of a gathered degree-D
/// cell whose local unit is `scale[a]` world units along axis a (h·spacing[a]), positive on a convex solid on the
/// `inside_below` side. False where the gradient vanishes. The per-ray colouring and the pick both use it.
template <class T, int D>
ISO_HD_INLINE bool cell_curvature(const T* c, const T* u, const T* inv_scale, bool inside_below, T& mean,
                                  T& gaussian) {
  T g[3], H[6];
  cell_gradient<T, D>(c, u, g);
  cell_hessian<T, D>(c, u, H);
  for (int a = 0; a < 3; ++a) g[a] *= inv_scale[a];
  H[0] *= inv_scale[0] * inv_scale[0];
  H[1] *= inv_scale[1] * inv_scale[1];
  H[2] *= inv_scale[2] * inv_scale[2];
  H[3] *= inv_scale[0] * inv_scale[1];
  H[4] *= inv_scale[0] * inv_scale[2];
  H[5] *= inv_scale[1] * inv_scale[2];
  if (!level_set_curvature<T>(g, H, mean, gaussian)) return false;
  if (inside_below) mean = -mean;
  return true;
}

}  // namespace iso
