#pragma once
/// \file roots.h
/// First-root finders for a polynomial given by its Bernstein coefficients b[0..n] over s ∈ [0, 1] (n ≤ 9):
///   bernstein — convex-hull exclusion, subdivision until Descartes' rule isolates one root, then a bracketed
///               Illinois polish (the robust default);
///   sturm     — the seed paper's Algorithm 1: a Sturm sequence in the power basis and bisection on its sign
///               changes (kept as the baseline; fragile in float for high degree).
/// Both return the smallest root s in [0, 1], or a negative value when there is none. A touching (double) root
/// counts as a hit (CONVENTIONS §5) where the arithmetic can see it: the Bernstein finder reports one where the
/// hull still reaches zero at its depth limit (or a value is within `zero_tol` of zero), Sturm where the
/// sequence's sign counts differ. A touching that rounding lifts clear of zero is a miss for both.

#include <cmath>

#include "iso/binomial.h"
#include "iso/hd.h"

namespace iso {

enum class RootMethod { bernstein, sturm, march };

constexpr int kMaxBernsteinDegree = 9;

/// Counters for the statistics of a frame.
struct RootCounters {
  unsigned polys = 0;  ///< ray polynomials built (one per candidate cell; march: one per bracketed crossing)
  unsigned roots = 0;  ///< roots found
};

/// de Casteljau value of a degree-n Bernstein polynomial at s.
template <class T>
ISO_HD_INLINE T bernstein_eval(const T* b, int n, T s) {
  T tmp[kMaxBernsteinDegree + 1];
  for (int i = 0; i <= n; ++i) tmp[i] = b[i];
  const T r = T(1) - s;
  for (int k = 1; k <= n; ++k)
    for (int i = 0; i <= n - k; ++i) tmp[i] = r * tmp[i] + s * tmp[i + 1];
  return tmp[0];
}

/// Splits b at s into the coefficients of [0, s] (left) and [s, 1] (right) by de Casteljau's algorithm: stage k's
/// first and last entries are the k-th left and the (n−k)-th right control points.
template <class T>
ISO_HD_INLINE void bernstein_split(const T* b, int n, T s, T* left, T* right) {
  T tmp[kMaxBernsteinDegree + 1];
  for (int i = 0; i <= n; ++i) tmp[i] = b[i];
  const T r = T(1) - s;
  left[0] = b[0];  // = tmp[0] and tmp[n]; read from b, so that no compiler sees a read it cannot prove written
  right[n] = b[n];
  for (int k = 1; k <= n; ++k) {
    for (int i = 0; i <= n - k; ++i) tmp[i] = r * tmp[i] + s * tmp[i + 1];
    left[k] = tmp[0];
    right[n - k] = tmp[n - k];
  }
}

/// Replaces b by its restriction to [s, 1] (the right part of a split), reparametrised over [0, 1].
template <class T>
ISO_HD_INLINE void bernstein_keep_right(T* b, int n, T s) {
  T left[kMaxBernsteinDegree + 1];
  bernstein_split(b, n, s, left, b);
}

/// |x| without the <cmath> overload questions of device code.
template <class T>
ISO_HD_INLINE T abs_value(T x) {
  return x < T(0) ? -x : x;
}

/// Number of sign changes in b, ignoring zeros.
template <class T>
ISO_HD_INLINE int sign_changes(const T* b, int n) {
  int changes = 0, last = 0;
  for (int i = 0; i <= n; ++i) {
    int s = b[i] > T(0) ? 1 : (b[i] < T(0) ? -1 : 0);
    if (s != 0) {
      if (last != 0 && s != last) ++changes;
      last = s;
    }
  }
  return changes;
}

/// Tolerances per precision: the subdivision depth limit (touching roots) and the polish tolerance in s.
template <class T> struct RootTolerance;
template <> struct RootTolerance<float> {
  static constexpr int max_depth = 16;
  static constexpr float s_tol = 2e-6f;
};
template <> struct RootTolerance<double> {
  static constexpr int max_depth = 26;
  static constexpr double s_tol = 1e-11;
};

/// Illinois (modified regula falsi) on a bracket [0,1] of a single root, f(0) = b[0], f(1) = b[n] of opposite
/// signs. Returns s in [0, 1].
template <class T>
ISO_HD_INLINE T bernstein_polish(const T* b, int n) {
  T lo = 0, hi = 1, flo = b[0], fhi = b[n];
  int side = 0;
  for (int it = 0; it < 60; ++it) {
    T s = (lo * fhi - hi * flo) / (fhi - flo);
    if (!(s > lo && s < hi)) s = T(0.5) * (lo + hi);  // guard against stagnation at a bracket end
    T fs = bernstein_eval(b, n, s);
    if (fs == T(0)) return s;
    if ((fs > T(0)) == (flo > T(0))) {
      lo = s;
      flo = fs;
      if (side == -1) fhi *= T(0.5);
      side = -1;
    } else {
      hi = s;
      fhi = fs;
      if (side == 1) flo *= T(0.5);
      side = 1;
    }
    if (hi - lo <= RootTolerance<T>::s_tol) break;
  }
  return (lo * fhi - hi * flo) / (fhi - flo);
}

/// The robust first root of b on [0,1]: convex-hull exclusion and subdivision, front half first.
/// `zero_tol` is the magnitude below which a value counts as zero (the rounding level of the coefficients):
/// it makes an isovalue equal to a flat plateau hit where the plateau starts instead of on rounding noise.
/// With `accept_touching` false, a hull still straddling zero at the depth limit is not a hit (used right after a
/// hit, where only a true sign change may count as the next surface).
template <class T>
ISO_HD_INLINE T first_root_bernstein(const T* b_in, int n, RootCounters& counters, T zero_tol = T(0),
                                     bool accept_touching = true) {
  // F − ℓ within rounding of zero at the segment's start: a hit there (this also covers a plateau at the
  // isovalue, whose every coefficient is that small).
  if (abs_value(b_in[0]) <= zero_tol) {
    ++counters.roots;
    return T(0);
  }
  // A node is [lo, lo + 2^-depth]: every bound is a dyadic rational with at most max_depth bits, exact in T, so
  // the width is stored as the depth alone (one T less per node on a GPU thread's stack).
  struct Node {
    T lo;
    T b[kMaxBernsteinDegree + 1];
    int depth;
  };
  auto width = [](int depth) { return T(1) / T(1 << depth); };
  // Depth-first with the right half pushed first: at most one pending right half per depth, plus the left half
  // at the deepest.
  Node stack[RootTolerance<T>::max_depth + 1];
  int top = 0;
  stack[0].lo = T(0);
  stack[0].depth = 0;
  for (int i = 0; i <= n; ++i) stack[0].b[i] = b_in[i];
  top = 1;
  while (top > 0) {
    Node cur = stack[--top];
    // A root exactly at the start of the interval (also a touching one).
    if (cur.b[0] == T(0)) {
      ++counters.roots;
      return cur.lo;
    }
    const int changes = sign_changes(cur.b, n);
    if (changes == 0) continue;  // convex hull excludes zero
    const T w = width(cur.depth);
    if (changes == 1 && ((cur.b[0] > T(0)) != (cur.b[n] > T(0)))) {
      ++counters.roots;
      return cur.lo + w * bernstein_polish(cur.b, n);
    }
    if (cur.depth >= RootTolerance<T>::max_depth) {
      // The hull still straddles zero on a tiny interval: a touching root (or two roots closer than the
      // tolerance). Report its midpoint.
      if (!accept_touching) continue;
      ++counters.roots;
      return T(0.5) * (cur.lo + (cur.lo + w));
    }
    Node left, right;
    bernstein_split(cur.b, n, T(0.5), left.b, right.b);
    left.lo = cur.lo;
    right.lo = T(0.5) * (cur.lo + (cur.lo + w));
    left.depth = right.depth = cur.depth + 1;
    ISO_DCHECK(top + 2 <= static_cast<int>(sizeof(stack) / sizeof(stack[0])));
    stack[top++] = right;
    stack[top++] = left;
  }
  return T(-1);
}

/// Power-basis coefficients a[0..n] (a[i] multiplies s^i) of a Bernstein polynomial on [0,1].
template <class T>
ISO_HD_INLINE void bernstein_to_power(const T* b, int n, T* a) {
  // Forward differences: a_i = binom(n,i) Δ^i b_0.
  T d[kMaxBernsteinDegree + 1];
  for (int i = 0; i <= n; ++i) d[i] = b[i];
  for (int i = 0; i <= n; ++i) {
    a[i] = T(binomial(n, i)) * d[0];
    for (int k = 0; k < n - i; ++k) d[k] = d[k + 1] - d[k];
  }
}

/// The Sturm sequence of a power-basis polynomial, and sign-change counts on it.
template <class T>
struct SturmSequence {
  T p[kMaxBernsteinDegree + 1][kMaxBernsteinDegree + 1];
  int deg[kMaxBernsteinDegree + 1];
  int count = 0;

