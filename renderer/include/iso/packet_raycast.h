#pragma once
/// \file packet_raycast.h
/// CPU only: a packet of coherent rays (a small block of pixels) traced through a level's min/max pyramid
/// together, with the same hits as tracing each ray alone (raycast.h's trace_ray).
///
/// Why it is exact: every lane carries its own ray's per-axis slab parameters, derived from the root's by the
/// same averaging as traverse_level's, and crosses the same children (the same mid-plane walk, lane by lane).
/// The packet visits the children of a node in increasing crossing pattern n (0..7, before the sign-mask flip):
/// the children one ray crosses form a chain n₀ ⊂ n₁ ⊂ n₂ ⊂ n₃ of bit sets, so increasing n is that ray's own
/// front-to-back order, for every lane at once. A lane is dropped where it crosses nothing and stops at its
/// first opaque hit. What the lanes share is what does not depend on the ray: each node's bounds test, and each
/// cell's stored range, coefficient gather and range test (CellVisitor::gather_candidate), done once per packet
/// instead of once per ray; the ray polynomial and its roots stay per lane (CellVisitor::visit_gathered).
///
/// The lanes' loops are plain fixed-length loops over arrays, which the compiler turns into SIMD (AVX-512 or
/// AVX2 with -march=native, SSE2 without), with no intrinsics.

#include <cstdint>
#include <new>
#include <type_traits>

#include "iso/level_view.h"
#include "iso/raycast.h"
#include "iso/traverse.h"

