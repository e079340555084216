// The CUDA backend: the shared pixel body launched one thread per pixel and one block per 16×16 tile, bands of
// tile rows between cancel checks, readback into the caller's pinned frame, the kernels' stack set once at start,
// and kFramesInFlight frames at once, each on its own stream and slot; the trees it renders are kept on the
// device by resident_trees.h.
#include <cuda_runtime.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <climits>
#include <cstring>
#include <condition_variable>
#include <memory>
#include <map>
#include <memory_resource>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <vector>

#include "device_memory.h"
#include "iso/cuda/cuda_backend.h"
#include "iso/dispatch_degree.h"
#include "iso/pixel_kernel_setup.h"
#include "iso/render_tree.h"
#include "resident_trees.h"

namespace iso::cuda {
namespace {

/// Frame counters summed on the device: each block adds its tile's, thread 0 once.
struct DeviceCounters {
  unsigned long long hits, nodes, cells, polys, roots, tiles_done;
  int level_min, level_max;
  /// The error-bounded auto level's report (TileLodCounts summed; the error's maximum as float bits: positive
  /// floats order as their bits do, so atomicMax on them is a float maximum).
  unsigned long long lod_bins[TileLodCounts::kBins], lod_levels[TileLodCounts::kLevels];
  unsigned int lod_max_bits;
};

/// One tile per block: the tile's level, each thread's pixel, the block's counters added to the frame's. `Lod`:
/// the error-bounded auto level (trace_ray_lod from the tile's level), a kernel of its own so that the exact
/// kernels keep their registers and stack (cuda/resource_budget.cmake budgets each).
template <class T, int D, bool Lod>
__device__ __forceinline__ void band_tile(const PixelKernel<T>& k, const LevelView* views, int tile_row0,
                                          DeviceCounters* counters) {
  __shared__ int level;
  __shared__ unsigned long long sums[5];
  __shared__ unsigned int lod_bins[TileLodCounts::kBins], lod_levels[TileLodCounts::kLevels], lod_max;
  const int x0 = static_cast<int>(blockIdx.x) * kPixelTile;
  const int y0 = (tile_row0 + static_cast<int>(blockIdx.y)) * kPixelTile;
  const int x1 = min(k.width, x0 + kPixelTile), y1 = min(k.height, y0 + kPixelTile);
  const bool first = threadIdx.x == 0 && threadIdx.y == 0;
  if (first) {
    level = k.tile_level(x0, y0, x1, y1);
    for (int i = 0; i < 5; ++i) sums[i] = 0;
    for (int i = 0; i < TileLodCounts::kBins; ++i) lod_bins[i] = 0;
    for (int i = 0; i < TileLodCounts::kLevels; ++i) lod_levels[i] = 0;
    lod_max = 0;
  }
  __syncthreads();
  const int px = x0 + static_cast<int>(threadIdx.x), py = y0 + static_cast<int>(threadIdx.y);
  if (px < x1 && py < y1) {
    PixelCounts c;
    // The plain-stack traversal: the CPU's nearest-child shortcut costs registers here (traverse.h).
    if constexpr (Lod) {
      const LodTrace<T> lt = k.template shade_lod<D, TraversalOrder::plain_stack>(views, level, px, py, c);
      if (c.hits) {
        const float err = static_cast<float>(lt.err_px);
        atomicAdd(&lod_bins[TileLodCounts::bin_of(err)], 1u);
        atomicAdd(&lod_levels[lt.first_level < TileLodCounts::kLevels ? lt.first_level : TileLodCounts::kLevels - 1], 1u);
        atomicMax(&lod_max, __float_as_uint(err));
      }
    } else {
      k.template shade<D, TraversalOrder::plain_stack>(views[level], px, py, c);
      if (c.hits) {
        atomicAdd(&lod_bins[0], 1u);  // a fixed (or "fastest") level: the tile's level, bin 0 (as the CPU's)
        atomicAdd(&lod_levels[level < TileLodCounts::kLevels ? level : TileLodCounts::kLevels - 1], 1u);
      }
    }
    atomicAdd(&sums[0], static_cast<unsigned long long>(c.hits));
    atomicAdd(&sums[1], static_cast<unsigned long long>(c.nodes));
    atomicAdd(&sums[2], static_cast<unsigned long long>(c.cells));
    atomicAdd(&sums[3], static_cast<unsigned long long>(c.polys));
    atomicAdd(&sums[4], static_cast<unsigned long long>(c.roots));
  }
  __syncthreads();
  if (first) {
    atomicAdd(&counters->hits, sums[0]);
    atomicAdd(&counters->nodes, sums[1]);
    atomicAdd(&counters->cells, sums[2]);
    atomicAdd(&counters->polys, sums[3]);
    atomicAdd(&counters->roots, sums[4]);
    atomicAdd(&counters->tiles_done, 1ULL);
    atomicMin(&counters->level_min, level);
    atomicMax(&counters->level_max, level);
    for (int i = 0; i < TileLodCounts::kBins; ++i)
      if (lod_bins[i]) atomicAdd(&counters->lod_bins[i], static_cast<unsigned long long>(lod_bins[i]));
    for (int i = 0; i < TileLodCounts::kLevels; ++i)
      if (lod_levels[i]) atomicAdd(&counters->lod_levels[i], static_cast<unsigned long long>(lod_levels[i]));
    atomicMax(&counters->lod_max_bits, lod_max);
  }
}

template <class T, int D>
__global__ void render_band(PixelKernel<T> k, const LevelView* views, int tile_row0, DeviceCounters* counters) {
  band_tile<T, D, false>(k, views, tile_row0, counters);
}

template <class T, int D>
__global__ void render_band_lod(PixelKernel<T> k, const LevelView* views, int tile_row0, DeviceCounters* counters) {
  band_tile<T, D, true>(k, views, tile_row0, counters);
}

/// The kernels' local memory per thread (spilled registers, the traversal and root-finder stacks): the largest
/// of any instantiation, 6.8 KB for double degree 3 with nvcc 13 for sm_90. Needs a current device.
cudaError_t kernel_local_bytes_per_thread(std::size_t& per_thread) {
  per_thread = 0;
  const void* kernels[] = {reinterpret_cast<const void*>(&render_band<float, 1>),
                           reinterpret_cast<const void*>(&render_band<float, 2>),
                           reinterpret_cast<const void*>(&render_band<float, 3>),
                           reinterpret_cast<const void*>(&render_band<double, 1>),
                           reinterpret_cast<const void*>(&render_band<double, 2>),
                           reinterpret_cast<const void*>(&render_band<double, 3>),
                           reinterpret_cast<const void*>(&render_band_lod<float, 1>),
                           reinterpret_cast<const void*>(&render_band_lod<float, 2>),
                           reinterpret_cast<const void*>(&render_band_lod<float, 3>),
                           reinterpret_cast<const void*>(&render_band_lod<double, 1>),
                           reinterpret_cast<const void*>(&render_band_lod<double, 2>),
                           reinterpret_cast<const void*>(&render_band_lod<double, 3>)};
  for (const void* kernel : kernels) {
    cudaFuncAttributes a{};
    if (const cudaError_t e = cudaFuncGetAttributes(&a, kernel); e != cudaSuccess) return e;
    per_thread = std::max(per_thread, a.localSizeBytes);
  }
  return cudaSuccess;
}

/// What the driver took for the kernels' stack on `device`, as the first backend there measured it (later ones
/// find the limit set already and would measure nothing): process-wide, per device.
std::size_t measured_stack_reserve(int device, std::size_t measured_now) {
  static std::mutex mutex;
  static std::map<int, std::size_t> reserve;
  std::lock_guard<std::mutex> lock(mutex);
  return reserve.emplace(device, measured_now).first->second;
}

/// Page-locked host memory for the frames the backend renders into (Frame::use_memory), so that the readback
/// copies from the device straight into the caller's frame. Portable: any device's stream may copy into it.
class PinnedFrameMemory final : public std::pmr::memory_resource {
  void* do_allocate(std::size_t bytes, std::size_t /*alignment: pages, more than any element needs*/) override {
    void* p = nullptr;
    check(cudaHostAlloc(&p, bytes ? bytes : 1, cudaHostAllocPortable), "cudaHostAlloc of a frame buffer");
    return p;
  }
  void do_deallocate(void* p, std::size_t, std::size_t) noexcept override { cudaFreeHost(p); }
  bool do_is_equal(const std::pmr::memory_resource& o) const noexcept override { return this == &o; }
};

/// One for the process and never destroyed: frames pooled by the server may outlive every backend.
std::pmr::memory_resource* pinned_frame_memory() {
  static PinnedFrameMemory* const memory = new PinnedFrameMemory;
  return memory;
}

/// Tile rows per launch: a cancel waits for at most one band (~1/8 of a 1080p frame).
constexpr int kBandTileRows = 8;

/// Frames on the device at once, each on its own stream from its own slot: a lone frame leaves the GPU idle at
/// every band's synchronisation, at the tail of each band's last wave of blocks and during its readback, so the
/// scheduler keeps this many frames (of different sessions) in flight.
constexpr int kFramesInFlight = 4;

/// What one frame in flight owns: its stream, its device outputs (grow-only, reused by the frames that take the
/// slot after it) and its pinned counters. The pixels come back into the caller's frame, which is pinned itself.
struct FrameSlot {
  FrameSlot() {
    check(cudaStreamCreateWithFlags(&stream, cudaStreamNonBlocking), "cudaStreamCreate");
    counters.allocate(sizeof(DeviceCounters));
    host_counters.reserve(sizeof(DeviceCounters));
    account();
  }
  ~FrameSlot() { cudaStreamDestroy(stream); }
  FrameSlot(const FrameSlot&) = delete;
  FrameSlot& operator=(const FrameSlot&) = delete;
  cudaStream_t stream = nullptr;
  DeviceBuffer rgb, depth, normals, counters;
  PinnedBuffer host_counters;
  std::atomic<std::size_t> device_bytes{0};  ///< read by resident_bytes() while the frame runs