  ISO_HD_INLINE static T horner(const T* c, int d, T x) {
    T r = c[d];
    for (int i = d - 1; i >= 0; --i) r = r * x + c[i];
    return r;
  }
  ISO_HD_INLINE int changes_at(T x) const {
    int changes = 0, last = 0;
    for (int i = 0; i < count; ++i) {
      T v = horner(p[i], deg[i], x);
      int s = v > T(0) ? 1 : (v < T(0) ? -1 : 0);
      if (s != 0) {
        if (last != 0 && s != last) ++changes;
        last = s;
      }
    }
    return changes;
  }
};

/// Builds p0 = p, p1 = p', p_{k+1} = −rem(p_{k−1}, p_k), trimming coefficients that are zero to the precision
/// relative to the largest (this trimming is where float32 Sturm chains go wrong on near-degenerate cells).
template <class T>
ISO_HD_INLINE void build_sturm(const T* a, int n, SturmSequence<T>& s) {
  // Relative noise of the Bernstein-to-power conversion grows like 2^n·n·ε: trim and stop at that level.
  const T eps = sizeof(T) == 4 ? T(1e-6) : T(1e-10);
  auto trim = [&](T* c, int d) {
    T m = T(0);
    for (int i = 0; i <= d; ++i) m = abs_value(c[i]) > m ? abs_value(c[i]) : m;
    while (d > 0 && abs_value(c[d]) <= eps * m) --d;
    return d;
  };
  for (int i = 0; i <= n; ++i) s.p[0][i] = a[i];
  s.deg[0] = trim(s.p[0], n);
  s.count = 1;
  if (s.deg[0] == 0) return;
  for (int i = 1; i <= s.deg[0]; ++i) s.p[1][i - 1] = T(i) * s.p[0][i];
  s.deg[1] = s.deg[0] - 1;
  s.count = 2;
  while (s.deg[s.count - 1] > 0 && s.count <= kMaxBernsteinDegree) {
    const T* u = s.p[s.count - 2];
    const T* v = s.p[s.count - 1];
    int du = s.deg[s.count - 2], dv = s.deg[s.count - 1];
    T r[kMaxBernsteinDegree + 1];
    for (int i = 0; i <= du; ++i) r[i] = u[i];
    for (int k = du - dv; k >= 0; --k) {
      T q = r[k + dv] / v[dv];
      for (int i = 0; i <= dv; ++i) r[k + i] -= q * v[i];
    }
    int dr = dv - 1;
    T m = T(0), mu = T(0);
    for (int i = 0; i <= dr; ++i) m = abs_value(r[i]) > m ? abs_value(r[i]) : m;
    for (int i = 0; i <= du; ++i) mu = abs_value(u[i]) > mu ? abs_value(u[i]) : mu;
    if (m <= eps * mu) break;  // exact division: p has a multiple root; the chain ends with the gcd
    T* out = s.p[s.count];
    for (int i = 0; i <= dr; ++i) out[i] = -r[i];
    s.deg[s.count] = trim(out, dr);
    ++s.count;
  }
}

/// Algorithm 1 of the seed paper on [0, 1]: if the sign-change counts at both ends agree there is no root;
/// otherwise bisect, keeping the front half whenever it holds a root, down to the tolerance. A polynomial that
/// is zero to `zero_tol` everywhere (an isovalue on a plateau) has no meaningful Sturm chain: it is a hit at
/// 0, as for the Bernstein finder.
template <class T>
ISO_HD_INLINE T first_root_sturm(const T* b, int n, RootCounters& counters, T zero_tol = T(0)) {
  {
    bool flat = true;
    for (int i = 0; i <= n && flat; ++i) flat = abs_value(b[i]) <= zero_tol;
    if (flat) {
      ++counters.roots;
      return T(0);
    }
  }
  T a[kMaxBernsteinDegree + 1] = {};
  bernstein_to_power(b, n, a);
  SturmSequence<T> seq;
  build_sturm(a, n, seq);
  // A root exactly at the start counts, and Sturm's count is for the half-open interval (lo, hi].
  if (a[0] == T(0)) {
    ++counters.roots;
    return T(0);
  }
  T lo = T(0), hi = T(1);
  int v_lo = seq.changes_at(lo), v_hi = seq.changes_at(hi);
  if (v_lo == v_hi) return T(-1);
  const T eps = sizeof(T) == 4 ? T(1e-6) : T(1e-12);
  while (hi - lo > eps) {
    T mid = T(0.5) * (lo + hi);
    int v_mid = seq.changes_at(mid);
    if (v_mid != v_lo) hi = mid;  // a root in the front half
    else { lo = mid; v_lo = v_mid; }
  }
  ++counters.roots;
  return T(0.5) * (lo + hi);
}

}  // namespace iso
