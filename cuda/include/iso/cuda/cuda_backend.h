#pragma once
/// \file cuda_backend.h
/// The CUDA backend behind the renderer's Backend interface. This header is plain C++ (no CUDA types), so the
/// server and the tools include it without nvcc; only cuda/src/*.cu see the runtime API. The same pixel body as
/// the CPU backend (iso/pixel_kernel.h) runs with one thread per pixel and one 16×16 block per tile.
///
/// Render trees are uploaded once per device and stay resident, shared by every session: each level is one
/// device buffer (coefficients, then its min/max pyramid and cell ranges, at offsets) filled by one copy of the
/// level's host buffer (Level::storage). A fixed-level frame uploads only its level; auto-LOD uploads the tree's
/// other levels on first use. A device memory budget evicts the least recently used trees no frame is using.
/// Several frames are in flight at once (frames_in_flight()), each on its own stream, in bands of tile rows so a
/// cancel takes effect between bands. The caller's Frame is moved to pinned host memory on its first render
/// (Frame::use_memory), and the readback copies into it directly. The kernels' stack limit is set once, when the
/// backend starts, from their local size.

#include <cstddef>
#include <memory>
#include <string>

#include "iso/backend.h"

namespace iso::cuda {

/// Whether CUDA device `device` can be used, and what it is; never throws.
struct DeviceInfo {
  bool available = false;
  std::string why;   ///< when unavailable: "no CUDA device (cudaErrorInsufficientDriver: ...)" or similar
  std::string name;  ///< "NVIDIA H100 80GB HBM3"
  int sm = 0;        ///< compute capability × 10 (90 on an H100)
  std::size_t total_bytes = 0, free_bytes = 0;
  /// The render kernels' local memory (stack frame and spills) per thread, the largest of any instantiation, and
  /// that times the threads the device holds at once: what the backend sets aside when it sets the stack limit
  /// at start (computed; the backend's device() reports what the driver really took).
  std::size_t kernel_local_bytes_per_thread = 0, kernel_local_bytes = 0;
  /// The device's stack limit now (cudaLimitStackSize): the backend sets it to the kernels' local size at start,
  /// and a larger figure after a frame would mean a launch grew it (the benchmark records both).
  std::size_t stack_limit_bytes = 0;
};
DeviceInfo probe_device(int device = 0);

/// True when this build contains the CUDA backend (nvcc was found at configure time).
bool compiled_in();

struct CudaOptions {
  int device = 0;
  /// Device bytes for resident trees; 0: 80% of what is free once the kernels' stack is set aside (the backend
  /// sets the stack limit from their local size when it starts, so no launch grows it mid-frame) and the frame
  /// slots' allowance is taken off. A budget that does not fit there makes make_cuda_backend throw.
  std::size_t memory_budget = 0;
};

/// The CUDA backend on `options.device`. Throws std::runtime_error saying why when there is no usable device.
std::unique_ptr<Backend> make_cuda_backend(const CudaOptions& options = {});

}  // namespace iso::cuda
