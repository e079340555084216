#pragma once
/// \file raycast.h
/// The per-ray isosurface caster: box clip → pyramid traversal → per cell, the ray polynomial and its first root
/// (or fixed-step marching) → gradient normal → Blinn–Phong shading → front-to-back compositing of up to four
/// surfaces. No allocation, exceptions or virtual calls, so it compiles unchanged for the GPU.

#include "iso/camera.h"
#include "iso/cell_poly.h"
#include "iso/clip_ray.h"
#include "iso/hd.h"
#include "iso/level_view.h"
#include "iso/roots.h"
#include "iso/surface_color.h"
#include "iso/traverse.h"
#include "iso/vec.h"

namespace iso {

/// Colour and opacity of one isosurface.
template <class T>
struct SurfaceStyle {
  T color[3] = {T(0.9), T(0.9), T(0.9)};
  T opacity = T(1);
};

/// Headlight Blinn–Phong parameters.
template <class T>
struct Shading {
  T ambient = T(0.12), diffuse = T(0.78), specular = T(0.3), shininess = T(40);
  T background[3] = {T(0.06), T(0.07), T(0.09)};
};

/// The error-bounded auto level's per-frame constants (FrameRequest::lod_pixels): a coarse hit is kept while its
/// possible displacement against level 0, over the size of a pixel at the hit, stays within budget_px.
template <class T>
struct LodBudget {
  T budget_px = T(0);        ///< 0: no error-bounded refinement (fixed levels, or "fastest")
  T pixel_per_dist = T(0);   ///< perspective: a pixel spans s·this·cos²θ world units at distance s (θ off axis)
  T pixel_world = T(0);      ///< orthographic: a pixel's world size
  Vec3<T> forward{T(0), T(0), T(1)};  ///< the view direction, for cos θ
};

/// Everything one ray needs besides the level itself.
template <class T>
struct TraceParams {
  IsoSet<T> isos;
  SurfaceStyle<T> style[4];
  Shading<T> shading;
  RootMethod method = RootMethod::bernstein;
  T march_step = T(0.25);  ///< world units between samples (march only)
  bool cull = true;         ///< min/max culling of pyramid nodes and cells
  Vec3<T> spacing{T(1), T(1), T(1)};
  Vec3<T> domain_hi{T(1), T(1), T(1)};  ///< (nx−1, ny−1, nz−1) in index space
  ClipParams<T> clip;   ///< planes and crop box (clip_ray.h); inactive by default
  ColorParams<T> color; ///< colouring and caps (surface_color.h); fixed colours by default
  LodBudget<T> lod;     ///< the error-bounded auto level's budget (trace_ray_lod)
};

/// One ray's state in the error-bounded auto level (trace_ray_lod), kept by the cell visitor of a coarse level.
template <class T>
struct LodRayState {
  T eps = T(0);        ///< the current cell's error bound (its leaf block's mip_err)
  T cell_a = T(0);     ///< the current cell's interval start (local t)
  T refine_at = T(-1); ///< ≥ 0: go on from this local t at the next finer level
  T err_px = T(0);     ///< the largest projected error of the hits kept
  T pixel_scale = T(0);  ///< world size of a pixel per unit of distance along this ray (perspective)
};

/// What a ray returns: the first hit (depth = s, +inf when none) with its world normal −∇F/|∇F|, the composited
/// colour over the background, and counters.
template <class T>
struct TraceResult {
  T depth;
  Vec3<T> normal{T(0), T(0), T(0)};
  T rgb[3] = {T(0), T(0), T(0)};
  T alpha = T(0);
  bool hit = false;
  bool first_cap = false;  ///< the first hit is a cap (a clip plane or crop face cutting the solid)
  TraversalCounters traversal;
  RootCounters roots;
};

template <class T>
ISO_HD_INLINE T infinity_value() {
  return T(1) / T(0) > T(0) ? T(1) / T(0) : T(0);  // constant-folded to +inf without <limits>
}

/// Shades one hit with a headlight (light from the eye), two-sided, and composites it under what is already there.
template <class T>
ISO_HD_INLINE void shade_and_composite(const Shading<T>& sh, const SurfaceStyle<T>& st, Vec3<T> n, Vec3<T> dir,
                                       TraceResult<T>& out) {
  T ndl = -dot(n, dir);
  if (ndl < T(0)) ndl = -ndl;  // two-sided: flip toward the viewer
  T spec = ndl;                // headlight: the half vector is the view vector
  T p = T(1);
  for (int e = static_cast<int>(sh.shininess); e > 0; e >>= 1) {  // spec^shininess by squaring (integer exponent)
    if (e & 1) p *= spec;
    spec *= spec;
  }
  const T a = st.opacity * (T(1) - out.alpha);
  for (int ch = 0; ch < 3; ++ch) {
    T c = st.color[ch] * (sh.ambient + sh.diffuse * ndl) + sh.specular * p;
    out.rgb[ch] += a * (c < T(1) ? c : T(1));
  }
  out.alpha += a;
}

/// Level-0 index space of a point in level `v`'s cell coordinates (where a second dataset is sampled).
template <class T>
ISO_HD_INLINE void level_to_index(const LevelView& v, const Vec3<T>& q, T* idx) {
  for (int ax = 0; ax < 3; ++ax) idx[ax] = T(v.cell_lo[ax]) + T(v.h) * q[ax];
}

namespace detail {

/// The visitor run on each candidate cell: finds the surfaces' hits in the cell's interval in order. `Lod`: a
/// coarse level of the error-bounded auto level (trace_ray_lod): cells are candidates by their bounds widened
/// by their error bound, a hit is kept only within the pixel budget, and a cell where level 0 may have a surface
/// the coarse level does not show sends the ray on at the next finer level (lod->refine_at).
template <class T, int D, bool Lod = false>
struct CellVisitor {
  const LevelView& v;
  const TraceParams<T>& p;
  const CellRay<T>& ray;
  Vec3<T> world_dir;
  T t_min, t_max;
  TraceResult<T>& out;
  T t_last;    ///< last composited hit, so overlapping cell intervals never composite a root twice
  T t_origin;  ///< world distance of the ray's local origin (its domain entry): depth = t_origin + t
  /// Per isovalue: false right after a hit, until F − ℓ has been seen outside its rounding band again. Keeps a
  /// plateau or a grazing touch from compositing one transparent surface many times.
  bool armed[4] = {true, true, true, true};
  LodRayState<T>* lod = nullptr;  ///< Lod only

