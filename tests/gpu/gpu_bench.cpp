// GPU frame benchmarks: one JSON object per configuration, printed and appended to --out (JSON lines, flushed
// row by row, so a run stopped by its timeout keeps every row it finished). The configurations come in order of
// what matters most, the issue 10 targets first: the 256³ foot at 1920×1080, degree 3 (≥ 60 fps) and degree 1
// (≥ 200 fps), each with its depth error against the CPU backend in double; then the throughput with
// frames_in_flight() frames at once; then degrees 1–3 of the foot and the 256³ embryo at 1920×1080 and 800×600,
// fixed level 0 and auto, float (and degree 3 in double at 1080p); last one CPU row per dataset (800×600,
// degree 3) for the ratio on the same machine. Per row: the first frame (tree upload included), the median
// render time over --frames frames with p10–p90 and min–max, and the resident device bytes against the float32
// volume.
//
//   iso_gpu_bench [--frames 15] [--out rows.jsonl] [--quick] [--shared ../shared]
//   iso_gpu_bench --profile-frame [--shared DIR]   two frames of the foot, degree 3, 1080p, float (for ncu:
//                                                  the first frame's 9 band launches, then the second's)
// Exit status 77 (and a line saying why) when there is no usable CUDA device.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "iso/camera.h"
#include "iso/cpu_renderer.h"
#include "iso/cuda/cuda_backend.h"
#include "iso/depth_compare.h"
#include "iso/render_tree.h"
#include "iso/volume.h"

namespace {

using namespace iso;
using Clock = std::chrono::steady_clock;

struct Dataset {
  const char* name;
  const char* path;  ///< inside the shared folder (--shared, default ../shared beside the repository root)
  double iso;
};

const Dataset kFoot{"foot256", "data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz", 40.0};
const Dataset kEmbryo{"embryo256", "data/lossless/vtk_embryo_256x256x256_uint8.raw.gz", 60.0};

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return nearest_rank(v, q);
}

FrameRequest front_view(const RenderTree& t, double iso, int w, int h, int level, Precision precision) {
  FrameRequest r;
  const auto d = t.dims();
  const auto sp = t.spacing();
  const Vec3<double> mid{0.5 * (d[0] - 1) * sp[0], 0.5 * (d[1] - 1) * sp[1], 0.5 * (d[2] - 1) * sp[2]};
  r.camera.target = mid;
  r.camera.eye = mid + Vec3<double>{0.0, -2.4 * d[1] * sp[1], 0.35 * d[2] * sp[2]};
  r.camera.up = {0, 0, 1};
  r.camera.width = w;
  r.camera.height = h;
  r.isos = {IsoSurface{iso}};
  r.level = level;
  r.precision = precision;
  r.want_depth = false;
  return r;
}

/// The trees of the benchmark, each built once (about a second at 256³ on 16 cores) and loaded volumes kept.
class Trees {
 public:
  explicit Trees(std::string shared) : shared_(std::move(shared)) {}
  std::shared_ptr<const RenderTree> get(const Dataset& ds, int degree, double& build_ms) {
    auto& slot = trees_[std::string(ds.name) + std::to_string(degree)];
    if (!slot.tree) {
      auto& v = volumes_[ds.name];
      if (v.dims[0] == 0) v = load_volume(shared_ + "/" + ds.path);
      BuildOptions bo;
      bo.degree = degree;
      const auto t0 = Clock::now();
      slot.tree = RenderTree::build(v, bo);
      slot.build_ms = ms_since(t0);
    }
    build_ms = slot.build_ms;
    return slot.tree;
  }
  double f32_volume_bytes(const Dataset& ds) {
    const Volume& v = volumes_[ds.name];
    return double(v.dims[0]) * v.dims[1] * v.dims[2] * 4.0;
  }

 private:
  struct Built {
    std::shared_ptr<const RenderTree> tree;
    double build_ms = 0;
  };
  std::string shared_;
  std::map<std::string, Volume> volumes_;
  std::map<std::string, Built> trees_;
};

