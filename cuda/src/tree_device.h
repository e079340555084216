#pragma once
// The device calls the resident trees make (resident_trees.h), behind a small interface so that their logic is
// plain C++: the CUDA backend supplies the runtime (cuda_tree_device(), device_memory.h), the CPU tests a fake
// device (tests/cuda/resident_trees_test.cpp). No CUDA header here.
#include <cstddef>
#include <utility>

struct CUstream_st;  // the CUDA runtime's opaque stream (cudaStream_t is CUstream_st*), only ever passed through

namespace iso::cuda {

using DeviceStream = CUstream_st*;

/// Device memory and the stream-ordered calls on it that an upload needs. Every call but free() and drain()
/// throws std::runtime_error naming `what` (or the size, for allocate) when the device reports an error, with the
/// error cleared so that a later call does not report it again.
class TreeDevice {
 public:
  virtual ~TreeDevice() = default;
  /// `bytes` (> 0) of device memory.
  virtual void* allocate(std::size_t bytes) = 0;
  virtual void free(void* p) noexcept = 0;
  virtual void memset_async(void* p, int value, std::size_t bytes, DeviceStream stream, const char* what) = 0;
  /// Host to device, ordered on `stream`; `src` must stay valid until the stream is synchronised.
  virtual void copy_to_device_async(void* dst, const void* src, std::size_t bytes, DeviceStream stream,
                                    const char* what) = 0;
  virtual void synchronize(DeviceStream stream, const char* what) = 0;
  /// After a failure: waits for what is queued on `stream`, ignoring and clearing any error.
  virtual void drain(DeviceStream stream) noexcept = 0;
};

/// Device bytes from a TreeDevice, freed with the handle: DeviceBuffer's semantics (device_memory.h) for any
/// device.
class TreeBuffer {
 public:
  TreeBuffer() = default;
  ~TreeBuffer() { release(); }
  TreeBuffer(TreeBuffer&& o) noexcept
      : device_(std::exchange(o.device_, nullptr)), p_(std::exchange(o.p_, nullptr)), n_(std::exchange(o.n_, 0)) {}
  TreeBuffer& operator=(TreeBuffer&& o) noexcept {
    if (this != &o) {
      release();
      device_ = std::exchange(o.device_, nullptr);
      p_ = std::exchange(o.p_, nullptr);
      n_ = std::exchange(o.n_, 0);
    }
    return *this;
  }
  TreeBuffer(const TreeBuffer&) = delete;
  TreeBuffer& operator=(const TreeBuffer&) = delete;

  /// Exactly `bytes` on `device` (the old contents are gone, freed first; empty after a throw).
  void allocate(TreeDevice& device, std::size_t bytes) {
    release();
    if (bytes == 0) return;
    p_ = device.allocate(bytes);
    device_ = &device;
    n_ = bytes;
  }
  void* get() const { return p_; }
  std::size_t size() const { return n_; }

 private:
  void release() {
    if (p_) device_->free(p_);
    device_ = nullptr;
    p_ = nullptr;
    n_ = 0;
  }
  TreeDevice* device_ = nullptr;
  void* p_ = nullptr;
  std::size_t n_ = 0;
};

}  // namespace iso::cuda
