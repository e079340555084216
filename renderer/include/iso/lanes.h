#pragma once
/// \file lanes.h
/// Four lanes of T for the small fixed-size products of the cell polynomial. On the host they are GCC/Clang
/// vector types (one SSE/AVX register); in device code, and with other compilers, a plain struct with the same
/// operations, so the per-ray code stays one source.

#include "iso/hd.h"

namespace iso {

#if (defined(__GNUC__) || defined(__clang__)) && !ISO_IS_GPU_CODE && !defined(__CUDACC__)
template <class T>
struct LaneType {
  typedef T type __attribute__((vector_size(4 * sizeof(T))));
};
template <class T>
using Lanes4 = typename LaneType<T>::type;
template <class T>
ISO_HD_INLINE Lanes4<T> lanes_zero() {
  return Lanes4<T>{T(0), T(0), T(0), T(0)};
}
template <class T>
ISO_HD_INLINE Lanes4<T> lanes_fma(Lanes4<T> acc, Lanes4<T> a, T s) {
  return acc + a * s;
}
template <class T>
ISO_HD_INLINE Lanes4<T> lanes_make(T a, T b, T c, T d) {
  return Lanes4<T>{a, b, c, d};
}
#else
template <class T>
struct Lanes4 {
  T v[4];
  ISO_HD_INLINE T operator[](int i) const { return v[i]; }
  ISO_HD_INLINE T& operator[](int i) { return v[i]; }
};
template <class T>
ISO_HD_INLINE Lanes4<T> lanes_zero() {
  return Lanes4<T>{{T(0), T(0), T(0), T(0)}};
}
template <class T>
ISO_HD_INLINE Lanes4<T> lanes_fma(Lanes4<T> acc, Lanes4<T> a, T s) {
  for (int i = 0; i < 4; ++i) acc.v[i] += a.v[i] * s;
  return acc;
}
template <class T>
ISO_HD_INLINE Lanes4<T> lanes_make(T a, T b, T c, T d) {
  return Lanes4<T>{{a, b, c, d}};
}
#endif

}  // namespace iso
