#pragma once
/// \file cell_poly.h
/// One cell of a level: gathering its (d+1)³ coefficients, evaluating the field and its gradient, and the
/// univariate polynomial of degree 3d along a ray segment, in Bernstein form. All in the cell's local coordinates
/// u ∈ [0,1]³, never global ones: that is what keeps float32 accurate (the seed paper's artefacts came from
/// global coordinates).

#include "iso/bspline.h"
#include "iso/hd.h"
#include "iso/level_view.h"

namespace iso {

/// Copies the (D+1)³ coefficients of cell (i, j, k) into c, a fastest: c[a + (D+1)(b + (D+1)c)].
template <class T, int D>
ISO_HD_INLINE void gather_cell(const LevelView& v, int i, int j, int k, T* c) {
  const long sx = 1, sy = v.dims[0], sz = static_cast<long>(v.dims[0]) * v.dims[1];
  const float* base = v.coef + i * sx + j * sy + k * sz;
  int n = 0;
  for (int cz = 0; cz <= D; ++cz)
    for (int cy = 0; cy <= D; ++cy) {
      const float* row = base + cy * sy + cz * sz;
      for (int cx = 0; cx <= D; ++cx) c[n++] = static_cast<T>(row[cx]);
    }
}

/// Min and max of the gathered coefficients: a conservative range of the field over the cell (convex hull).
template <class T, int D>
ISO_HD_INLINE void coefficient_range(const T* c, T& lo, T& hi) {
  lo = c[0];
  hi = c[0];
  for (int n = 1; n < (D + 1) * (D + 1) * (D + 1); ++n) {
    lo = c[n] < lo ? c[n] : lo;
    hi = c[n] > hi ? c[n] : hi;
  }
}

/// Field value at local coordinates u of a gathered cell.
template <class T, int D>
ISO_HD_INLINE T cell_value(const T* c, const T* u) {
  T wx[D + 1], wy[D + 1], wz[D + 1];
  bspline_weights<T>(D, u[0], wx);
  bspline_weights<T>(D, u[1], wy);
  bspline_weights<T>(D, u[2], wz);
  T f = 0;
  int n = 0;
  for (int cz = 0; cz <= D; ++cz) {
    T fy = 0;
    for (int cy = 0; cy <= D; ++cy) {
      T fx = 0;
      for (int cx = 0; cx <= D; ++cx) fx += c[n++] * wx[cx];
      fy += fx * wy[cy];
    }
    f += fy * wz[cz];
  }
  return f;
}

/// Gradient with respect to the local coordinates u (divide by the level's h for index space).
template <class T, int D>
ISO_HD_INLINE void cell_gradient(const T* c, const T* u, T* g) {
  T w[3][D + 1], dw[3][D + 1];
  for (int ax = 0; ax < 3; ++ax) {
    bspline_weights<T>(D, u[ax], w[ax]);
    bspline_derivatives<T>(D, u[ax], dw[ax]);
  }
  T gx = 0, gy = 0, gz = 0;
  int n = 0;
  for (int cz = 0; cz <= D; ++cz) {
    T ax_v = 0, ax_d = 0, ay_d = 0;
    for (int cy = 0; cy <= D; ++cy) {
      T sv = 0, sd = 0;
      for (int cx = 0; cx <= D; ++cx, ++n) {
        sv += c[n] * w[0][cx];
        sd += c[n] * dw[0][cx];
      }
      ax_d += sd * w[1][cy];   // ∂x, still to weigh by z
      ay_d += sv * dw[1][cy];  // ∂y
      ax_v += sv * w[1][cy];   // value in x,y, for ∂z
    }
    gx += ax_d * w[2][cz];
    gy += ay_d * w[2][cz];
    gz += ax_v * dw[2][cz];
  }
  g[0] = gx;
  g[1] = gy;
  g[2] = gz;
}

/// Scaled Bernstein coefficients (of (1−s)^(D−q) s^q) of each basis function w_a(u(s)) along a segment on which
/// the local coordinate runs linearly from u0 to u1. Products of scaled Bernstein forms are plain convolutions.
template <class T, int D>
ISO_HD_INLINE void segment_basis(T u0, T u1, T out[D + 1][D + 1]) {
  const T v0 = T(1) - u0, v1 = T(1) - u1;
  T p[D + 1][D + 1];  // p[r] = u^r (1−u)^(D−r)
  for (int r = 0; r <= D; ++r) {
    T acc[D + 1];
    acc[0] = T(1);
    for (int q = 1; q <= D; ++q) acc[q] = T(0);
    int len = 1;
    for (int m = 0; m < D; ++m, ++len) {
      const T l0 = m < r ? u0 : v0, l1 = m < r ? u1 : v1;
      for (int q = len; q >= 1; --q) acc[q] = l0 * acc[q] + l1 * acc[q - 1];
      acc[0] = l0 * acc[0];
    }
    for (int q = 0; q <= D; ++q) p[r][q] = acc[q];
  }
  for (int a = 0; a <= D; ++a)
    for (int q = 0; q <= D; ++q) {
      T s = 0;
      for (int r = 0; r <= D; ++r) s += bspline_scaled_bernstein<T>(D, a, r) * p[r][q];
      out[a][q] = s;
    }
}

/// binom(n, k) for n ≤ 9 as T.
template <class T>
ISO_HD_INLINE T binomial(int n, int k) {
  T r = T(1);
  for (int i = 1; i <= k; ++i) r = r * T(n - k + i) / T(i);
  return r;
}

/// Bernstein coefficients b[0..3D] over s ∈ [0,1] of the field along the segment from local point u0 to u1.
/// Every weight in the contraction is non-negative, so rounding stays relative to the coefficient magnitudes.
template <class T, int D>
ISO_HD_INLINE void ray_bernstein(const T* c, const T* u0, const T* u1, T* b) {
  T X[D + 1][D + 1], Y[D + 1][D + 1], Z[D + 1][D + 1];
  segment_basis<T, D>(u0[0], u1[0], X);
  segment_basis<T, D>(u0[1], u1[1], Y);
  segment_basis<T, D>(u0[2], u1[2], Z);
  T F[3 * D + 1];
  for (int q = 0; q <= 3 * D; ++q) F[q] = T(0);
  int n = 0;
  for (int cz = 0; cz <= D; ++cz) {
    T Tc[2 * D + 1];
    for (int q = 0; q <= 2 * D; ++q) Tc[q] = T(0);
    for (int cy = 0; cy <= D; ++cy) {
      // S = Σ_a c[a, cy, cz] X_a (degree D)
      T S[D + 1];
      for (int q = 0; q <= D; ++q) S[q] = T(0);
      for (int cx = 0; cx <= D; ++cx, ++n) {
        const T cv = c[n];
        for (int q = 0; q <= D; ++q) S[q] += cv * X[cx][q];
      }
      for (int q1 = 0; q1 <= D; ++q1)
        for (int q2 = 0; q2 <= D; ++q2) Tc[q1 + q2] += S[q1] * Y[cy][q2];
    }
    for (int q1 = 0; q1 <= 2 * D; ++q1)
      for (int q2 = 0; q2 <= D; ++q2) F[q1 + q2] += Tc[q1] * Z[cz][q2];
  }
  for (int q = 0; q <= 3 * D; ++q) b[q] = F[q] / binomial<T>(3 * D, q);
}

}  // namespace iso