  /// Records a hit; false (Lod only) when the hit is beyond the pixel budget: nothing is recorded and the ray
  /// goes on from this cell at the next finer level.
  ISO_HD_INLINE bool record_hit(const T* c, const T* u, T t, int iso) {
    // Gradient: local → index space (÷h) → world space (÷spacing).
    T g[3];
    cell_gradient<T, D>(c, u, g);
    const T inv_h = T(1) / T(v.h);
    Vec3<T> grad{g[0] * inv_h / p.spacing.x, g[1] * inv_h / p.spacing.y, g[2] * inv_h / p.spacing.z};
    if (Lod && lod->eps > T(0) && !within_budget(grad, t)) return !refine_here();
    Vec3<T> n = normalize(-grad);
    if (!out.hit) {
      out.hit = true;
      out.depth = t_origin + t;
      out.normal = n;
    }
    if (p.color.by == kColorFixed) {
      shade_and_composite(p.shading, p.style[iso], n, world_dir, out);
    } else {
      shade_colored(c, u, t, iso, n);
    }
    t_last = t;
    armed[iso] = false;
    return true;
  }

  /// Lod: whether a coarse hit at local t with world gradient `grad` is within the pixel budget. The level-0
  /// surface lies within eps / |∇F| of it (to first order), which a pixel at the hit's distance turns into pixels.
  ISO_HD_INLINE bool within_budget(const Vec3<T>& grad, T t) const {
    const T g = length(grad);
    const T pixel = p.lod.pixel_world > T(0) ? p.lod.pixel_world : (t_origin + t) * lod->pixel_scale;
    const T err = lod->eps / (g * pixel);  // +inf for a vanishing gradient or pixel: refined
    if (!(err <= p.lod.budget_px)) return false;
    lod->err_px = err > lod->err_px ? err : lod->err_px;
    return true;
  }

