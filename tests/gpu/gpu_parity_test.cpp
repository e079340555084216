// The CUDA backend against the CPU backend, pixel for pixel: every golden case of ../shared/golden and synthetic
// hard cases, float and double, the three root finders, fixed and auto level. Both run the same pixel body
// (pixel_kernel.h), so they must agree: the same hit pixels outside the marginal ones (golden: cases.json's mask;
// synthetic: pixels next to a hit/miss boundary), depth within 1e-4 voxel in float and 1e-7 in double.
// Label gpu: without a usable device every test reports "skipped: no CUDA device (…)".
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <memory>
#include <ostream>
#include <thread>
#include <vector>

#include "iso/cpu_renderer.h"
#include "iso/cuda/cuda_backend.h"
#include "iso/synthetic.h"
#include "support/golden_cases.h"
#include "support/test_support.h"

namespace iso {
namespace {

Backend* gpu() {
  static std::unique_ptr<Backend> backend = []() -> std::unique_ptr<Backend> {
    if (!cuda::probe_device().available) return nullptr;
    return cuda::make_cuda_backend();
  }();
  return backend.get();
}

#define ISO_REQUIRE_GPU()                                                              \
  do {                                                                                 \
    if (gpu() == nullptr) GTEST_SKIP() << "skipped: " << cuda::probe_device().why;     \
  } while (0)

struct Parity {
  std::size_t pixels = 0, cpu_hits = 0, compared = 0;
  std::size_t hit_mismatch = 0;       ///< outside the marginal pixels
  std::size_t marginal_mismatch = 0;  ///< inside them (allowed)
  double max_voxels = 0;              ///< depth difference where both hit, outside the marginal pixels
  std::size_t rgb_over_2 = 0;         ///< channels differing by more than 2 levels
  std::size_t normals_compared = 0, normals_apart = 0;  ///< apart: more than the precision's angle
  double max_angle_deg = 0;
};

/// Pixels next to (8-neighbourhood) a hit/miss boundary of `depth`.
std::vector<std::uint8_t> boundary_mask(const Frame& f) {
  std::vector<std::uint8_t> m(f.depth.size(), 0);
  auto hit = [&](int x, int y) { return std::isfinite(f.depth[static_cast<std::size_t>(y) * f.width + x]); };
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int nx = x + dx, ny = y + dy;
          if (nx >= 0 && ny >= 0 && nx < f.width && ny < f.height && hit(nx, ny) != hit(x, y))
            m[static_cast<std::size_t>(y) * f.width + x] = 1;
        }
  return m;
}

/// Depth is stored as float on both sides: in double precision the two may round one value to neighbouring
/// floats (FMA contraction differs between g++ and nvcc), so `float_steps` steps of the CPU's value are allowed
/// before the difference counts.
Parity compare(const RenderTree& tree, const FrameRequest& req, const Frame& c, const Frame& g,
               const std::vector<std::uint8_t>& marginal, int float_steps, double angle_limit_deg) {
  Parity p;
  const CameraFrame<double> fr = make_frame<double>(req.camera);
  const auto sp = tree.spacing();
  p.pixels = c.depth.size();
  for (std::size_t i = 0; i < p.pixels; ++i) {
    const bool hc = std::isfinite(c.depth[i]), hg = std::isfinite(g.depth[i]);
    p.cpu_hits += hc;
    for (int ch = 0; ch < 3; ++ch) p.rgb_over_2 += std::abs(int(c.rgb[i * 3 + ch]) - int(g.rgb[i * 3 + ch])) > 2;
    if (hc != hg) {
      (marginal[i] ? p.marginal_mismatch : p.hit_mismatch) += 1;
      continue;
    }
    if (!hc || marginal[i]) continue;
    const int px = static_cast<int>(i % static_cast<std::size_t>(req.camera.width));
    const int py = static_cast<int>(i / static_cast<std::size_t>(req.camera.width));
    const Ray<double> ray = pixel_ray(fr, double(px), double(py));
    const double vpu = std::sqrt(std::pow(ray.dir.x / sp[0], 2) + std::pow(ray.dir.y / sp[1], 2) + std::pow(ray.dir.z / sp[2], 2));
    const float cd = c.depth[i];
    const double step = double(std::nextafter(cd, INFINITY)) - double(cd);
    const double diff = std::max(0.0, std::abs(double(cd) - double(g.depth[i])) - float_steps * step);
    p.max_voxels = std::max(p.max_voxels, diff * vpu);
    ++p.compared;
    if (!c.normals.empty() && !g.normals.empty()) {
      double dotp = 0, nc = 0, ng = 0;
      for (int ax = 0; ax < 3; ++ax) {
        dotp += double(c.normals[i * 3 + ax]) * g.normals[i * 3 + ax];
        nc += double(c.normals[i * 3 + ax]) * c.normals[i * 3 + ax];
        ng += double(g.normals[i * 3 + ax]) * g.normals[i * 3 + ax];
      }
      const double cosang = std::clamp(dotp / std::sqrt(nc * ng), -1.0, 1.0);
      const double deg = std::acos(cosang) * 180.0 / 3.14159265358979323846;
      p.max_angle_deg = std::max(p.max_angle_deg, deg);
      ++p.normals_compared;
      p.normals_apart += deg > angle_limit_deg;
    }
  }
  return p;
}

void expect_parity(const std::shared_ptr<const RenderTree>& tree_ptr, FrameRequest req,
                   const std::vector<std::uint8_t>* marginal_in, const std::string& what) {
  const RenderTree& tree = *tree_ptr;
  for (Precision precision : {Precision::f32, Precision::f64}) {
    req.precision = precision;
    req.want_depth = true;
    CpuRenderer cpu;
    Frame c, g;
    const FrameStats sc = cpu.render(tree_ptr, req, c);
    const FrameStats sg = gpu()->render(tree_ptr, req, g);
    ASSERT_FALSE(sg.cancelled);
    const std::vector<std::uint8_t> marginal = marginal_in ? *marginal_in : boundary_mask(c);
    const bool f32 = precision == Precision::f32;
    const Parity p = compare(tree, req, c, g, marginal, f32 ? 0 : 2, f32 ? 0.5 : 0.01);
    const double limit = f32 ? 1e-4 : 1e-7;
    std::printf("parity %s %s: %zu px, %zu hits, %zu compared, %zu mismatched (+%zu marginal), max %.3g voxel, "
                "%zu rgb channels > 2 apart, normals max %.3g deg (%zu of %zu apart); levels cpu %d..%d gpu %d..%d\n",
                what.c_str(), to_string(precision).c_str(), p.pixels, p.cpu_hits, p.compared, p.hit_mismatch,
                p.marginal_mismatch, p.max_voxels, p.rgb_over_2, p.max_angle_deg, p.normals_apart, p.normals_compared,
                sc.level_min, sc.level_max, sg.level_min, sg.level_max);
    EXPECT_EQ(p.hit_mismatch, 0u) << what << " " << to_string(precision) << ": hit pixels differ outside the margin";
    EXPECT_LE(p.max_voxels, limit) << what << " " << to_string(precision);
    // The GPU's own counters: atomics and readback.
    auto finite = [](float d) { return std::isfinite(d); };
    EXPECT_EQ(sg.hit_pixels, static_cast<std::size_t>(std::count_if(g.depth.begin(), g.depth.end(), finite))) << what;
    EXPECT_EQ(sg.tiles_done, sg.tiles_total) << what;
    EXPECT_EQ(sg.rays, sc.rays) << what;
    if (req.want_normals) {
      EXPECT_GT(p.normals_compared, 0u) << what;
    }
    EXPECT_LE(p.normals_apart, p.normals_compared / 1000) << what << ": normals differ (max " << p.max_angle_deg << " deg)";
    EXPECT_EQ(sc.level_min, sg.level_min) << what;
    EXPECT_EQ(sc.level_max, sg.level_max) << what;
    EXPECT_LE(p.rgb_over_2, p.pixels / 1000 + 3 * (p.hit_mismatch + p.marginal_mismatch)) << what;
  }
}

class GpuGolden : public ::testing::TestWithParam<std::string> {};

TEST_P(GpuGolden, MatchesTheCpuBackend) {
  ISO_REQUIRE_SHARED();
  ISO_REQUIRE_GPU();
  const auto c = test::golden_case(GetParam());
  auto tree = test::golden_tree(c);
  const auto marginal_npy = test::read_npy(test::shared_path("golden/" + c["marginal"].get<std::string>()));
  std::vector<std::uint8_t> marginal(marginal_npy.values.size());
  for (std::size_t i = 0; i < marginal.size(); ++i) marginal[i] = marginal_npy.values[i] != 0;
  expect_parity(tree, test::golden_request(c, Precision::f32), &marginal, GetParam());
}

// Without ../shared the list is empty: the suite is then not instantiated, which is a skip, not a failure.
GTEST_ALLOW_UNINSTANTIATED_PARAMETERIZED_TEST(GpuGolden);
INSTANTIATE_TEST_SUITE_P(Cases, GpuGolden, ::testing::ValuesIn(test::golden_case_names()),
                         [](const auto& p) { return p.param; });

struct SyntheticCase {
  const char* name;
  int degree;
  int level;  ///< or kAutoLevel
  RootMethod roots;
};

void PrintTo(const SyntheticCase& c, std::ostream* os) {
  *os << c.name << " degree " << c.degree << " level " << (c.level == kAutoLevel ? "auto" : std::to_string(c.level))
      << " " << to_string(c.roots);
}

/// The mid-range isosurface of a tree, seen from outside its volume at `level`.
FrameRequest scene(const RenderTree& tree, int level, int width, int height) {
  FrameRequest req;
  const auto range = tree.value_range();
  req.isos = {IsoSurface{0.5 * (range[0] + range[1])}};
  const auto d = tree.dims();
  const auto sp = tree.spacing();
  const Vec3<double> mid{0.5 * (d[0] - 1) * sp[0], 0.5 * (d[1] - 1) * sp[1], 0.5 * (d[2] - 1) * sp[2]};
  req.camera.target = mid;
  req.camera.eye = mid + Vec3<double>{1.7 * d[0] * sp[0], -1.1 * d[1] * sp[1], 0.9 * d[2] * sp[2]};
  req.camera.up = {0, 0, 1};
  req.camera.width = width;
  req.camera.height = height;
  req.level = level;
  req.want_depth = true;
  return req;
}

class GpuSynthetic : public ::testing::TestWithParam<SyntheticCase> {};

TEST_P(GpuSynthetic, MatchesTheCpuBackend) {
  ISO_REQUIRE_GPU();
  const SyntheticCase& sc = GetParam();
  const Volume v = make_synthetic(sc.name, 64);
  auto tree = test::build_tree(v, sc.degree, 3);
  FrameRequest req = scene(*tree, sc.level, 320, 240);
  req.roots = sc.roots;
  req.want_normals = true;
  expect_parity(tree, req, nullptr, std::string(sc.name) + " d" + std::to_string(sc.degree) + " level " +
                                         (sc.level == kAutoLevel ? "auto" : std::to_string(sc.level)) + " " +
                                         to_string(sc.roots));
}

INSTANTIATE_TEST_SUITE_P(
    Hard, GpuSynthetic,
    ::testing::Values(SyntheticCase{"sphere", 1, 0, RootMethod::bernstein}, SyntheticCase{"sphere", 2, 0, RootMethod::bernstein},
                      SyntheticCase{"sphere", 3, 0, RootMethod::bernstein}, SyntheticCase{"sphere", 3, 0, RootMethod::sturm},
                      SyntheticCase{"sphere", 3, 0, RootMethod::march}, SyntheticCase{"torus", 3, 1, RootMethod::bernstein},
                      SyntheticCase{"marschner-lobb", 3, 0, RootMethod::bernstein},
                      SyntheticCase{"marschner-lobb", 1, 0, RootMethod::bernstein},
                      SyntheticCase{"marschner-lobb", 3, kAutoLevel, RootMethod::bernstein},
                      SyntheticCase{"shepp-logan", 2, kAutoLevel, RootMethod::bernstein}),
    [](const auto& p) {
      std::string n = std::string(p.param.name) + "_d" + std::to_string(p.param.degree) + "_" +
                      (p.param.level == kAutoLevel ? "auto" : "l" + std::to_string(p.param.level)) + "_" +
                      to_string(p.param.roots);
      std::replace(n.begin(), n.end(), '-', '_');
      return n;
    });

// Compact trees (16- and 8-bit coefficients, their bounds as 16- and 8-bit codes): the device decodes the codes
// as the host does (level_view.h's node_bounds, cell_poly.h's gathers), exact and error-bounded auto levels.
class GpuCompact : public ::testing::TestWithParam<int> {};

TEST_P(GpuCompact, MatchesTheCpuBackend) {
  ISO_REQUIRE_GPU();
  const Volume v = make_synthetic("marschner-lobb", 64);
  BuildOptions o;
  o.degree = 3;
  o.levels = 3;
  o.coef_bits = GetParam();
  const std::shared_ptr<const RenderTree> tree = RenderTree::build(v, o);
  ASSERT_TRUE(tree->level(0).layout.compact_bounds);
  for (int level : {0, kAutoLevel}) {
    FrameRequest req = scene(*tree, level, 320, 240);
    req.want_normals = true;
    expect_parity(tree, req, nullptr, "marschner-lobb d3 " + std::to_string(GetParam()) + "-bit level " +
                                          (level == kAutoLevel ? std::string("auto") : std::string("0")));
  }
}

INSTANTIATE_TEST_SUITE_P(Bits, GpuCompact, ::testing::Values(16, 8),
                         [](const auto& p) { return "coef" + std::to_string(p.param); });

TEST(GpuBackend, ReportsItselfOrWhyNot) {
  const cuda::DeviceInfo info = cuda::probe_device();
  if (!info.available) {
    EXPECT_FALSE(info.why.empty());
    EXPECT_THROW(cuda::make_cuda_backend(), std::runtime_error);
    GTEST_SKIP() << "skipped: " << info.why;
  }
  EXPECT_EQ(gpu()->name(), "cuda");
  EXPECT_NE(gpu()->device().find(info.name), std::string::npos);
}

/// Renders every job from 2 × frames_in_flight threads at once, each in its own order, three times over, on
/// `backend`; returns how many frames differed from the jobs' reference frames, and the first error.
struct ConcurrentRun {
  int mismatches = 0;
  std::string error;
};
struct Job {
  std::shared_ptr<const RenderTree> tree;
  FrameRequest req;
  Frame reference;
};
ConcurrentRun render_concurrently(Backend& backend, const std::vector<Job>& jobs) {
  const int threads = 2 * backend.frames_in_flight();
  std::vector<ConcurrentRun> runs(static_cast<std::size_t>(threads));
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      ConcurrentRun& run = runs[static_cast<std::size_t>(t)];
      try {
        Frame f;
        for (int round = 0; round < 3; ++round)
          for (std::size_t k = 0; k < jobs.size(); ++k) {
            const Job& j = jobs[(k * 7 + static_cast<std::size_t>(t)) % jobs.size()];
            backend.render(j.tree, j.req, f);
            if (f.rgb != j.reference.rgb ||
                std::memcmp(f.depth.data(), j.reference.depth.data(), f.depth.size() * sizeof(float)) != 0)
              ++run.mismatches;
          }
      } catch (const std::exception& e) {
        run.error = e.what();
      }
    });
  for (auto& th : pool) th.join();
  ConcurrentRun all;
  for (const auto& r : runs) {
    all.mismatches += r.mismatches;
    if (all.error.empty()) all.error = r.error;
  }
  return all;
}

