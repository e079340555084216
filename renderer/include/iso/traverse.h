#pragma once
/// \file traverse.h
/// Front-to-back traversal of a level's min/max pyramid along a ray, culling every node whose bounds hold none
/// of the isovalues, and handing each surviving cell with its ray interval to a visitor.
///
/// Works in the level's cell coordinates, where cell k spans [k, k+1] per axis. Children of a node are visited
/// in increasing (child index XOR direction-sign mask): along a ray the cell coordinates only increase after that
/// reflection, so this order is front to back (the idea behind Revelles et al.'s parametric traversal), and each
/// child's own slab test gives its [t_in, t_out].

#include "iso/hd.h"
#include "iso/level_view.h"
#include "iso/vec.h"

namespace iso {

/// Up to four isovalues tested together against node bounds.
template <class T>
struct IsoSet {
  int count = 0;
  T value[4] = {0, 0, 0, 0};
  ISO_HD_INLINE bool any_within(T lo, T hi) const {
    for (int i = 0; i < count; ++i)
      if (value[i] >= lo && value[i] <= hi) return true;
    return false;
  }
};

/// A ray in a level's cell coordinates. Direction components that are exactly zero are replaced by a tiny value of
/// the same sign, so slab tests never compute 0·∞ for rays that run exactly along cell faces.
template <class T>
struct CellRay {
  Vec3<T> o, d, inv;
  int sign_mask = 0;
};

template <class T>
ISO_HD_INLINE CellRay<T> make_cell_ray(Vec3<T> o, Vec3<T> d) {
  CellRay<T> r;
  r.o = o;
  const T tiny = sizeof(T) == 4 ? T(1e-20) : T(1e-100);
  for (int ax = 0; ax < 3; ++ax) {
    T v = d[ax];
    if (v < tiny && v > -tiny) v = v < T(0) ? -tiny : tiny;  // signed zero keeps its side
    r.d[ax] = v;
    r.inv[ax] = T(1) / v;
    if (v < T(0)) r.sign_mask |= 1 << ax;
  }
  return r;
}

/// Ray interval inside the box [lo, hi], intersected with [t_min, t_max]; false when empty.
template <class T>
ISO_HD_INLINE bool slab(const CellRay<T>& r, Vec3<T> lo, Vec3<T> hi, T t_min, T t_max, T& t0, T& t1) {
  t0 = t_min;
  t1 = t_max;
  for (int ax = 0; ax < 3; ++ax) {
    T a = (lo[ax] - r.o[ax]) * r.inv[ax];
    T b = (hi[ax] - r.o[ax]) * r.inv[ax];
    if (a > b) {
      T tmp = a;
      a = b;
      b = tmp;
    }
    t0 = a > t0 ? a : t0;
    t1 = b < t1 ? b : t1;
  }
  return t0 <= t1;
}

/// Traversal counters for frame statistics.
struct TraversalCounters {
  unsigned nodes = 0;  ///< pyramid nodes tested
  unsigned cells = 0;  ///< cells handed to the visitor
};

/// Visits, front to back, every cell whose block bounds (and all ancestors' bounds) hold an isovalue, calling
/// visit(ci, cj, ck, t0, t1) with the cell's ray interval clipped to [t_min, t_max]. The visitor returns true to
/// stop. With `cull` false every cell the ray crosses is visited (the "no optimisation" baseline).
template <class T, class Visitor>
ISO_HD inline void traverse_level(const LevelView& v, const CellRay<T>& ray, const IsoSet<T>& isos, T t_min, T t_max,
                                  bool cull, TraversalCounters& counters, Visitor&& visit) {
  struct Entry {
    int mip, i, j, k;
  };
  Entry stack[8 * kMaxMips + 8];
  int top = 0;
  stack[top++] = Entry{v.mip_count - 1, 0, 0, 0};
  const Vec3<T> ncells{T(v.ncells[0]), T(v.ncells[1]), T(v.ncells[2])};
  while (top > 0) {
    Entry e = stack[--top];
    ++counters.nodes;
    // Culling by the node's bounds.
    const int* md = v.mip_dims[e.mip];
    const long idx = e.i + static_cast<long>(md[0]) * (e.j + static_cast<long>(md[1]) * e.k);
    if (cull && !isos.any_within(T(v.mip_min[e.mip][idx]), T(v.mip_max[e.mip][idx]))) continue;
    // Children: cells (2 per axis) below mip 0, else nodes of mip − 1.
    const int child_mip = e.mip - 1;
    const T child_size = child_mip < 0 ? T(1) : T(2 << child_mip);  // in cells
    const int cmask = ray.sign_mask;
    if (child_mip < 0) {
      for (int n = 0; n < 8; ++n) {
        const int c = n ^ cmask;
        const int ci = 2 * e.i + (c & 1), cj = 2 * e.j + ((c >> 1) & 1), ck = 2 * e.k + ((c >> 2) & 1);
        if (ci >= v.ncells[0] || cj >= v.ncells[1] || ck >= v.ncells[2]) continue;
        T t0, t1;
        const Vec3<T> lo{T(ci), T(cj), T(ck)};
        if (!slab(ray, lo, lo + Vec3<T>{T(1), T(1), T(1)}, t_min, t_max, t0, t1)) continue;
        ++counters.cells;
        if (visit(ci, cj, ck, t0, t1)) return;
      }
      continue;
    }
    const int* cd = v.mip_dims[child_mip];
    // Push in reverse front-to-back order so the nearest child is popped first.
    for (int n = 7; n >= 0; --n) {
      const int c = n ^ cmask;
      const int ci = 2 * e.i + (c & 1), cj = 2 * e.j + ((c >> 1) & 1), ck = 2 * e.k + ((c >> 2) & 1);
      if (ci >= cd[0] || cj >= cd[1] || ck >= cd[2]) continue;
      Vec3<T> lo{T(ci) * child_size, T(cj) * child_size, T(ck) * child_size};
      Vec3<T> hi = lo + Vec3<T>{child_size, child_size, child_size};
      // Clamp to the grid so the slab is tight at the far borders.
      for (int ax = 0; ax < 3; ++ax) hi[ax] = hi[ax] < ncells[ax] ? hi[ax] : ncells[ax];
      T t0, t1;
      if (!slab(ray, lo, hi, t_min, t_max, t0, t1)) continue;
      stack[top++] = Entry{child_mip, ci, cj, ck};
    }
  }
}

}  // namespace iso
