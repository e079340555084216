#pragma once
/// \file traverse.h
/// Front-to-back traversal of a level's min/max pyramid along a ray, culling every node whose bounds hold none
/// of the isovalues, and handing each surviving cell with its ray interval to a visitor.
///
/// Works in the level's cell coordinates, where cell k spans [k, k+1] per axis. Parametric, after Revelles et
/// al.: a node carries its per-axis slab entry and exit parameters; its mid-planes' parameters are their
/// averages, and the children the ray crosses (at most four) follow in the order the ray crosses those
/// mid-planes, front to back, without a slab test per child. The child index is that crossing pattern XOR the
/// direction-sign mask.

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

/// A ray in a level's cell coordinates. Direction components that are exactly zero are replaced by a tiny value,
/// so slab tests never compute 0·∞ for rays that run exactly along cell faces.
template <class T>
struct CellRay {
  Vec3<T> o, d, inv;
  int sign_mask = 0;
};

/// `toward` decides the sign of zero components: they point towards it (e.g. the box's middle), so a ray that
/// lies exactly on a box face counts as inside, on either face.
template <class T>
ISO_HD_INLINE CellRay<T> make_cell_ray(Vec3<T> o, Vec3<T> d, Vec3<T> toward) {
  CellRay<T> r;
  r.o = o;
  const T tiny = sizeof(T) == 4 ? T(1e-20) : T(1e-100);
  for (int ax = 0; ax < 3; ++ax) {
    T v = d[ax];
    if (v < tiny && v > -tiny) v = toward[ax] < o[ax] ? -tiny : tiny;
    r.d[ax] = v;
    r.inv[ax] = T(1) / v;
    if (v < T(0)) r.sign_mask |= 1 << ax;
  }
  return r;
}