TEST(GpuBackend, FramesInFlightOnSharedTreesMatchFramesRenderedOneAtATime) {
  ISO_REQUIRE_GPU();
  ASSERT_GT(gpu()->frames_in_flight(), 1);
  std::vector<Job> jobs;
  std::size_t largest = 0;
  const std::pair<const char*, int> fields[] = {{"sphere", 3}, {"torus", 2}, {"marschner-lobb", 1}};
  for (const auto& [name, degree] : fields) {
    auto tree = test::build_tree(make_synthetic(name, 48), degree, 2);
    largest = std::max(largest, tree->resident_bytes());
    for (int level : {0, 1, kAutoLevel}) jobs.push_back({tree, scene(*tree, level, 200, 150), {}});
  }
  // References from a backend of their own, one frame at a time, so that the backends below start cold: their
  // uploads (fixed levels first, the rest on the first auto frame) race with frames in flight.
  {
    auto serial = cuda::make_cuda_backend();
    for (auto& j : jobs) ASSERT_FALSE(serial->render(j.tree, j.req, j.reference).cancelled);
  }
  const ConcurrentRun roomy = render_concurrently(*gpu(), jobs);
  EXPECT_EQ(roomy.error, "");
  EXPECT_EQ(roomy.mismatches, 0) << "frames in flight differ from the ones rendered one at a time";
  // Room for one and a half trees: trees are evicted and uploaded again all the time, never one a frame uses;
  // a frame whose tree does not fit beside the ones in use waits instead of failing.
  cuda::CudaOptions o;
  o.memory_budget = largest * 3 / 2;
  auto tight = cuda::make_cuda_backend(o);
  const ConcurrentRun evicting = render_concurrently(*tight, jobs);
  EXPECT_EQ(evicting.error, "");
  EXPECT_EQ(evicting.mismatches, 0) << "frames differ while trees are evicted and uploaded again";
}