  /// Publishes what the device buffers hold now.
  void account() { device_bytes = rgb.size() + depth.size() + normals.size() + counters.size(); }
};

/// Waits for everything queued on a stream; declared after the objects a frame's device work uses, so that a
/// frame that throws midway leaves nothing running on the GPU when its tree and slot are handed back.
struct StreamDrain {
  cudaStream_t stream;
  ~StreamDrain() {
    cudaStreamSynchronize(stream);
    cudaGetLastError();  // the frame's own error was thrown already
  }
};

class CudaBackend final : public Backend {
 public:
  explicit CudaBackend(const CudaOptions& o) : device_(o.device) {
    const DeviceInfo info = probe_device(o.device);
    if (!info.available) throw std::runtime_error(info.why);
    info_ = info;
    check(cudaSetDevice(device_), "cudaSetDevice");
    // The kernels' stack, set once here from their local size: left alone, the driver grows it at the first
    // launch that needs more than its default, which blocks the device and allocates ~1.8 GB (an H100, double
    // degree 3) in the middle of a frame. What the driver takes is measured, and the tree budget comes from
    // what is free afterwards.
    std::size_t free_before = 0, free_after = 0, total = 0, stack = 0;
    check(cudaMemGetInfo(&free_before, &total), "cudaMemGetInfo");
    check(kernel_local_bytes_per_thread(local_per_thread_), "cudaFuncGetAttributes");
    check(cudaDeviceGetLimit(&stack, cudaLimitStackSize), "cudaDeviceGetLimit(cudaLimitStackSize)");
    if (local_per_thread_ > stack)
      check(cudaDeviceSetLimit(cudaLimitStackSize, local_per_thread_), "cudaDeviceSetLimit(cudaLimitStackSize)");
    check(cudaMemGetInfo(&free_after, &total), "cudaMemGetInfo");
    local_reserve_ = measured_stack_reserve(device_, free_before > free_after ? free_before - free_after : 0);
    // The frame slots' buffers are outside the tree budget: an explicit budget leaves them 64 MiB each (a 1080p
    // frame with depth and normals takes 38 MiB).
    const std::size_t slots_allowance = static_cast<std::size_t>(kFramesInFlight) << 26;
    const std::size_t usable = free_after > slots_allowance ? free_after - slots_allowance : 0;
    if (o.memory_budget > usable)
      throw std::runtime_error("GPU memory budget of " + std::to_string(o.memory_budget >> 20) + " MiB does not fit: " +
                               info.name + " has " + std::to_string(free_after >> 20) + " MiB free once the " +
                               "kernels' stack took " + std::to_string(local_reserve_ >> 20) + " MiB, and " +
                               std::to_string(slots_allowance >> 20) + " MiB of that go to the frames in flight");
    trees_ = std::make_unique<ResidentTrees>(o.memory_budget ? o.memory_budget : usable / 10 * 8, cuda_tree_device());
    for (int i = 0; i < kFramesInFlight; ++i) {
      auto slot = std::make_unique<FrameSlot>();
      free_slots_.push_back(slot.get());
      slots_.push_back(std::move(slot));
    }
  }
  ~CudaBackend() override {
    cudaSetDevice(device_);  // this may be another host thread than the ones that rendered
    cudaDeviceSynchronize();
    trees_.reset();
    slots_.clear();
  }