namespace iso {

/// Visits, front to back per lane, the cells of `v` that each lane in `lanes` crosses inside [0, t_len[l]] and
/// whose bounds (and all ancestors' bounds) hold an isovalue. `cell(ci, cj, ck, cell_lanes, a0, a1)` gets the
/// lanes in the cell with their intervals a0[l], a1[l] and returns the lanes that are done. Every lane's ray has
/// sign mask `mask`. Counters are the packet's totals, as each lane alone would have counted them.
template <class T, int N, class CellFn>
inline void traverse_packet(const LevelView& v, const CellRay<T>* rays, const T* t_len, std::uint32_t lanes,
                            int mask, const IsoSet<T>& isos, bool cull, TraversalCounters& counters, CellFn&& cell) {
  static_assert(N >= 1 && N <= 32, "lane masks are 32 bits");
  struct Entry {
    int mip, i, j, k;
    std::uint32_t lanes;
    T t0[3][N], t1[3][N];
  };
  // Popping a node pushes at most 8 children (mip m − 1): at most 7 siblings left behind per pushing level.
  Entry stack[7 * (kMaxMips - 1) + 8];
  int top = 0;
  std::uint32_t active = lanes;
  {
    Entry& root = stack[top];
    root.mip = v.mip_count - 1;
    root.i = root.j = root.k = 0;
    root.lanes = lanes;
    for (int ax = 0; ax < 3; ++ax)
      for (int l = 0; l < N; ++l) root_slab(v, rays[l], ax, root.t0[ax][l], root.t1[ax][l]);
    counters.nodes += static_cast<unsigned>(__builtin_popcount(lanes));
    if (cull) {
      float lo, hi;
      node_bounds(v, root.mip, 0, 0, 0, 0, lo, hi);
      if (!isos.any_within(T(lo), T(hi))) return;
    }
    ++top;
  }
  while (top > 0) {
    // A copy: the children are pushed where it was.
    const Entry e = stack[--top];
    const std::uint32_t here = e.lanes & active;
    if (here == 0) continue;
    const int child_mip = e.mip - 1;
    const int* cd = child_mip >= 0 ? v.mip_dims[child_mip] : v.ncells;
    // Per lane, as traverse_level: the mid-plane parameters, the node's entry and exit, and the set of children
    // the walk crosses (bit n of cross[l]).
    T tm[3][N];
    std::uint32_t cross[N];
    for (int ax = 0; ax < 3; ++ax)
      for (int l = 0; l < N; ++l) tm[ax][l] = T(0.5) * (e.t0[ax][l] + e.t1[ax][l]);
    for (int l = 0; l < N; ++l) {
      T t_enter = e.t0[0][l] > e.t0[1][l] ? e.t0[0][l] : e.t0[1][l];
      t_enter = e.t0[2][l] > t_enter ? e.t0[2][l] : t_enter;
      t_enter = T(0) > t_enter ? T(0) : t_enter;
      T t_exit = e.t1[0][l] < e.t1[1][l] ? e.t1[0][l] : e.t1[1][l];
      t_exit = e.t1[2][l] < t_exit ? e.t1[2][l] : t_exit;
      t_exit = t_len[l] < t_exit ? t_len[l] : t_exit;
      // The walk crosses, after the half-spaces already behind the entry (n₀), the remaining mid-planes that
      // come before the exit, in increasing t; on a tie the higher axis first (traverse_level's `<=`). Written
      // without branches, so that the lanes run as SIMD: rank[a] counts the eligible axes crossed before a,
      // and the children crossed are n₀ plus each prefix of that order.
      const T m0 = tm[0][l], m1 = tm[1][l], m2 = tm[2][l];
      const int h0 = m0 < t_enter, h1 = m1 < t_enter, h2 = m2 < t_enter;
      const int n0 = h0 | (h1 << 1) | (h2 << 2);
      const int e0 = !h0 & (m0 <= t_exit), e1 = !h1 & (m1 <= t_exit), e2 = !h2 & (m2 <= t_exit);
      const int one_before_zero = m1 <= m0, two_before_zero = m2 <= m0, two_before_one = m2 <= m1;
      const int r0 = (e1 & one_before_zero) + (e2 & two_before_zero);
      const int r1 = (e0 & !one_before_zero) + (e2 & two_before_one);
      const int r2 = (e0 & !two_before_zero) + (e1 & !two_before_one);
      std::uint32_t crossed = 1u << n0;
      for (int k = 1; k <= 3; ++k) {
        const int prefix = (e0 & (r0 < k)) | ((e1 & (r1 < k)) << 1) | ((e2 & (r2 < k)) << 2);
        crossed |= 1u << (n0 | prefix);
      }
      cross[l] = crossed;
    }
    // Children in increasing n: every lane's own front-to-back order. Surviving nodes are pushed afterwards in
    // reverse, so the smallest n is popped first.
    int kept_n[8], kept_index[8][3];
    std::uint32_t kept_lanes[8];
    int kept = 0;
    // Transposed: the lanes crossing each child (one vector of 8 masks, built lane by lane).
    std::uint32_t crossing[8] = {};
    for (int l = 0; l < N; ++l)
      for (int n = 0; n < 8; ++n) crossing[n] |= ((cross[l] >> n) & 1u) << l;
    for (int n = 0; n < 8; ++n) {
      std::uint32_t in = crossing[n] & here & active;
      if (in == 0) continue;
      const int c = n ^ mask;
      const int ci = 2 * e.i + (c & 1), cj = 2 * e.j + ((c >> 1) & 1), ck = 2 * e.k + ((c >> 2) & 1);
      if (!(ci < cd[0] && cj < cd[1] && ck < cd[2])) continue;
      T a0[N], a1[N];
      for (int l = 0; l < N; ++l) {
        T lo = T(0), hi = t_len[l];
        for (int ax = 0; ax < 3; ++ax) {
          const bool far_half = (n >> ax) & 1;
          const T c0 = far_half ? tm[ax][l] : e.t0[ax][l], c1 = far_half ? e.t1[ax][l] : tm[ax][l];
          lo = c0 > lo ? c0 : lo;
          hi = c1 < hi ? c1 : hi;
        }
        a0[l] = lo;
        a1[l] = hi;
      }
      std::uint32_t open = 0;
      for (int l = 0; l < N; ++l) open |= (a0[l] <= a1[l] ? 1u : 0u) << l;
      in &= open;
      if (in == 0) continue;
      if (child_mip < 0) {
        counters.cells += static_cast<unsigned>(__builtin_popcount(in));
        active &= ~cell(ci, cj, ck, in, a0, a1);
        if (active == 0) return;
        continue;
      }
      counters.nodes += static_cast<unsigned>(__builtin_popcount(in));
      const long idx = ci + static_cast<long>(cd[0]) * (cj + static_cast<long>(cd[1]) * ck);
      if (cull) {
        float lo, hi;
        node_bounds(v, child_mip, ci, cj, ck, idx, lo, hi);
        if (!isos.any_within(T(lo), T(hi))) continue;
      }
      kept_n[kept] = n;
      kept_index[kept][0] = ci;
      kept_index[kept][1] = cj;
      kept_index[kept][2] = ck;
      kept_lanes[kept] = in;
      ++kept;
    }
    for (int q = kept - 1; q >= 0; --q) {
      ISO_DCHECK(top < static_cast<int>(sizeof(stack) / sizeof(stack[0])));
      Entry& child = stack[top++];
      const int n = kept_n[q];
      child.mip = child_mip;
      child.i = kept_index[q][0];
      child.j = kept_index[q][1];
      child.k = kept_index[q][2];
      child.lanes = kept_lanes[q];
      for (int ax = 0; ax < 3; ++ax) {
        const bool far_half = (n >> ax) & 1;
        for (int l = 0; l < N; ++l) {
          child.t0[ax][l] = far_half ? tm[ax][l] : e.t0[ax][l];
          child.t1[ax][l] = far_half ? e.t1[ax][l] : tm[ax][l];
        }
      }
    }
  }
}

/// The world rays of a packet, one array per component: the set-up loops over the lanes then compile to SIMD
/// (an array of Ray structs, or a loop that reads the camera through a reference a store might alias, does not).
template <class T, int N>
struct PacketRays {
  T origin[3][N], dir[3][N];