TEST(GpuBackend, TheTreeBudgetEvictsTheLeastRecentlyUsedTreeAndRefusesWhatCannotFit) {
  ISO_REQUIRE_GPU();
  // Three trees of three sizes, so the resident bytes tell which are on the device.
  auto a = test::build_tree(make_synthetic("sphere", 48), 3, 2);
  auto b = test::build_tree(make_synthetic("torus", 56), 3, 2);
  auto c = test::build_tree(make_synthetic("sphere", 64), 3, 2);
  ASSERT_LT(a->resident_bytes(), b->resident_bytes());
  ASSERT_LT(b->resident_bytes(), c->resident_bytes());
  // Room for any two (B and C being the largest pair), not for all three: with A used after B, C must evict B.
  cuda::CudaOptions o;
  o.memory_budget = b->resident_bytes() + c->resident_bytes() + (std::size_t(64) << 10);  // + the views arrays
  ASSERT_GT(a->resident_bytes(), std::size_t(64) << 10);
  auto backend = cuda::make_cuda_backend(o);
  Frame f, first_a;
  ASSERT_FALSE(backend->render(a, scene(*a, kAutoLevel, 200, 150), first_a).cancelled);
  const std::size_t with_a = backend->resident_bytes();  // A, its views and the frame buffers
  ASSERT_FALSE(backend->render(b, scene(*b, kAutoLevel, 200, 150), f).cancelled);
  EXPECT_NEAR(double(backend->resident_bytes()), double(with_a + b->resident_bytes()), 64 << 10) << "A and B fit";
  ASSERT_FALSE(backend->render(a, scene(*a, kAutoLevel, 200, 150), f).cancelled);
  EXPECT_EQ(f.rgb, first_a.rgb);
  ASSERT_FALSE(backend->render(c, scene(*c, kAutoLevel, 200, 150), f).cancelled);
  EXPECT_NEAR(double(backend->resident_bytes()), double(with_a + c->resident_bytes()), 64 << 10)
      << "C should have evicted B, the least recently used, and kept A";
  ASSERT_FALSE(backend->render(b, scene(*b, kAutoLevel, 200, 150), f).cancelled);  // B again: evicts A
  EXPECT_NEAR(double(backend->resident_bytes()), double(with_a - a->resident_bytes() + b->resident_bytes() +
                                                        c->resident_bytes()), 64 << 10);
  // A budget below one tree: a clear error naming the flag, and the backend still works for what fits.
  o.memory_budget = a->resident_bytes() / 4;
  auto small = cuda::make_cuda_backend(o);
  try {
    small->render(a, scene(*a, kAutoLevel, 200, 150), f);
    ADD_FAILURE() << "a tree four times the budget was uploaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--gpu-memory-budget"), std::string::npos) << e.what();
  }
  auto tiny = test::build_tree(make_synthetic("sphere", 16), 1, 0);
  EXPECT_FALSE(small->render(tiny, scene(*tiny, 0, 200, 150), f).cancelled);
  // A budget larger than the device: refused when the backend is made.
  o.memory_budget = cuda::probe_device().total_bytes * 2;
  EXPECT_THROW(cuda::make_cuda_backend(o), std::runtime_error);
}

}  // namespace
}  // namespace iso
