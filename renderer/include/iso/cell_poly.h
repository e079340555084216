#pragma once
/// \file cell_poly.h
/// One cell of a level: gathering its (d+1)³ coefficients, evaluating the field and its gradient, and the
/// univariate polynomial of degree 3d along a ray segment, in Bernstein form. All in the cell's local coordinates
/// u ∈ [0,1]³, never global ones: that is what keeps float32 accurate (the seed paper's artefacts came from
/// global coordinates).

#include "iso/binomial.h"
#include "iso/bspline.h"
#include "iso/hd.h"
#include "iso/lanes.h"
#include "iso/level_view.h"

namespace iso {

/// Copies the (D+1)³ coefficients of cell (i, j, k) of a coefficient grid (`dims`, x fastest) into c, a fastest:
/// c[a + (D+1)(b + (D+1)c)].
template <class T, int D>
ISO_HD_INLINE void gather_cell(const float* coef, const int* dims, int i, int j, int k, T* c) {
  const long sx = 1, sy = dims[0], sz = static_cast<long>(dims[0]) * dims[1];
  const float* base = coef + i * sx + j * sy + k * sz;
  int n = 0;
  for (int cz = 0; cz <= D; ++cz)
    for (int cy = 0; cy <= D; ++cy) {
      const float* row = base + cy * sy + cz * sz;
      for (int cx = 0; cx <= D; ++cx) c[n++] = static_cast<T>(row[cx]);
    }
}

/// The same from fixed-point coefficients (16 or 8 bits): each decoded as dequantize(lo, step, q), in float as
/// the build rounded them, so float and double frames read the values the bounds were computed from.
template <class T, int D, class Q>
ISO_HD_INLINE void gather_cell(const Q* coef, const int* dims, float lo, float step, int i, int j, int k, T* c) {
  const long sy = dims[0], sz = static_cast<long>(dims[0]) * dims[1];
  const Q* base = coef + i + j * sy + k * sz;
  int n = 0;
  for (int cz = 0; cz <= D; ++cz)
    for (int cy = 0; cy <= D; ++cy) {
      const Q* row = base + cy * sy + cz * sz;
      for (int cx = 0; cx <= D; ++cx) c[n++] = static_cast<T>(dequantize(lo, step, static_cast<float>(row[cx])));
    }
}

/// Any coefficient grid (a level's or a second dataset's view): float, 16- or 8-bit.
template <class T, int D, class Grid>
ISO_HD_INLINE void gather_grid_cell(const Grid& g, int i, int j, int k, T* c) {
  if (g.coef != nullptr) gather_cell<T, D>(g.coef, g.dims, i, j, k, c);
  else if (g.coef16 != nullptr) gather_cell<T, D>(g.coef16, g.dims, g.q_lo, g.q_step, i, j, k, c);
  else gather_cell<T, D>(g.coef8, g.dims, g.q_lo, g.q_step, i, j, k, c);
}

/// The same for cell (i, j, k) of a level.
template <class T, int D>
ISO_HD_INLINE void gather_cell(const LevelView& v, int i, int j, int k, T* c) {
  gather_grid_cell<T, D>(v, i, j, k, c);
}

/// The cell holding cell coordinates q (per axis: floor(q), clamped to [0, ncells − 1], since rounding may put a
/// point on the domain's far face just outside) and q's local coordinates u in it.
template <class T>
ISO_HD_INLINE void locate_cell(const T* q, const int* ncells, int* cell, T* u) {
  for (int ax = 0; ax < 3; ++ax) {
    int i = static_cast<int>(q[ax]);
    i = q[ax] < T(i) ? i - 1 : i;
    i = i < 0 ? 0 : (i > ncells[ax] - 1 ? ncells[ax] - 1 : i);
    cell[ax] = i;
    u[ax] = q[ax] - T(i);
  }
}

/// gather_cell_range's fixed-point form: the codes' min and max, decoded once (the decoding is monotonic).
template <class T, int D, class Q>
ISO_HD_INLINE void gather_cell_range_q(const LevelView& v, const Q* coef, int i, int j, int k, T* c, T& lo, T& hi) {
  const long sy = v.dims[0], sz = static_cast<long>(v.dims[0]) * v.dims[1];
  const Q* base = coef + i + j * sy + k * sz;
  int mn = base[0], mx = base[0];
  int n = 0;
  for (int cz = 0; cz <= D; ++cz)
    for (int cy = 0; cy <= D; ++cy, n += D + 1) {
      const Q* row = base + cy * sy + cz * sz;
      for (int cx = 0; cx <= D; ++cx) {
        const int q = row[cx];
        mn = q < mn ? q : mn;
        mx = q > mx ? q : mx;
        c[n + cx] = static_cast<T>(dequantize(v.q_lo, v.q_step, static_cast<float>(q)));
      }
    }
  lo = static_cast<T>(dequantize(v.q_lo, v.q_step, static_cast<float>(mn)));
  hi = static_cast<T>(dequantize(v.q_lo, v.q_step, static_cast<float>(mx)));
}

/// Gathers like gather_cell and returns the coefficients' min and max (a conservative range of the field over
/// the cell, by the convex hull property) in the same pass.
template <class T, int D>
ISO_HD_INLINE void gather_cell_range(const LevelView& v, int i, int j, int k, T* c, T& lo, T& hi) {
  if (v.coef == nullptr) {
    if (v.coef16 != nullptr) return gather_cell_range_q<T, D>(v, v.coef16, i, j, k, c, lo, hi);
    return gather_cell_range_q<T, D>(v, v.coef8, i, j, k, c, lo, hi);
  }
  const long sy = v.dims[0], sz = static_cast<long>(v.dims[0]) * v.dims[1];
  const float* base = v.coef + i + j * sy + k * sz;
  // One running min/max per x offset: independent chains the compiler keeps in one vector register, instead
  // of a 64-long chain of dependent compares.
  float mn[D + 1], mx[D + 1];
  for (int cx = 0; cx <= D; ++cx) mn[cx] = mx[cx] = base[cx];
  int n = 0;
  for (int cz = 0; cz <= D; ++cz)
    for (int cy = 0; cy <= D; ++cy, n += D + 1) {
      const float* row = base + cy * sy + cz * sz;
      for (int cx = 0; cx <= D; ++cx) {
        const float f = row[cx];
        mn[cx] = f < mn[cx] ? f : mn[cx];
        mx[cx] = f > mx[cx] ? f : mx[cx];
        c[n + cx] = static_cast<T>(f);
      }
    }
  float l = mn[0], h = mx[0];
  for (int cx = 1; cx <= D; ++cx) {
    l = mn[cx] < l ? mn[cx] : l;
    h = mx[cx] > h ? mx[cx] : h;
  }
  lo = static_cast<T>(l);
  hi = static_cast<T>(h);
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

/// Applies the same (D+1)×(D+1) matrix along each of the three axes of a (D+1)³ tensor, x fastest:
/// out[..q..] = Σ_r M[q][r] in[..r..] per axis in turn (a separable basis change).
template <class T, int D>
ISO_HD_INLINE void transform_each_axis(const T M[4][4], const T* in, T* out) {
  constexpr int R = D + 1, N = R * R * R;
  T a[N], b[N];
  for (int n = 0; n < N; ++n) a[n] = in[n];
  int stride = 1;
  for (int axis = 0; axis < 3; ++axis, stride *= R) {
    for (int n = 0; n < N; ++n) {
      const int q = (n / stride) % R;  // this entry's index along the axis
      const int base = n - q * stride;
      T sum = T(0);
      for (int r = 0; r < R; ++r) sum += M[q][r] * a[base + r * stride];
      b[n] = sum;
    }
    for (int n = 0; n < N; ++n) a[n] = b[n];
  }
  for (int n = 0; n < N; ++n) out[n] = a[n];
}

/// A cell's trivariate polynomial in Bernstein form over local [0,1]³: bern[r1 + (D+1)(r2 + (D+1) r3)] multiplies
/// B_r1(u) B_r2(v) B_r3(w). Built on demand from the (D+1)³ gathered coefficients (the tree stores coefficients,
/// not polynomials): one (D+1)×(D+1) B-spline-to-Bernstein transform per axis.
template <class T, int D>
ISO_HD_INLINE void cell_bernstein(const T* c, T* bern) {
  T M[4][4] = {};
  bspline_bernstein_matrix<T>(D, M);
  transform_each_axis<T, D>(M, c, bern);
}

/// The same cell polynomial in the power basis of local coordinates: power[i + (D+1)(j + (D+1)k)] multiplies
/// u^i v^j w^k (the form of the seed paper's equation 2, but local to the cell).
template <class T, int D>
ISO_HD_INLINE void cell_power(const T* c, T* power) {
  constexpr int R = D + 1;
  T bern[R * R * R];
  cell_bernstein<T, D>(c, bern);
  // Per axis, Bernstein → power: a_i = binom(D,i) Σ_{r≤i} (−1)^(i−r) binom(i,r) b_r.
  T P[4][4] = {};
  for (int i = 0; i < R; ++i)
    for (int r = 0; r <= i; ++r) P[i][r] = T(binomial(D, i) * binomial(i, r)) * (((i - r) & 1) ? T(-1) : T(1));
  transform_each_axis<T, D>(P, bern, power);
}

/// Scaled Bernstein coefficients (of (1−s)^(D−q) s^q) of each basis function w_a(u(s)) along a segment on which
/// the local coordinate runs linearly from u0 to u1. Products of scaled Bernstein forms are plain convolutions.
/// A degree-D polynomial's Bernstein coefficients follow from its values and derivatives at the two ends
/// (Hermite to Bézier): b0 = w(u0), b1 = w(u0) + δ/D·w'(u0), …, bD = w(u1), with δ = u1 − u0; for D = 3 the two
/// end derivatives give b1 and b2. That costs four basis evaluations instead of a product expansion.
template <class T, int D>
ISO_HD_INLINE void segment_basis(T u0, T u1, T out[D + 1][D + 1]) {
  T w0[D + 1], w1[D + 1];
  bspline_weights<T>(D, u0, w0);
  bspline_weights<T>(D, u1, w1);
  if constexpr (D == 1) {
    for (int a = 0; a <= 1; ++a) {
      out[a][0] = w0[a];
      out[a][1] = w1[a];
    }
  } else {
    T d0[D + 1], d1[D + 1];
    bspline_derivatives<T>(D, u0, d0);
    const T delta = u1 - u0;
    if constexpr (D == 2) {
      // Quadratic: b1 = w(u0) + δ/2·w'(u0); scaled by binom(2,1) = 2.
      for (int a = 0; a <= 2; ++a) {
        out[a][0] = w0[a];
        out[a][1] = T(2) * w0[a] + delta * d0[a];
        out[a][2] = w1[a];
      }
    } else {
      bspline_derivatives<T>(D, u1, d1);
      // Cubic: b1 = w(u0) + δ/3·w'(u0), b2 = w(u1) − δ/3·w'(u1); scaled by binom(3,·) = 1,3,3,1.
      for (int a = 0; a <= 3; ++a) {
        out[a][0] = w0[a];
        out[a][1] = T(3) * w0[a] + delta * d0[a];
        out[a][2] = T(3) * w1[a] - delta * d1[a];
        out[a][3] = w1[a];
      }
    }
  }
}

/// Bernstein coefficients b[0..3D] over s ∈ [0,1] of the field along the segment from local point u0 to u1.
/// Every weight in the contraction is non-negative, so rounding stays relative to the coefficient magnitudes.
///
/// The contraction f = Σ_abc c_abc X_a ⊛ Y_b ⊛ Z_c (⊛ = product of scaled Bernstein forms = convolution) runs on
/// four lanes over the output power q: S_bc = Σ_a c_abc X_a, then the outer products S_bc[q1]·Y_b accumulate
/// into a 4×4 block whose anti-diagonals are the degree-2D coefficients, and likewise for z.
template <class T, int D>
ISO_HD_INLINE void ray_bernstein(const T* c, const T* u0, const T* u1, T* b) {
  T xs[D + 1][D + 1], ys[D + 1][D + 1], zs[D + 1][D + 1];
  segment_basis<T, D>(u0[0], u1[0], xs);
  segment_basis<T, D>(u0[1], u1[1], ys);
  segment_basis<T, D>(u0[2], u1[2], zs);
  // Each basis polynomial in four lanes (q = 0..D, zero-padded).
  auto lanes = [](const T* q) {
    return lanes_make<T>(q[0], q[1], D >= 2 ? q[D >= 2 ? 2 : 0] : T(0), D >= 3 ? q[D >= 3 ? 3 : 0] : T(0));
  };
  Lanes4<T> X[D + 1], Y[D + 1], Z[D + 1];
  for (int a = 0; a <= D; ++a) {
    X[a] = lanes(xs[a]);
    Y[a] = lanes(ys[a]);
    Z[a] = lanes(zs[a]);
  }
  Lanes4<T> NZ[2 * D + 1];
  for (int k = 0; k <= 2 * D; ++k) NZ[k] = lanes_zero<T>();
  int n = 0;
  for (int cz = 0; cz <= D; ++cz) {
    Lanes4<T> M[D + 1];
    for (int q = 0; q <= D; ++q) M[q] = lanes_zero<T>();
    for (int cy = 0; cy <= D; ++cy, n += D + 1) {
      Lanes4<T> S = lanes_zero<T>();
      for (int cx = 0; cx <= D; ++cx) S = lanes_fma(S, X[cx], c[n + cx]);
      for (int q1 = 0; q1 <= D; ++q1) M[q1] = lanes_fma(M[q1], Y[cy], S[q1]);
    }
    // Anti-diagonals of M: the degree-2D polynomial of this z slice, then its product with Z_cz.
    for (int k = 0; k <= 2 * D; ++k) {
      T t = T(0);
      for (int q1 = (k > D ? k - D : 0); q1 <= (k < D ? k : D); ++q1) t += M[q1][k - q1];
      NZ[k] = lanes_fma(NZ[k], Z[cz], t);
    }
  }
  // The contraction gives scaled Bernstein coefficients: divide by the exact integer binom(3D, m).
  constexpr BinomialRow<3 * D> binom = binomial_row<3 * D>();
  for (int m = 0; m <= 3 * D; ++m) {
    T f = T(0);
    for (int k = (m > D ? m - D : 0); k <= (m < 2 * D ? m : 2 * D); ++k) f += NZ[k][m - k];
    b[m] = f / static_cast<T>(binom.v[m]);
  }
}

}  // namespace iso
