#pragma once
/// \file backend.h
/// The one interface the service sees a renderer through. A backend owns a device (the CPU thread pool, a GPU)
/// and renders any number of render trees, which callers share and keep alive; it knows nothing of sessions,
/// JPEG or sockets.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <memory>
#include <string>

#include "iso/frame.h"

namespace iso {

class RenderTree;

/// How a caller stops a frame early, and how it renders a frame in slices.
///
/// Stopping: a flag it may set from any thread, and a deadline. The CPU backend checks both per row of packets
/// within each tile, the CUDA backend between bands of tile rows; a stopped frame reports `cancelled`.
///
/// Slices (the scheduler interleaves frames of different clients this way, so that one long frame delays the
/// others by one slice, not by its whole length): a call renders the frame's 16×16 tiles, in row-major order, from
/// `first_tile` on, and starts no tile once `slice_end` has passed; the tiles it started finish. FrameStats then
/// says where the next call starts (`next_tile`) and counts only the tiles this call rendered. The next call
/// passes the same request and frame: the pixels of earlier slices are left as they are.
struct RenderControl {
  using time_point = std::chrono::steady_clock::time_point;
  const std::atomic<bool>* cancel = nullptr;
  time_point deadline = time_point::max();
  std::size_t first_tile = 0;
  time_point slice_end = time_point::max();

  bool should_stop() const {
    if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) return true;
    return deadline != time_point::max() && std::chrono::steady_clock::now() >= deadline;
  }
  /// The slice's time is up: start no further tile (a backend always renders at least one, unless stopped).
  bool slice_over() const { return slice_end != time_point::max() && std::chrono::steady_clock::now() >= slice_end; }
};

class Backend {
 public:
  virtual ~Backend() = default;

  /// Renders `request` on `tree` into `out` (buffers reused when the size is unchanged). Throws
  /// std::invalid_argument (naming the field) on a request the tree cannot serve. Safe to call from several
  /// threads: frames on one device are rendered one at a time, each over the whole device.
  virtual FrameStats render(const std::shared_ptr<const RenderTree>& tree, const FrameRequest& request, Frame& out,
                            const RenderControl& control = {}) = 0;

  /// Short name: "cpu", "cuda".
  virtual std::string name() const = 0;
  /// The device in words, for logs and the `hello` answer: "cpu: 2 threads", "cuda: NVIDIA H100 (sm_90)".
  virtual std::string device() const = 0;
  /// How many frames a caller should keep on this backend at once. 1 (the CPU) where one frame already fills the
  /// device; more where a lone frame leaves it idle part of the time (a GPU between launches, synchronisations and
  /// readbacks), so frames of different sessions overlap there. render() is safe from that many threads at once.
  virtual int frames_in_flight() const { return 1; }
  /// Bytes this backend holds itself: device copies of trees and frame scratch (the CPU backend reads trees in
  /// place, so only its scratch).
  virtual std::size_t resident_bytes() const = 0;
};

}  // namespace iso