  std::string name() const override { return "cuda"; }
  std::string device() const override {
    return "cuda: " + info_.name + " (sm_" + std::to_string(info_.sm) + ", " +
           std::to_string(info_.total_bytes >> 20) + " MiB; trees up to " + std::to_string(trees_->budget() >> 20) +
           " MiB, kernels' stack " + std::to_string(local_per_thread_) + " B per thread, " +
           std::to_string(local_reserve_ >> 20) + " MiB in all)";
  }
  int frames_in_flight() const override { return kFramesInFlight; }
  /// Lock-free (the /metrics handler calls it while an upload may hold the trees' lock).
  std::size_t resident_bytes() const override {
    std::size_t n = trees_->bytes();
    for (const auto& slot : slots_) n += slot->device_bytes.load(std::memory_order_relaxed);
    return n;
  }

  FrameStats render(const std::shared_ptr<const RenderTree>& tree_ptr, const FrameRequest& r, Frame& out,
                    const RenderControl& control) override {
    if (!tree_ptr) throw std::invalid_argument("no render tree given");
    const RenderTree& tree = *tree_ptr;
    validate_request(r, tree);
    const auto t0 = std::chrono::steady_clock::now();
    check(cudaSetDevice(device_), "cudaSetDevice");  // per host thread
    SlotLease lease(*this);
    FrameSlot& fs = lease.slot;
    const int tiles_x = (r.camera.width + kPixelTile - 1) / kPixelTile;
    const int tiles_y = (r.camera.height + kPixelTile - 1) / kPixelTile;
    const std::size_t pixels = static_cast<std::size_t>(r.camera.width) * static_cast<std::size_t>(r.camera.height);
    FrameStats st;
    st.rays = pixels;
    st.tiles_total = static_cast<std::size_t>(tiles_x) * static_cast<std::size_t>(tiles_y);
    auto elapsed_ms = [&] {
      return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    };
    // A second dataset (coloured by, or sampled for picks) is held at level 0 for the frame too, in the same
    // hold: a frame that held its own tree while it waited for room for the second could wait on a frame
    // waiting on it.
    std::optional<ResidentTrees::Hold> use;
    try {
      use.emplace(*trees_, tree_ptr, r.level, r.second_tree, 0, fs.stream, control);
    } catch (const FrameCancelled&) {  // stopped while waiting for device memory: nothing rendered
      st.cancelled = true;
      st.next_tile = control.first_tile;
      st.render_ms = elapsed_ms();
      return st;
    }
    const LevelView* second_view = use->second_level_view(0);
    const StreamDrain drain{fs.stream};
    out.use_memory(pinned_frame_memory());  // once per frame object: pooled frames stay pinned
    prepare_frame(r, out);
    fs.rgb.reserve(pixels * 3);
    if (r.want_depth) fs.depth.reserve(pixels * sizeof(float));
    if (r.want_normals) fs.normals.reserve(pixels * 3 * sizeof(float));
    fs.account();
    // Counters start from pinned memory (the readback below reuses it, in stream order).
    auto* counters = reinterpret_cast<DeviceCounters*>(fs.host_counters.get());
    *counters = DeviceCounters{};
    counters->level_min = INT_MAX;
    check(cudaMemcpyAsync(fs.counters.get(), counters, sizeof(DeviceCounters), cudaMemcpyHostToDevice, fs.stream),
          "counters");
    // A slice (backend.h) starts at the beginning of its first tile's row: bands are whole tile rows.
    const int row_first = static_cast<int>(std::min<std::size_t>(control.first_tile / static_cast<std::size_t>(tiles_x),
                                                                 static_cast<std::size_t>(tiles_y)));
    const int row_end = dispatch_degree(tree.degree(), [&](auto deg) {
      constexpr int D = decltype(deg)::value;
      if (r.precision == Precision::f64)
        return launch<double, D>(tree, r, use->views(), second_view, fs, tiles_x, tiles_y, row_first, control);
      return launch<float, D>(tree, r, use->views(), second_view, fs, tiles_x, tiles_y, row_first, control);
    });
    // Readback straight into the caller's pinned frame: only the tile rows this call rendered (the others keep
    // what earlier slices wrote; a stopped frame's are partial, and the scheduler drops stopped frames).
    const std::size_t row_pixels = static_cast<std::size_t>(kPixelTile) * static_cast<std::size_t>(r.camera.width);
    const std::size_t begin = std::min(pixels, static_cast<std::size_t>(row_first) * row_pixels);
    const std::size_t end = std::min(pixels, static_cast<std::size_t>(row_end) * row_pixels);
    const std::size_t done = end - begin;
    check(cudaMemcpyAsync(counters, fs.counters.get(), sizeof(DeviceCounters), cudaMemcpyDeviceToHost, fs.stream),
          "counters");
    check(cudaMemcpyAsync(out.rgb.data() + begin * 3, static_cast<const std::uint8_t*>(fs.rgb.get()) + begin * 3,
                          done * 3, cudaMemcpyDeviceToHost, fs.stream),
          "rgb readback");
    if (r.want_depth)
      check(cudaMemcpyAsync(out.depth.data() + begin, static_cast<const float*>(fs.depth.get()) + begin,
                            done * sizeof(float), cudaMemcpyDeviceToHost, fs.stream),
            "depth readback");
    if (r.want_normals)
      check(cudaMemcpyAsync(out.normals.data() + begin * 3, static_cast<const float*>(fs.normals.get()) + begin * 3,
                            done * 3 * sizeof(float), cudaMemcpyDeviceToHost, fs.stream),
            "normals readback");
    check(cudaStreamSynchronize(fs.stream), "frame");

    st.hit_pixels = counters->hits;
    st.nodes = counters->nodes;
    st.cells = counters->cells;
    st.polys = counters->polys;
    st.roots = counters->roots;
    st.tiles_done = counters->tiles_done;
    st.level_min = st.tiles_done ? counters->level_min : 0;
    st.level_max = counters->level_max;
    for (int i = 0; i < TileLodCounts::kBins; ++i) st.lod.bins[static_cast<std::size_t>(i)] = counters->lod_bins[i];
    for (int i = 0; i < TileLodCounts::kLevels; ++i) st.lod.level_pixels[static_cast<std::size_t>(i)] = counters->lod_levels[i];
    float lod_max = 0;
    std::memcpy(&lod_max, &counters->lod_max_bits, sizeof lod_max);
    st.lod.max_px = lod_max;
    st.next_tile = std::min(st.tiles_total, static_cast<std::size_t>(row_end) * static_cast<std::size_t>(tiles_x));
    st.cancelled = !st.complete() && control.should_stop();
    st.render_ms = elapsed_ms();
    return st;
  }

