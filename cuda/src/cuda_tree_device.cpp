// The CUDA runtime as the resident trees' TreeDevice (device_memory.h): the calls resident_trees.cpp made
// itself before it became plain C++, with the same checks and messages.
#include <cuda_runtime.h>

#include <string>

#include "device_memory.h"

namespace iso::cuda {
namespace {

class CudaTreeDevice final : public TreeDevice {
 public:
  void* allocate(std::size_t bytes) override {
    void* p = nullptr;
    check(cudaMalloc(&p, bytes), ("cudaMalloc of " + std::to_string(bytes) + " bytes").c_str());
    return p;
  }
  void free(void* p) noexcept override { cudaFree(p); }
  void memset_async(void* p, int value, std::size_t bytes, DeviceStream stream, const char* what) override {
    check(cudaMemsetAsync(p, value, bytes, stream), what);
  }
  void copy_to_device_async(void* dst, const void* src, std::size_t bytes, DeviceStream stream,
                            const char* what) override {
    check(cudaMemcpyAsync(dst, src, bytes, cudaMemcpyHostToDevice, stream), what);
  }
  void synchronize(DeviceStream stream, const char* what) override { check(cudaStreamSynchronize(stream), what); }
  void drain(DeviceStream stream) noexcept override {
    cudaStreamSynchronize(stream);
    cudaGetLastError();
  }
};

}  // namespace

TreeDevice& cuda_tree_device() {
  // Constructed at the first backend's start, so destroyed after every backend built later (static or not).
  static CudaTreeDevice device;
  return device;
}

}  // namespace iso::cuda
