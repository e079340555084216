#pragma once
// Owning handles for device and pinned host memory (grow-only reuse across frames: first-touch and allocation
// costs are paid once), the one CUDA error check, which throws with the error's name and text, and the CUDA
// runtime as the resident trees' TreeDevice.
#include <cuda_runtime.h>

#include <cstddef>
#include <stdexcept>
#include <string>
#include <utility>

#include "tree_device.h"

namespace iso::cuda {

inline void check(cudaError_t e, const char* what) {
  if (e != cudaSuccess) {
    // The runtime also keeps a failed call's error as this host thread's last error, which a later
    // cudaGetLastError() (the launch check) would report again: cleared here, so that an out-of-memory on one
    // frame does not fail the next frame rendered on this thread. (Sticky errors, a broken context, stay.)
    cudaGetLastError();
    throw std::runtime_error(std::string("CUDA: ") + what + ": " + cudaGetErrorName(e) + ": " + cudaGetErrorString(e));
  }
}

/// cudaMalloc'ed bytes, freed with the handle.
template <bool Pinned>
class CudaMemory {
 public:
  CudaMemory() = default;
  ~CudaMemory() { release(); }
  CudaMemory(CudaMemory&& o) noexcept : p_(std::exchange(o.p_, nullptr)), n_(std::exchange(o.n_, 0)) {}
  CudaMemory& operator=(CudaMemory&& o) noexcept {
    if (this != &o) {
      release();
      p_ = std::exchange(o.p_, nullptr);
      n_ = std::exchange(o.n_, 0);
    }
    return *this;
  }
  CudaMemory(const CudaMemory&) = delete;
  CudaMemory& operator=(const CudaMemory&) = delete;

  /// Exactly `bytes` (the old contents are gone).
  void allocate(std::size_t bytes) {
    release();
    if (bytes == 0) return;
    const cudaError_t e = Pinned ? cudaMallocHost(&p_, bytes) : cudaMalloc(&p_, bytes);
    if (e != cudaSuccess) {
      p_ = nullptr;
      check(e, (std::string(Pinned ? "cudaMallocHost of " : "cudaMalloc of ") + std::to_string(bytes) + " bytes").c_str());
    }
    n_ = bytes;
  }
  /// At least `bytes`, reallocating only to grow.
  void reserve(std::size_t bytes) {
    if (bytes > n_) allocate(bytes);
  }
  void* get() const { return p_; }
  std::size_t size() const { return n_; }

 private:
  void release() {
    if (p_) {
      if (Pinned) cudaFreeHost(p_);
      else cudaFree(p_);
    }
    p_ = nullptr;
    n_ = 0;
  }
  void* p_ = nullptr;
  std::size_t n_ = 0;
};

using DeviceBuffer = CudaMemory<false>;
using PinnedBuffer = CudaMemory<true>;

/// The runtime on the calling thread's current device (cudaMalloc, cudaMemsetAsync, cudaMemcpyAsync, each
/// through check()) as the resident trees' device: stateless, one for the process (cuda_tree_device.cpp).
TreeDevice& cuda_tree_device();

}  // namespace iso::cuda