  /// Lod: the ray must go on at the next finer level from this cell (level 0 may have a surface here).
  ISO_HD_INLINE bool refine_here() const {
    lod->refine_at = lod->cell_a;
    return true;
  }

  /// Shades a hit whose colour comes from the colour map (out of line: ISO_HD_COLD).
  ISO_HD_COLD void shade_colored(const T* c, const T* u, T t, int iso, Vec3<T> n) {
    SurfaceStyle<T> st = p.style[iso];
    const T x = p.color.by == kColorSecond ? second_at(t) : hit_color_value(c, u, iso);
    colormap_rgb<T>(p.color.map, (x - p.color.lo) * p.color.inv_range, st.color);
    shade_and_composite(p.shading, st, n, world_dir, out);
  }

  /// The second dataset's field where the ray is at parameter t.
  ISO_HD_INLINE T second_at(T t) const {
    T idx[3];
    level_to_index(v, ray.o + ray.d * t, idx);
    return sample_field<T>(p.color.second, idx);
  }

  /// What a surface hit's colour map shows: its isovalue (the field value there), or a curvature of the
  /// isosurface from the cell's gradient and Hessian, in world units (0 where the gradient vanishes).
  ISO_HD_INLINE T hit_color_value(const T* c, const T* u, int iso) const {
    if (p.color.by == kColorValue) return p.isos.value[iso];
    const T inv_h = T(1) / T(v.h);
    const T inv_scale[3] = {inv_h / p.spacing.x, inv_h / p.spacing.y, inv_h / p.spacing.z};
    T mean = T(0), gaussian = T(0);
    if (!cell_curvature<T, D>(c, u, inv_scale, p.color.inside_below, mean, gaussian)) return T(0);
    return p.color.by == kColorGaussianCurvature ? gaussian : mean;
  }

  static constexpr int kCoefs = (D + 1) * (D + 1) * (D + 1);

  ISO_HD bool operator()(int ci, int cj, int ck, T t0, T t1) {
    T c[kCoefs];
    T lo, hi;
    if (Lod) {
      // The cell's bounds widened by its block's error bound: a cell level 0 has a surface in stays a candidate.
      lod->eps = T(v.mip_err[0][cell_range_index(v, ci, cj, ck) >> 3]);
    }
    if (!gather_candidate(v, p, ci, cj, ck, c, lo, hi, Lod ? lod->eps : T(0))) return false;
    return visit_gathered(c, lo, hi, ci, cj, ck, t0, t1);
  }

  /// The part of a cell's test that does not depend on the ray: its stored range, then its gathered
  /// coefficients' range, against the isovalues. False: no ray polynomial in the cell can hold one. (The CPU's
  /// packets run it once for all their rays in the cell, then visit_gathered per ray.) `widen_by`: both ranges
  /// widened by it (a coarse level's error bound, for the error-bounded auto level).
  ISO_HD_INLINE static bool gather_candidate(const LevelView& v, const TraceParams<T>& p, int ci, int cj, int ck,
                                             T* c, T& lo, T& hi, T widen_by = T(0)) {
    // The cell's own Bernstein range (stored in nibbles of its block's) bounds every ray polynomial in the cell
    // (convex hull): a cell it rejects is one the ray polynomial's hull would reject, so it is skipped before
    // its coefficients are even gathered.
    if (p.cull && v.cell_range != nullptr && !cell_range_may_hold(v, p, ci, cj, ck, widen_by)) return false;
    gather_cell_range<T, D>(v, ci, cj, ck, c, lo, hi);
    return !p.cull || p.isos.any_within(lo - widen_by, hi + widen_by);
  }