nlohmann::json time_frames(Backend& b, const std::shared_ptr<const RenderTree>& tree, const FrameRequest& r,
                           int frames) {
  Frame f;
  // The device's stack limit and free memory around the first frame: set once when the backend started, neither
  // may change at a launch (a grown stack would take ~1.8 GB mid-frame).
  const cuda::DeviceInfo before = cuda::probe_device();
  const auto t0 = Clock::now();
  const FrameStats first = b.render(tree, r, f);
  const double first_ms = ms_since(t0);
  const cuda::DeviceInfo after = cuda::probe_device();
  std::vector<double> ms;
  for (int i = 0; i < frames; ++i) ms.push_back(b.render(tree, r, f).render_ms);
  return {{"first_frame_ms", first_ms},
          {"stack_limit_bytes", {before.stack_limit_bytes, after.stack_limit_bytes}},
          {"device_free_mib", {before.free_bytes >> 20, after.free_bytes >> 20}},
          {"median_ms", percentile(ms, 0.5)},
          {"p10_ms", percentile(ms, 0.1)},
          {"p90_ms", percentile(ms, 0.9)},
          {"min_ms", *std::min_element(ms.begin(), ms.end())},
          {"max_ms", *std::max_element(ms.begin(), ms.end())},
          {"frames", frames},
          {"fps", 1000.0 / percentile(ms, 0.5)},
          {"hit_pixels", first.hit_pixels},
          {"levels", {first.level_min, first.level_max}}};
}

/// The GPU frame's depth against the CPU backend's in double, in voxels along each ray.
nlohmann::json depth_error_against_cpu(Backend& gpu, const std::shared_ptr<const RenderTree>& tree, FrameRequest r) {
  r.want_depth = true;
  Frame g, c;
  gpu.render(tree, r, g);
  FrameRequest ref = r;
  ref.precision = Precision::f64;
  CpuRenderer cpu;
  cpu.render(tree, ref, c);
  const std::vector<double> reference(c.depth.begin(), c.depth.end());
  const std::vector<double> vpu = voxels_per_unit(r.camera, tree->spacing());
  DepthCompareInput in;
  in.depth = g.depth;
  in.reference = reference;
  in.voxels_per_unit = vpu;
  const DepthComparison d = compare_depth_maps(in);
  return {{"against", "cpu f64"}, {"compared", d.compared}, {"holes", d.holes}, {"false_hits", d.false_hits},
          {"median_voxels", d.median}, {"p99_voxels", d.p99}, {"max_voxels", d.max}};
}

/// frames_in_flight() threads rendering `total` frames between them at once: frames per second and latency. Each
/// thread renders one untimed frame first (its frame's pinned buffers are allocated then, a synchronising call).
nlohmann::json throughput(Backend& b, const std::shared_ptr<const RenderTree>& tree, const FrameRequest& r, int total) {
  const int threads = b.frames_in_flight();
  std::vector<std::vector<double>> latency(static_cast<std::size_t>(threads));
  std::vector<Frame> frames(static_cast<std::size_t>(threads));
  {
    std::vector<std::thread> warm;
    for (int t = 0; t < threads; ++t) warm.emplace_back([&, t] { b.render(tree, r, frames[std::size_t(t)]); });
    for (auto& th : warm) th.join();
  }
  std::vector<std::thread> pool;
  const auto t0 = Clock::now();
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      Frame& f = frames[static_cast<std::size_t>(t)];
      for (int i = t; i < total; i += threads) {
        const auto f0 = Clock::now();
        b.render(tree, r, f);
        latency[static_cast<std::size_t>(t)].push_back(ms_since(f0));
      }
    });
  for (auto& th : pool) th.join();
  const double wall_ms = ms_since(t0);
  std::vector<double> all;
  for (const auto& l : latency) all.insert(all.end(), l.begin(), l.end());
  return {{"frames_in_flight", threads}, {"frames", total}, {"wall_ms", wall_ms},
          {"throughput_fps", 1000.0 * total / wall_ms}, {"latency_median_ms", percentile(all, 0.5)},
          {"latency_p90_ms", percentile(all, 0.9)}};
}

void label(nlohmann::json& j, const Backend& b, const Dataset& ds, int degree, const FrameRequest& r) {
  j["backend"] = b.name();
  j["device"] = b.device();
  j["dataset"] = ds.name;
  j["degree"] = degree;
  j["size"] = std::to_string(r.camera.width) + "x" + std::to_string(r.camera.height);
  j["level"] = r.level == kAutoLevel ? "auto" : std::to_string(r.level);
  j["precision"] = r.precision == Precision::f64 ? "f64" : "f32";
}

struct Config {
  const Dataset* ds;
  int degree, w, h, level;
  Precision precision;
  const char* kind;  ///< "frames", "target" (frames and the depth error), "throughput", "cpu"
};