 private:
  /// A free frame slot for the length of one render (waits for one when all are in flight).
  struct SlotLease {
    explicit SlotLease(CudaBackend& b) : backend(b), slot(b.take_slot()) {}
    ~SlotLease() {
      slot.account();  // also after a reserve that freed a buffer and then failed
      backend.give_slot(&slot);
    }
    SlotLease(const SlotLease&) = delete;
    SlotLease& operator=(const SlotLease&) = delete;
    CudaBackend& backend;
    FrameSlot& slot;
  };

  FrameSlot& take_slot() {
    std::unique_lock<std::mutex> lock(slots_mutex_);
    slot_free_.wait(lock, [&] { return !free_slots_.empty(); });
    FrameSlot* s = free_slots_.back();
    free_slots_.pop_back();
    return *s;
  }
  void give_slot(FrameSlot* s) {
    {
      std::lock_guard<std::mutex> lock(slots_mutex_);
      free_slots_.push_back(s);
    }
    slot_free_.notify_one();
  }

  /// Renders band after band on the slot's stream from tile row `row0`; returns the row after the last one
  /// finished (tiles_y unless stopped or the slice's time ran out; a slice renders one band at least).
  template <class T, int D>
  int launch(const RenderTree& tree, const FrameRequest& r, const LevelView* views, const LevelView* second_view,
             FrameSlot& fs, int tiles_x, int tiles_y, int row0, const RenderControl& control) {
    PixelKernel<T> k = make_pixel_kernel<T>(tree, r);
    // make_pixel_kernel points the second dataset at host memory; the kernel reads the resident copy.
    k.params.color.second = second_view ? sample_view(*second_view) : SampleView{};
    k.rgb = static_cast<std::uint8_t*>(fs.rgb.get());
    k.depth = r.want_depth ? static_cast<float*>(fs.depth.get()) : nullptr;
    k.normals = r.want_normals ? static_cast<float*>(fs.normals.get()) : nullptr;
    const dim3 block(kPixelTile, kPixelTile);
    const int first_row = row0;
    for (; row0 < tiles_y; row0 += kBandTileRows) {
      // Checked per band against finished work (the band before was synchronised): a stop lands within a band.
      if (control.should_stop() || (row0 > first_row && control.slice_over())) break;
      const int rows = std::min(kBandTileRows, tiles_y - row0);
      const dim3 grid(static_cast<unsigned>(tiles_x), static_cast<unsigned>(rows));
      cudaGetLastError();  // so that the check below reports this launch only
      auto* counters = static_cast<DeviceCounters*>(fs.counters.get());
      if (k.error_bounded()) render_band_lod<T, D><<<grid, block, 0, fs.stream>>>(k, views, row0, counters);
      else render_band<T, D><<<grid, block, 0, fs.stream>>>(k, views, row0, counters);
      check(cudaGetLastError(), "render kernel launch");
      check(cudaStreamSynchronize(fs.stream), "render kernel");
    }
    return std::min(row0, tiles_y);
  }