  /// The ray's part: its polynomial through the gathered cell (coefficients c, range [lo, hi]) on [t0, t1], and
  /// the hits found there. True: the ray is opaque and done.
  ISO_HD bool visit_gathered(const T* c, T lo, T hi, int ci, int cj, int ck, T t0, T t1) {
    // Rounding level of the ray polynomial below: a few ulps of the largest coefficient (the contraction has
    // non-negative weights).
    const T cmax = abs_value(lo) > abs_value(hi) ? abs_value(lo) : abs_value(hi);
    const T zero_tol = cmax * (sizeof(T) == 4 ? T(4e-7) : T(1e-15));
    // Widen the interval a little so that rounding at cell borders leaves no holes, but stay in the domain.
    const T dmax = max3(abs_value(ray.d.x), abs_value(ray.d.y), abs_value(ray.d.z));
    const T widen = (sizeof(T) == 4 ? T(2e-4) : T(1e-9)) / dmax;
    T a = t0 - widen, b = t1 + widen;
    a = a > t_min ? a : t_min;
    b = b < t_max ? b : t_max;
    if (Lod) lod->cell_a = a;
    // Past the last hit by more than the widening: the same root found again from a neighbouring cell's overlap
    // (or by march's bisection tolerance) must not composite twice.
    T start = t_last + (b - a) * T(1e-4) + widen;
    start = start > a ? start : a;
    if (!(start < b)) return false;
    const Vec3<T> cell{T(ci), T(cj), T(ck)};
    const Vec3<T> pa = ray.o + ray.d * a - cell, pb = ray.o + ray.d * b - cell;
    const T u0[3] = {pa.x, pa.y, pa.z}, u1[3] = {pb.x, pb.y, pb.z};
    if (p.method == RootMethod::march) return march(c, u0, u1, a, b, start);
    T F[3 * D + 1];
    ray_bernstein<T, D>(c, u0, u1, F);
    ++out.roots.polys;
    if (p.method == RootMethod::bernstein) {
      // The convex hull of F's Bernstein coefficients bounds F on the segment: most candidate cells end here,
      // before any per-isovalue work. (Part of the Bernstein method; Sturm, the paper's baseline, runs on every
      // candidate cell's polynomial as Algorithm 1 does.)
      T f_lo = F[0], f_hi = F[0];
      for (int q = 1; q <= 3 * D; ++q) {
        f_lo = F[q] < f_lo ? F[q] : f_lo;
        f_hi = F[q] > f_hi ? F[q] : f_hi;
      }
      if (!p.isos.any_within(f_lo - zero_tol, f_hi + zero_tol)) {
        // Lod: the coarse polynomial has no surface here, but level 0's lies within eps of it.
        if (Lod && lod->eps > T(0) && p.isos.any_within(f_lo - lod->eps, f_hi + lod->eps)) return refine_here();
        return false;
      }
    }
    T s_start = (start - a) / (b - a);
    for (int guard = 0; guard < 16; ++guard) {
      T best = T(2);
      int best_iso = -1;
      for (int i = 0; i < p.isos.count; ++i) {
        T bi[3 * D + 1];
        for (int q = 0; q <= 3 * D; ++q) bi[q] = F[q] - p.isos.value[i];
        if (s_start > T(0)) bernstein_keep_right(bi, 3 * D, s_start);
        // Disarmed (just hit): until F − ℓ leaves a band well above rounding, it is the same plateau or touch.
        // Find where it leaves (a crossing of ±band, well defined) and search for the next surface from there.
        T s_from = T(0);
        if (!armed[i]) {
          const T band = T(64) * zero_tol;
          T up[3 * D + 1], dn[3 * D + 1];
          for (int q = 0; q <= 3 * D; ++q) {
            up[q] = bi[q] - band;
            dn[q] = bi[q] + band;
          }
          RootCounters scratch;
          const T s_up = first_root_bernstein<T>(up, 3 * D, scratch, T(0), false);
          const T s_dn = first_root_bernstein<T>(dn, 3 * D, scratch, T(0), false);
          T s_out = s_up >= T(0) ? s_up : T(2);
          s_out = (s_dn >= T(0) && s_dn < s_out) ? s_dn : s_out;
          if (!(s_out < T(1))) continue;  // still in the band at the end of the cell
          armed[i] = true;
          if (s_out > T(0)) bernstein_keep_right(bi, 3 * D, s_out);
          s_from = s_out;
        }
        T s;
        if (p.method == RootMethod::sturm) {
          s = first_root_sturm<T>(bi, 3 * D, out.roots, zero_tol);
        } else {
          s = first_root_bernstein<T>(bi, 3 * D, out.roots, zero_tol);
        }
        if (s >= T(0)) s = s_from + s * (T(1) - s_from);
        if (s >= T(0)) s = s_start + s * (T(1) - s_start);
        if (s >= T(0) && s < best) {
          best = s;
          best_iso = i;
        }
      }
      if (best_iso < 0) {
        // Lod: no coarse surface in a cell whose widened range holds an isovalue: level 0 may have one here. (Only
        // before the cell's first hit: surfaces behind a kept translucent hit in the same cell are the level's.)
        if (Lod && lod->eps > T(0) && guard == 0) return refine_here();
        break;
      }
      const T t = a + best * (b - a);
      const T u[3] = {u0[0] + best * (u1[0] - u0[0]), u0[1] + best * (u1[1] - u0[1]), u0[2] + best * (u1[2] - u0[2])};
      if (!record_hit(c, u, t, best_iso)) return true;  // Lod: beyond the budget, refined
      if (out.alpha >= T(0.995)) return true;
      s_start = best + T(1e-4) + widen / (b - a);
      if (!(s_start < T(1))) break;
    }
    return false;
  }