std::vector<Config> configurations(bool quick) {
  std::vector<Config> c = {{&kFoot, 3, 1920, 1080, 0, Precision::f32, "target"},
                           {&kFoot, 3, 1920, 1080, 0, Precision::f32, "throughput"},
                           {&kFoot, 1, 1920, 1080, 0, Precision::f32, "target"},
                           {&kFoot, 3, 1920, 1080, 0, Precision::f64, "frames"}};
  for (const Dataset* ds : {&kFoot, &kEmbryo})
    for (int degree = 1; degree <= 3; ++degree)
      for (auto [w, h] : {std::pair{1920, 1080}, std::pair{800, 600}})
        for (int level : {0, kAutoLevel}) {
          if (ds == &kFoot && w == 1920 && level == 0 && degree != 2) continue;  // rows above
          if (quick && (w == 800 || level == kAutoLevel)) continue;
          c.push_back({ds, degree, w, h, level, Precision::f32, "frames"});
        }
  c.push_back({&kEmbryo, 3, 1920, 1080, 0, Precision::f64, "frames"});
  c.push_back({&kFoot, 3, 800, 600, 0, Precision::f32, "cpu"});
  c.push_back({&kEmbryo, 3, 800, 600, 0, Precision::f32, "cpu"});
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  int frames = 15;
  std::string out_path;
  bool quick = false, profile_frame = false;
  std::string shared = "../shared";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--frames") && i + 1 < argc) frames = std::max(1, std::atoi(argv[++i]));
    else if (!std::strcmp(argv[i], "--out") && i + 1 < argc) out_path = argv[++i];
    else if (!std::strcmp(argv[i], "--quick")) quick = true;
    else if (!std::strcmp(argv[i], "--profile-frame")) profile_frame = true;
    else if (!std::strcmp(argv[i], "--shared") && i + 1 < argc) shared = argv[++i];
    else {
      std::fprintf(stderr, "usage: iso_gpu_bench [--frames N] [--out ROWS.jsonl] [--quick] [--shared DIR] "
                           "[--profile-frame]\n");
      return 2;
    }
  }
  const cuda::DeviceInfo info = cuda::probe_device();
  if (!info.available) {
    std::printf("skipped: %s\n", info.why.c_str());
    return 77;
  }
  auto gpu = cuda::make_cuda_backend();
  Trees trees(shared);
  double build_ms = 0;
  if (profile_frame) {
    auto tree = trees.get(kFoot, 3, build_ms);
    const FrameRequest r = front_view(*tree, kFoot.iso, 1920, 1080, 0, Precision::f32);
    Frame f;
    for (int i = 0; i < 2; ++i) std::printf("frame %d: %.2f ms\n", i, gpu->render(tree, r, f).render_ms);
    return 0;
  }
  std::ofstream out;
  if (!out_path.empty()) out.open(out_path, std::ios::trunc);
  CpuRenderer cpu;
  for (const Config& c : configurations(quick)) {
    auto tree = trees.get(*c.ds, c.degree, build_ms);
    const FrameRequest r = front_view(*tree, c.ds->iso, c.w, c.h, c.level, c.precision);
    nlohmann::json j;
    const std::string kind = c.kind;
    if (kind == "throughput") {
      j = throughput(*gpu, tree, r, std::max(4 * gpu->frames_in_flight(), 3 * frames));
    } else {
      Backend& b = kind == "cpu" ? static_cast<Backend&>(cpu) : *gpu;
      j = time_frames(b, tree, r, kind == "cpu" ? (quick ? 2 : 5) : (c.precision == Precision::f64 ? std::max(3, frames / 3) : frames));
      if (kind == "target") j["error"] = depth_error_against_cpu(*gpu, tree, r);
    }
    label(j, kind == "cpu" ? static_cast<Backend&>(cpu) : *gpu, *c.ds, c.degree, r);
    j["kind"] = kind;
    j["tree_build_ms"] = build_ms;
    if (kind != "cpu") {
      j["resident_device_bytes"] = gpu->resident_bytes();
      j["resident_over_f32_volume"] = double(gpu->resident_bytes()) / trees.f32_volume_bytes(*c.ds);
    }
    const std::string line = j.dump();
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
    if (out.is_open()) out << line << "\n" << std::flush;
  }
  return 0;
}