  int device_;
  DeviceInfo info_;
  std::size_t local_per_thread_ = 0;  ///< the stack limit set at start (the kernels' largest local size)
  std::size_t local_reserve_ = 0;     ///< device bytes the driver took for it (measured)
  std::unique_ptr<ResidentTrees> trees_;
  std::vector<std::unique_ptr<FrameSlot>> slots_;
  std::mutex slots_mutex_;
  std::condition_variable slot_free_;
  std::vector<FrameSlot*> free_slots_;
};

}  // namespace

bool compiled_in() { return true; }

DeviceInfo probe_device(int device) {
  DeviceInfo info;
  int count = 0;
  const cudaError_t e = cudaGetDeviceCount(&count);
  if (e != cudaSuccess) {
    info.why = std::string("no CUDA device (") + cudaGetErrorName(e) + ": " + cudaGetErrorString(e) + ")";
    cudaGetLastError();  // clear the sticky-free error so later calls report their own
    return info;
  }
  if (count == 0) {
    info.why = "no CUDA device (the driver reports none)";
    return info;
  }
  if (device < 0 || device >= count) {
    info.why = "CUDA device " + std::to_string(device) + " does not exist (" + std::to_string(count) + " found)";
    return info;
  }
  cudaDeviceProp prop{};
  if (cudaGetDeviceProperties(&prop, device) != cudaSuccess || cudaSetDevice(device) != cudaSuccess) {
    info.why = "CUDA device " + std::to_string(device) + " cannot be opened";
    return info;
  }
  info.name = prop.name;
  info.sm = prop.major * 10 + prop.minor;
  if (cudaMemGetInfo(&info.free_bytes, &info.total_bytes) != cudaSuccess) {
    info.why = "CUDA device " + std::to_string(device) + ": cannot read its memory";
    return info;
  }
  // A device whose architecture this build has no code for fails here (cudaErrorNoKernelImageForDevice).
  if (const cudaError_t le = kernel_local_bytes_per_thread(info.kernel_local_bytes_per_thread); le != cudaSuccess) {
    info.why = "CUDA device " + std::to_string(device) + " (sm_" + std::to_string(info.sm) +
               ") cannot run this build's kernels (" + cudaGetErrorName(le) + ": " + cudaGetErrorString(le) + ")";
    cudaGetLastError();
    return info;
  }
  if (cudaDeviceGetLimit(&info.stack_limit_bytes, cudaLimitStackSize) != cudaSuccess) {
    info.stack_limit_bytes = 0;
    cudaGetLastError();
  }
  info.kernel_local_bytes = info.kernel_local_bytes_per_thread *
                            static_cast<std::size_t>(prop.maxThreadsPerMultiProcessor) *
                            static_cast<std::size_t>(prop.multiProcessorCount);
  info.available = true;
  return info;
}

std::unique_ptr<Backend> make_cuda_backend(const CudaOptions& options) {
  return std::make_unique<CudaBackend>(options);
}

}  // namespace iso::cuda
