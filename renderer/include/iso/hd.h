#pragma once
/// \file hd.h
/// Portability macros for the per-ray code that runs unchanged on the CPU and, later, under nvcc.
/// Modelled on pbrt-v4's PBRT_CPU_GPU: ISO_HD is `__host__ __device__` only when nvcc compiles.

#if defined(__CUDACC__)
#define ISO_HD __host__ __device__
#define ISO_HD_INLINE __host__ __device__ __forceinline__
#else
#define ISO_HD
#define ISO_HD_INLINE inline
#endif

/// ISO_HD_INLINE, and inlined on the host whatever the compiler's size heuristics say: for the per-ray steps
/// that the CPU's packets call in loops over their lanes, which compile to SIMD only once the body is inlined.
#if defined(__CUDACC__)
#define ISO_HD_FORCE_INLINE __host__ __device__ __forceinline__
#elif defined(__GNUC__) || defined(__clang__)
#define ISO_HD_FORCE_INLINE inline __attribute__((always_inline))
#else
#define ISO_HD_FORCE_INLINE inline
#endif

/// A rarely taken branch of the per-ray code kept out of line (the colouring of a hit): inlined on the device,
/// its registers add to the traversal loop's pressure (double d3 spilled 1.1 KB more); inlined on the host, it
/// changes how the compiler contracts the hit's arithmetic into FMAs, and frames that never take it differed in
/// the last bit of their normals.
#if defined(__CUDACC__)
#define ISO_HD_COLD __host__ __device__ __noinline__
#elif defined(__GNUC__) || defined(__clang__)
#define ISO_HD_COLD inline __attribute__((noinline, cold))
#else
#define ISO_HD_COLD inline
#endif

#if defined(__CUDA_ARCH__)
#define ISO_IS_GPU_CODE 1
#else
#define ISO_IS_GPU_CODE 0
#endif

/// ISO_DCHECK(cond): an internal invariant of the per-ray code (stack bounds, the level's degree against the
/// template's). Device code: `assert` (which NDEBUG also removes). Host debug builds (NDEBUG not defined): prints
/// the condition with file:line and aborts, so a broken invariant stops the test that hit it. Release host
/// builds: nothing, so the hot loops pay nothing.
#if defined(__CUDA_ARCH__)
#include <cassert>
#define ISO_DCHECK(cond) assert(cond)
#elif !defined(NDEBUG)
#include <cstdio>
#include <cstdlib>
namespace iso::detail {
[[noreturn]] inline void dcheck_failed(const char* cond, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: ISO_DCHECK(%s) failed\n", file, line, cond);
  std::abort();
}
}  // namespace iso::detail
#define ISO_DCHECK(cond) ((cond) ? static_cast<void>(0) : ::iso::detail::dcheck_failed(#cond, __FILE__, __LINE__))
#else
#define ISO_DCHECK(cond) static_cast<void>(0)
#endif