  /// Whether cell (ci, cj, ck)'s stored range holds an isovalue. The margin, 1/1024 of the block's range and
  /// 4e-6 of its magnitude, is well above the rounding of the stored ranges and of the ray polynomial's hull
  /// test (whose tolerance, 4e-7 of the cell's largest coefficient, would otherwise need the gather).
  ISO_HD_INLINE static bool cell_range_may_hold(const LevelView& v, const TraceParams<T>& p, int ci, int cj, int ck,
                                                T widen_by = T(0)) {
    const long at = cell_range_index(v, ci, cj, ck);
    const int q = v.cell_range[at];
    float flo, fhi;
    node_bounds(v, 0, ci >> 1, cj >> 1, ck >> 1, at >> 3, flo, fhi);
    const T blo = T(flo), bhi = T(fhi);
    const T step = (bhi - blo) / T(kCellRangeSteps);
    const T mag = abs_value(blo) > abs_value(bhi) ? abs_value(blo) : abs_value(bhi);
    const T margin = (bhi - blo) * T(1.0 / 1024) + mag * T(4e-6) + widen_by;
    return p.isos.any_within(blo + T(q & 15) * step - margin, blo + T(q >> 4) * step + margin);
  }

  /// Fixed-step marching: samples at the interval start and on the global grid t = k·step, bisection on a sign
  /// change. Misses features thinner than a step, by design: it is the baseline.
  ISO_HD bool march(const T* c, const T* u0, const T* u1, T a, T b, T start) {
    const T step = p.march_step;
    auto local = [&](T t, T* u) {
      const T s = (t - a) / (b - a);
      for (int ax = 0; ax < 3; ++ax) u[ax] = u0[ax] + s * (u1[ax] - u0[ax]);
    };
    auto field = [&](T t) {
      T u[3];
      local(t, u);
      return cell_value<T, D>(c, u);
    };
    T t_prev = start, f_prev = field(start);
    // The sample index is an integer: a float counter stops advancing past 2^24 steps (a far camera).
    long long k = static_cast<long long>(floor_value(start / step)) + 1;
    for (;;) {
      T t_next = static_cast<T>(k) * step;
      if (t_next > b) t_next = b;
      if (!(t_next > t_prev)) {
        // No progress at this distance's float resolution: step by whole ulps of t instead.
        if (!(t_prev < b)) return false;
        k = static_cast<long long>(floor_value(t_prev / step)) + 1;
        t_next = t_prev + step > b ? b : t_prev + step;
        if (!(t_next > t_prev)) return false;
      }
      const T f_next = field(t_next);
      int best_iso = -1;
      T best_t = b + T(1);
      for (int i = 0; i < p.isos.count; ++i) {
        const T l = p.isos.value[i];
        T ga = f_prev - l, gb = f_next - l;
        if (ga == T(0)) {
          if (armed[i] && t_prev < best_t) { best_t = t_prev; best_iso = i; }
          continue;
        }
        if ((ga > T(0)) == (gb > T(0)) && gb != T(0)) continue;
        ++out.roots.polys;
        T lo = t_prev, hi = t_next;
        for (int it = 0; it < 40 && hi - lo > T(1e-6) * step; ++it) {
          T mid = T(0.5) * (lo + hi);
          T gm = field(mid) - l;
          if ((gm > T(0)) == (ga > T(0)) && gm != T(0)) lo = mid;
          else hi = mid;
        }
        const T th = T(0.5) * (lo + hi);
        if (th < best_t) { best_t = th; best_iso = i; }
      }
      for (int i = 0; i < p.isos.count; ++i)
        if (f_prev != p.isos.value[i]) armed[i] = true;
      if (best_iso >= 0) {
        ++out.roots.roots;
        T u[3];
        local(best_t, u);
        if (Lod) lod->cell_a = a;
        if (!record_hit(c, u, best_t, best_iso)) return true;  // Lod: beyond the budget, refined
        if (out.alpha >= T(0.995)) return true;
        // Continue after this hit for the surfaces behind it, on the sample grid beyond it.
        t_prev = best_t + T(1e-3) * step;
        if (!(t_prev < b)) return false;
        f_prev = field(t_prev);
        k = static_cast<long long>(floor_value(t_prev / step)) + 1;
        continue;
      }
      if (t_next >= b) return false;
      t_prev = t_next;
      f_prev = f_next;
      ++k;
    }
  }

