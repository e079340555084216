#pragma once
/// \file vec.h
/// A minimal 3-vector for the per-ray code (host and device).

#include <cmath>

#include "iso/hd.h"

namespace iso {

template <class T>
struct Vec3 {
  T x, y, z;
  ISO_HD_INLINE T operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  ISO_HD_INLINE T& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
};

template <class T> ISO_HD_INLINE Vec3<T> operator+(Vec3<T> a, Vec3<T> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <class T> ISO_HD_INLINE Vec3<T> operator-(Vec3<T> a, Vec3<T> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <class T> ISO_HD_INLINE Vec3<T> operator-(Vec3<T> a) { return {-a.x, -a.y, -a.z}; }
template <class T> ISO_HD_INLINE Vec3<T> operator*(Vec3<T> a, T s) { return {a.x * s, a.y * s, a.z * s}; }
template <class T> ISO_HD_INLINE Vec3<T> operator*(T s, Vec3<T> a) { return {a.x * s, a.y * s, a.z * s}; }
template <class T> ISO_HD_INLINE Vec3<T> mul(Vec3<T> a, Vec3<T> b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
template <class T> ISO_HD_INLINE T dot(Vec3<T> a, Vec3<T> b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
template <class T> ISO_HD_INLINE Vec3<T> cross(Vec3<T> a, Vec3<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <class T> ISO_HD_INLINE T length(Vec3<T> a) { return std::sqrt(dot(a, a)); }
template <class T> ISO_HD_INLINE Vec3<T> normalize(Vec3<T> a) {
  T l = length(a);
  return l > T(0) ? a * (T(1) / l) : a;
}
template <class U, class T> ISO_HD_INLINE Vec3<U> cast(Vec3<T> a) {
  return {static_cast<U>(a.x), static_cast<U>(a.y), static_cast<U>(a.z)};
}

}  // namespace iso
