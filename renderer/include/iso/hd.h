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

#if defined(__CUDA_ARCH__)
#define ISO_IS_GPU_CODE 1
#else
#define ISO_IS_GPU_CODE 0
#endif