  ISO_HD_INLINE static T max3(T x, T y, T z) {
    T m = x > y ? x : y;
    return m > z ? m : z;
  }
  ISO_HD_INLINE static T floor_value(T x) {
    T f = static_cast<T>(static_cast<long long>(x));
    return f > x ? f - T(1) : f;
  }
};

}  // namespace detail

/// A world ray in a level's cell coordinates, re-originated at its entry into the domain box: the cell ray, the
/// world distance of the entry (depth = t_origin + t) and the length of the inside, t ∈ [0, t_len].
template <class T>
struct LevelRay {
  CellRay<T> cell;
  T t_origin = T(0), t_len = T(0);
  ClipEntry<T> entry;  ///< how the kept interval begins (a cap may be drawn at t = 0)
};

/// The world ray `ray` in level `v`'s cell coordinates, clipped to the domain box; false when it misses the box.
template <class T>
ISO_HD_FORCE_INLINE bool level_ray(const LevelView& v, const TraceParams<T>& p, const Ray<T>& ray, LevelRay<T>& out) {
  // World → level cell coordinates: q = (p / spacing − cell_lo) / h. The parameter s stays world distance.
  const T inv_h = T(1) / T(v.h);
  Vec3<T> o, d;
  for (int ax = 0; ax < 3; ++ax) {
    o[ax] = (ray.origin[ax] / p.spacing[ax] - T(v.cell_lo[ax])) * inv_h;
    d[ax] = ray.dir[ax] / p.spacing[ax] * inv_h;
  }
  // Clip to the domain box [0, n−1] (CONVENTIONS §1) and to s ≥ 0.
  Vec3<T> lo, hi;
  for (int ax = 0; ax < 3; ++ax) {
    lo[ax] = (T(0) - T(v.cell_lo[ax])) * inv_h;
    hi[ax] = (p.domain_hi[ax] - T(v.cell_lo[ax])) * inv_h;
  }
  // A direction component that is exactly zero turns towards the box's middle, so a ray lying on a far face
  // (x = n−1) is inside the box and its cells, like one on a near face.
  const Vec3<T> mid{T(0.5) * (lo.x + hi.x), T(0.5) * (lo.y + hi.y), T(0.5) * (lo.z + hi.z)};
  const CellRay<T> clip_ray = make_cell_ray(o, d, mid);
  T t_min, t_max;
  bool inside = slab(clip_ray, lo, hi, T(0), infinity_value<T>(), t_min, t_max);
  // Clip planes and the crop box cut the interval before traversal: the parts they remove are never visited.
  if (p.clip.active() && inside) inside = clip_interval(p.clip, ray, t_min, t_max, out.entry);
  // Re-origin at the domain entry: every cell computation then works with parameters of the size of the
  // volume, not of the eye's distance (float keeps its digits for far cameras). Computed for a miss too, and
  // unused then, so that every lane of a CPU packet holds defined values.
  const Vec3<T> o_entry = o + d * t_min;
  out.cell = make_cell_ray(o_entry, d, mid);
  out.t_origin = t_min;
  out.t_len = t_max - t_min;
  return inside;
}

/// The cap at a clipped ray's entry (t = 0 of `lr`), when it enters the kept part through a capped face inside
/// the solid: the innermost surface whose solid holds the entry point gives the cap's opacity, the field value
/// there its colour. True: the cap is opaque and the ray is done.
template <class T, int D>
ISO_HD_INLINE bool trace_cap(const LevelView& v, const TraceParams<T>& p, const LevelRay<T>& lr, const Vec3<T>& dir,
                             TraceResult<T>& out) {
  const T q[3] = {lr.cell.o.x, lr.cell.o.y, lr.cell.o.z};
  int cell[3];
  T u[3];
  locate_cell<T>(q, v.ncells, cell, u);
  T c[(D + 1) * (D + 1) * (D + 1)];
  gather_cell<T, D>(v, cell[0], cell[1], cell[2], c);
  const T f = cell_value<T, D>(c, u);
  int inner = -1;
  for (int i = 0; i < p.isos.count; ++i) {
    const T l = p.isos.value[i];
    const bool in = p.color.inside_below ? f < l : f > l;
    if (in && (inner < 0 || (p.color.inside_below ? l < p.isos.value[inner] : l > p.isos.value[inner]))) inner = i;
  }
  if (inner < 0) return false;
  SurfaceStyle<T> st = p.style[inner];
  T shown = f;
  if (p.color.by == kColorSecond) {
    // The cut shows the second dataset there (a dose over the section), through the surfaces' map.
    T idx[3];
    level_to_index(v, lr.cell.o, idx);
    shown = sample_field_out_of_line<T>(p.color.second, idx);
  }
  colormap_rgb<T>(p.color.cap_map, (shown - p.color.cap_lo) * p.color.cap_inv_range, st.color);
  out.hit = true;
  out.first_cap = true;
  out.depth = lr.t_origin;
  out.normal = lr.entry.normal;
  shade_and_composite(p.shading, st, lr.entry.normal, dir, out);
  return out.alpha >= T(0.995);
}

/// Composites the background under what a ray found.
template <class T>
ISO_HD_INLINE void finish_ray(const TraceParams<T>& p, TraceResult<T>& out) {
  for (int ch = 0; ch < 3; ++ch) out.rgb[ch] += (T(1) - out.alpha) * p.shading.background[ch];
}

/// Casts one world-space ray against level `v` of a degree-D field, keeping the traversal's nodes in `Order`
/// (the same result either way: traverse.h).
template <class T, int D, TraversalOrder Order = TraversalOrder::nearest_in_place>
ISO_HD inline TraceResult<T> trace_ray(const LevelView& v, const TraceParams<T>& p, const Ray<T>& ray) {
  ISO_DCHECK(v.degree == D);  // the level's coefficients are laid out for its own degree
  TraceResult<T> out;
  out.depth = infinity_value<T>();
  LevelRay<T> lr;
  if (level_ray(v, p, ray, lr) && !(lr.entry.cap && trace_cap<T, D>(v, p, lr, ray.dir, out))) {
    detail::CellVisitor<T, D> visitor{v, p, lr.cell, ray.dir, T(0), lr.t_len, out, -infinity_value<T>(), lr.t_origin};
    traverse_level<Order>(v, lr.cell, p.isos, T(0), lr.t_len, p.cull, out.traversal, visitor);
  }
  finish_ray(p, out);
  return out;
}

/// What the error-bounded auto level adds to a ray's result.
template <class T>
struct LodTrace {
  int first_level = 0;  ///< the level of the first hit (0 without one)
  T err_px = T(0);      ///< the largest projected error of its hits against level 0, in pixels
};

/// The error-bounded auto level (FrameRequest::lod_pixels): casts `ray` from level `start` of `views` (every
/// level of the tree), the coarse levels traversed with their bounds widened by their error bounds. A coarse hit
/// is kept while its possible displacement against level 0 stays within p.lod.budget_px pixels; otherwise, and
/// wherever a candidate cell's coarse polynomial has no surface that level 0 may have, the ray goes on from that
/// cell at the next finer level, down to level 0 (exact). So no surface of level 0 is lost, and every kept hit's
/// error is known. The composite, the hit memory and the surfaces' armed state carry over between levels. Caps
/// come from level 0.
template <class T, int D, TraversalOrder Order = TraversalOrder::nearest_in_place>
ISO_HD inline TraceResult<T> trace_ray_lod(const LevelView* views, int start, const TraceParams<T>& p,
                                           const Ray<T>& ray, LodTrace<T>& lod_out) {
  TraceResult<T> out;
  out.depth = infinity_value<T>();
  LevelRay<T> lr;
  if (level_ray(views[0], p, ray, lr) && !(lr.entry.cap && trace_cap<T, D>(views[0], p, lr, ray.dir, out))) {
    const T cos_theta = dot(ray.dir, p.lod.forward);
    LodRayState<T> st;
    st.pixel_scale = p.lod.pixel_per_dist * cos_theta * cos_theta;
    T s_from = lr.t_origin;  // world distance where the current level starts
    T t_last_world = -infinity_value<T>();
    bool armed[4] = {true, true, true, true};
    for (int j = start; j >= 0; --j) {
      if (j != 0 && !level_ray(views[j], p, ray, lr)) break;
      if (j == 0 && start != 0 && !level_ray(views[0], p, ray, lr)) break;
      T t_lo = s_from - lr.t_origin;
      t_lo = t_lo > T(0) ? t_lo : T(0);
      if (!(t_lo <= lr.t_len)) break;
      const bool had_hit = out.hit;
      st.refine_at = T(-1);
      // Two visitors, not one helper for both: with a shared helper the device's double degree-3 kernel spilled
      // 56 B more (cuda/resource_budget.cmake).
      if (j > 0) {
        detail::CellVisitor<T, D, true> visitor{views[j], p, lr.cell, ray.dir, t_lo, lr.t_len, out,
                                                t_last_world - lr.t_origin, lr.t_origin};
        for (int i = 0; i < 4; ++i) visitor.armed[i] = armed[i];
        visitor.lod = &st;
        traverse_level<Order, true>(views[j], lr.cell, p.isos, t_lo, lr.t_len, p.cull, out.traversal, visitor);
        t_last_world = lr.t_origin + visitor.t_last;
        for (int i = 0; i < 4; ++i) armed[i] = visitor.armed[i];
      } else {
        detail::CellVisitor<T, D> visitor{views[0], p, lr.cell, ray.dir, t_lo, lr.t_len, out,
                                          t_last_world - lr.t_origin, lr.t_origin};
        for (int i = 0; i < 4; ++i) visitor.armed[i] = armed[i];
        traverse_level<Order>(views[0], lr.cell, p.isos, t_lo, lr.t_len, p.cull, out.traversal, visitor);
      }
      if (out.hit && !had_hit) lod_out.first_level = j;
      if (!(st.refine_at >= T(0))) break;
      s_from = lr.t_origin + st.refine_at;
    }
    lod_out.err_px = st.err_px;
  }
  finish_ray(p, out);
  return out;
}

}  // namespace iso