  /// Lane l: pixel_ray through pixel (px[l], py[l]) of `camera`.
  void set_pixels(const CameraFrame<T>& camera, const T* px, const T* py) {
    auto fill = [&](const CameraFrame<T>& c) {
      for (int l = 0; l < N; ++l) {
        const Ray<T> r = pixel_ray(c, px[l], py[l]);
        for (int ax = 0; ax < 3; ++ax) {
          origin[ax][l] = r.origin[ax];
          dir[ax][l] = r.dir[ax];
        }
      }
    };
    // Local copies whose projection is a known constant: pixel_ray's branch folds away inside the loop.
    CameraFrame<T> c = camera;
    if (c.orthographic) {
      c.orthographic = true;
      fill(c);
    } else {
      c.orthographic = false;
      fill(c);
    }
  }
  Ray<T> ray(int l) const {
    Ray<T> r;
    r.origin = Vec3<T>{origin[0][l], origin[1][l], origin[2][l]};
    r.dir = Vec3<T>{dir[0][l], dir[1][l], dir[2][l]};
    return r;
  }
};

/// Traces lanes [0, count) of `rays` through level `v` as one packet where they can go together, and writes each ray's
/// result to out[l], exactly as trace_ray would (with the traversal counters summed into `traversal` instead of
/// per ray). Lanes whose direction signs differ from the first inside lane's (a block straddling an axis plane
/// through the eye) are traced alone.
template <class T, int D, int N>
inline void trace_packet(const LevelView& v, const TraceParams<T>& p, const PacketRays<T, N>& rays, int count,
                         TraceResult<T>* out, TraversalCounters& traversal) {
  static_assert(N >= 1 && N <= 32, "lane masks are 32 bits");
  ISO_DCHECK(v.degree == D && count >= 1 && count <= N);
  using Visitor = detail::CellVisitor<T, D>;
  static_assert(std::is_trivially_destructible_v<Visitor>, "visitors are built in place and never destroyed");
  // Every lane's level ray (lanes past `count` hold copies and stay out of every mask), one array per component
  // again, so that the loop is SIMD; then the cell rays the traversal and the visitors read.
  T o[3][N], d[3][N], inv[3][N], t_origin[N], t_len[N];
  int sign[N], inside[N];
  ClipEntry<T> entry[N];
  for (int l = 0; l < N; ++l) {
    LevelRay<T> lr;
    inside[l] = level_ray(v, p, rays.ray(l), lr) ? 1 : 0;
    for (int ax = 0; ax < 3; ++ax) {
      o[ax][l] = lr.cell.o[ax];
      d[ax][l] = lr.cell.d[ax];
      inv[ax][l] = lr.cell.inv[ax];
    }
    sign[l] = lr.cell.sign_mask;
    t_origin[l] = lr.t_origin;
    t_len[l] = lr.t_len;
    entry[l] = lr.entry;
  }
  CellRay<T> cell[N];
  for (int l = 0; l < N; ++l) {
    for (int ax = 0; ax < 3; ++ax) {
      cell[l].o[ax] = o[ax][l];
      cell[l].d[ax] = d[ax][l];
      cell[l].inv[ax] = inv[ax][l];
    }
    cell[l].sign_mask = sign[l];
  }
  alignas(Visitor) unsigned char storage[N][sizeof(Visitor)];
  Visitor* visitor[N];
  std::uint32_t lanes = 0;
  int mask = -1;
  for (int l = 0; l < N; ++l) {
    if (l < count) {
      out[l] = TraceResult<T>{};
      out[l].depth = infinity_value<T>();
    }
    if (l >= count || !inside[l]) {
      visitor[l] = nullptr;
      continue;
    }
    if (entry[l].cap) {
      // A cap at the lane's entry (trace_ray's rule): an opaque one ends the lane before any traversal.
      LevelRay<T> lr;
      lr.cell = cell[l];
      lr.t_origin = t_origin[l];
      lr.entry = entry[l];
      if (trace_cap<T, D>(v, p, lr, rays.ray(l).dir, out[l])) {
        visitor[l] = nullptr;
        continue;
      }
    }
    visitor[l] = new (storage[l]) Visitor{v, p, cell[l], rays.ray(l).dir, T(0), t_len[l], out[l],
                                          -infinity_value<T>(), t_origin[l]};
    if (mask < 0) mask = cell[l].sign_mask;
    if (cell[l].sign_mask == mask) {
      lanes |= 1u << l;
    } else {
      traverse_level(v, cell[l], p.isos, T(0), t_len[l], p.cull, traversal, *visitor[l]);
    }
  }
  if (lanes != 0) {
    // Per cell: what does not depend on the ray once, then each lane's polynomial.
    struct CellStep {
      const LevelView& v;
      const TraceParams<T>& p;
      Visitor* const* visitor;
      std::uint32_t operator()(int ci, int cj, int ck, std::uint32_t in, const T* a0, const T* a1) const {
        T c[Visitor::kCoefs];
        T lo, hi;
        if (!Visitor::gather_candidate(v, p, ci, cj, ck, c, lo, hi)) return 0;
        std::uint32_t done = 0;
        for (std::uint32_t m = in; m != 0; m &= m - 1) {
          const int l = __builtin_ctz(m);
          if (visitor[l]->visit_gathered(c, lo, hi, ci, cj, ck, a0[l], a1[l])) done |= 1u << l;
        }
        return done;
      }
    };
    traverse_packet<T, N>(v, cell, t_len, lanes, mask, p.isos, p.cull, traversal, CellStep{v, p, visitor});
  }
  for (int l = 0; l < count; ++l) finish_ray(p, out[l]);
}

}  // namespace iso