/// The same with zero components turned towards +∞ (for boxes the origin is not on the far face of).
template <class T>
ISO_HD_INLINE CellRay<T> make_cell_ray(Vec3<T> o, Vec3<T> d) {
  const T big = sizeof(T) == 4 ? T(1e30) : T(1e300);
  return make_cell_ray(o, d, Vec3<T>{big, big, big});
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

/// Where `ray` enters (t0) and leaves (t1) the root node's slab along axis `ax`: the root spans
/// 2^mip_count cells per axis, from 0.
template <class T>
ISO_HD_INLINE void root_slab(const LevelView& v, const CellRay<T>& ray, int ax, T& t0, T& t1) {
  const T size = T(2 << (v.mip_count - 1));
  const T a = (T(0) - ray.o[ax]) * ray.inv[ax], b = (size - ray.o[ax]) * ray.inv[ax];
  t0 = a < b ? a : b;
  t1 = a < b ? b : a;
}

/// Traversal counters for frame statistics.
struct TraversalCounters {
  unsigned nodes = 0;  ///< pyramid nodes tested
  unsigned cells = 0;  ///< cells handed to the visitor
};

/// How traverse_level keeps its nodes. Both visit the same nodes and cells in the same order, so they give the
/// same frame bit for bit (tests/renderer/traversal_order_test.cpp renders the golden and hard cases both ways).
enum class TraversalOrder {
  /// The CPU's: the nearest surviving child is expanded straight away instead of going through the stack. A pop
  /// right after its push reads an entry still in the store buffer, a stall that cost ~15% of the traversal's
  /// time.
  nearest_in_place,
  /// The GPU's (cuda_backend.cu names it): every surviving child goes through the stack. On the device the extra
  /// entry kept in registers made double degree 3 spill 316 B more (cuda/resource_budget.cmake).
  plain_stack,
};

/// Whether node `idx` of mip `m` may hold an isovalue: its bounds, widened by its error bound against level 0
/// when `Widen` (the error-bounded auto level's coarse traversal: a node level 0 has a surface in is never
/// culled; LevelView::mip_err).
template <bool Widen, class T>
ISO_HD_INLINE bool node_may_hold(const LevelView& v, const IsoSet<T>& isos, int m, int i, int j, int k, long idx) {
  float flo, fhi;
  node_bounds(v, m, i, j, k, idx, flo, fhi);
  T lo = T(flo), hi = T(fhi);
  if (Widen && v.mip_err[m] != nullptr) {
    const T e = T(v.mip_err[m][idx]);
    lo -= e;
    hi += e;
  }
  return isos.any_within(lo, hi);
}

/// Visits, front to back, every cell whose block bounds (and all ancestors' bounds) hold an isovalue, calling
/// visit(ci, cj, ck, t0, t1) with the cell's ray interval clipped to [t_min, t_max]. The visitor returns true to
/// stop. With `cull` false every cell the ray crosses is visited (the "no optimisation" baseline). `Widen`: the
/// bounds are widened by the level's error bounds (node_may_hold).
///
/// Parametric (Revelles et al.): each stack entry carries the per-axis entry and exit parameters of its node,
/// taken in the order the ray meets them; a child's are the parent's or the mid-plane's, and the mid-plane's is
/// their average (t is linear in position), so no child needs a slab test of its own.
template <TraversalOrder Order = TraversalOrder::nearest_in_place, bool Widen = false, class T, class Visitor>
ISO_HD inline void traverse_level(const LevelView& v, const CellRay<T>& ray, const IsoSet<T>& isos, T t_min, T t_max,
                                  bool cull, TraversalCounters& counters, Visitor&& visit) {
  struct Entry {
    int mip, i, j, k;
    T t0[3], t1[3];  // per axis: where the ray enters and leaves the node's slab
  };
  // Depth first. Popping a node of mip m ≥ 1 pushes at most 4 children (mip m − 1), so each of the at most
  // kMaxMips − 1 pushing levels leaves at most 3 siblings behind: at most 3·(kMaxMips − 1) + 1 entries. (The
  // stacks of this function and of the root finder are most of a GPU thread's stack frame: cuda/README.md.)
  Entry stack[3 * (kMaxMips - 1) + 1];
  int top = 0;
  {
    Entry root;
    root.mip = v.mip_count - 1;
    root.i = root.j = root.k = 0;
    for (int ax = 0; ax < 3; ++ax) root_slab(v, ray, ax, root.t0[ax], root.t1[ax]);
    ++counters.nodes;
    if (cull && !node_may_hold<Widen>(v, isos, root.mip, 0, 0, 0, 0)) return;
    stack[top++] = root;
  }
  const int mask = ray.sign_mask;
  // The node to expand next: see TraversalOrder.
  constexpr bool kExpandNearestInPlace = Order == TraversalOrder::nearest_in_place;
  while (top > 0) {
    Entry e = stack[--top];
    for (;;) {
      // Nodes expanded have passed their bounds test already: culled children are never kept.
      T tm[3];
      for (int ax = 0; ax < 3; ++ax) tm[ax] = T(0.5) * (e.t0[ax] + e.t1[ax]);
      const int child_mip = e.mip - 1;
      const int* cd = child_mip >= 0 ? v.mip_dims[child_mip] : v.ncells;
      // The children the ray crosses, in order (Revelles et al.): start with the half-spaces already behind the
      // entry point, then cross the remaining mid-planes in increasing t while they come before the exit.
      T t_enter = e.t0[0] > e.t0[1] ? e.t0[0] : e.t0[1];
      t_enter = e.t0[2] > t_enter ? e.t0[2] : t_enter;
      t_enter = t_min > t_enter ? t_min : t_enter;
      T t_exit = e.t1[0] < e.t1[1] ? e.t1[0] : e.t1[1];
      t_exit = e.t1[2] < t_exit ? e.t1[2] : t_exit;
      t_exit = t_max < t_exit ? t_max : t_exit;
      int n = 0;
      for (int ax = 0; ax < 3; ++ax)
        if (tm[ax] < t_enter) n |= 1 << ax;
      // The nearest surviving child goes to `next`; the others are pushed nearest first, then reversed in place so
      // that the nearest of them is popped first.
      const int base = top;
      int count = 0;
      bool have_next = false;
      Entry next;
      for (;;) {
        // n's bit a set: the far half along axis a in the ray's order; the child's index flips by the sign mask.
        const int c = n ^ mask;
        Entry child;
        child.mip = child_mip;
        child.i = 2 * e.i + (c & 1);
        child.j = 2 * e.j + ((c >> 1) & 1);
        child.k = 2 * e.k + ((c >> 2) & 1);
        if (child.i < cd[0] && child.j < cd[1] && child.k < cd[2]) {
          T a0 = t_min, a1 = t_max;
          for (int ax = 0; ax < 3; ++ax) {
            const bool far_half = (n >> ax) & 1;
            child.t0[ax] = far_half ? tm[ax] : e.t0[ax];
            child.t1[ax] = far_half ? e.t1[ax] : tm[ax];
            a0 = child.t0[ax] > a0 ? child.t0[ax] : a0;
            a1 = child.t1[ax] < a1 ? child.t1[ax] : a1;
          }
          if (a0 <= a1) {
            if (child_mip < 0) {
              ++counters.cells;
              if (visit(child.i, child.j, child.k, a0, a1)) return;
            } else {
              ++counters.nodes;
              const long idx = child.i + static_cast<long>(cd[0]) * (child.j + static_cast<long>(cd[1]) * child.k);
              if (!cull || node_may_hold<Widen>(v, isos, child_mip, child.i, child.j, child.k, idx)) {
                if (kExpandNearestInPlace && !have_next) {
                  next = child;
                  have_next = true;
                } else {
                  ISO_DCHECK(top < static_cast<int>(sizeof(stack) / sizeof(stack[0])));
                  stack[top++] = child;
                  ++count;
                }
              }
            }
          }
        }
        // The next mid-plane the ray crosses inside this node.
        int next_axis = -1;
        T best = t_exit;
        for (int ax = 0; ax < 3; ++ax)
          if (!((n >> ax) & 1) && tm[ax] <= best) {
            best = tm[ax];
            next_axis = ax;
          }
        if (next_axis < 0) break;
        n |= 1 << next_axis;
      }
      for (int a = base, b = base + count - 1; a < b; ++a, --b) {
        const Entry tmp = stack[a];
        stack[a] = stack[b];
        stack[b] = tmp;
      }
      if (!(kExpandNearestInPlace && have_next)) break;
      e = next;
    }
  }
}

}  // namespace iso
