// Depth maps against scipy-based float64 references (../shared/golden/cases.json, CONVENTIONS §4–5) for the
// bernstein finder: no holes outside the marginal pixels, median depth error ≤ 1e-3 voxel, p99 ≤ 1e-2 voxel in
// float, and double tighter.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>

#include "iso/cpu_renderer.h"
#include "iso/render_tree.h"
#include "support/test_support.h"

namespace iso {
namespace {

struct DepthReport {
  int holes = 0, false_hits = 0, thin_sheets = 0, compared = 0;
  double median = 0, p99 = 0, max = 0;
};

nlohmann::json load_cases() {
  std::ifstream in(test::shared_path("golden/cases.json"));
  return nlohmann::json::parse(in);
}

std::shared_ptr<const RenderTree> tree_for(const nlohmann::json& c) {
  static std::map<std::string, std::shared_ptr<const RenderTree>> cache;
  const std::string key = c["volume"].get<std::string>() + "#" + std::to_string(c["degree"].get<int>());
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  LoadOptions lo;
  lo.spacing = std::array<double, 3>{c["spacing"][0].get<double>(), c["spacing"][1].get<double>(), c["spacing"][2].get<double>()};
  const Volume v = load_volume(test::shared_path(c["volume"].get<std::string>()), lo);
  BuildOptions opt;
  opt.degree = c["degree"].get<int>();
  opt.mode = parse_spline_mode(c["mode"].get<std::string>());
  opt.levels = 0;
  auto tree = RenderTree::build(v, opt);
  cache[key] = tree;
  return tree;
}

DepthReport compare(const nlohmann::json& c, Precision precision) {
  auto tree = tree_for(c);
  FrameRequest req;
  req.isos = {IsoSurface{c["iso"].get<double>()}};
  const auto& cam = c["camera"];
  req.camera.eye = {cam["eye"][0].get<double>(), cam["eye"][1].get<double>(), cam["eye"][2].get<double>()};
  req.camera.target = {cam["target"][0].get<double>(), cam["target"][1].get<double>(), cam["target"][2].get<double>()};
  req.camera.up = {cam["up"][0].get<double>(), cam["up"][1].get<double>(), cam["up"][2].get<double>()};
  req.camera.fovy_deg = cam["fovy"].get<double>();
  req.camera.width = c["width"].get<int>();
  req.camera.height = c["height"].get<int>();
  req.precision = precision;
  CpuRenderer renderer(tree);
  Frame f;
  renderer.render(req, f);
  const auto ref = test::read_npy(test::shared_path("golden/" + c["depth"].get<std::string>()));
  const auto marginal = test::read_npy(test::shared_path("golden/" + c["marginal"].get<std::string>()));
  const CameraFrame<double> fr = make_frame<double>(req.camera);
  const auto sp = tree->spacing();
  const double iso = c["iso"].get<double>();
  const double range = static_cast<double>(tree->value_range()[1]) - tree->value_range()[0];
  // A hit is "on the surface" when F there is the isovalue to a small fraction of the range.
  auto on_surface = [&](const Vec3<double>& x) {
    return std::fabs(tree->evaluate(0, x.x / sp[0], x.y / sp[1], x.z / sp[2]) - iso) < 1e-3 * range;
  };
  DepthReport r;
  std::vector<double> errors;
  for (int py = 0; py < f.height; ++py)
    for (int px = 0; px < f.width; ++px) {
      const std::size_t p = static_cast<std::size_t>(py) * f.width + px;
      if (marginal.values[p] != 0) continue;
      const double want = ref.values[p], got = f.depth[p];
      const Ray<double> ray = pixel_ray(fr, double(px), double(py));
      // World distance to index-space voxels along this ray.
      const double to_voxels = length(Vec3<double>{ray.dir.x / sp[0], ray.dir.y / sp[1], ray.dir.z / sp[2]});
      if (std::isfinite(want) && !std::isfinite(got)) {
        ++r.holes;
      } else if (!std::isfinite(want) && std::isfinite(got)) {
        // A real surface the reference's 0.1-voxel sampling stepped over is right, not a false hit.
        if (on_surface(ray.origin + ray.dir * got)) ++r.thin_sheets;
        else ++r.false_hits;
      } else if (std::isfinite(want)) {
        const double err = std::fabs(got - want) * to_voxels;
        if (got < want && err > 0.05 && on_surface(ray.origin + ray.dir * got)) {
          ++r.thin_sheets;
          continue;
        }
        errors.push_back(err);
      }
    }
  std::sort(errors.begin(), errors.end());
  r.compared = static_cast<int>(errors.size());
  if (!errors.empty()) {
    r.median = errors[errors.size() / 2];
    r.p99 = errors[std::min(errors.size() - 1, static_cast<std::size_t>(0.99 * errors.size()))];
    r.max = errors.back();
  }
  return r;
}

class GoldenDepth : public ::testing::TestWithParam<int> {};

TEST_P(GoldenDepth, BernsteinFloatAndDouble) {
  ISO_REQUIRE_SHARED();
  const auto cases = load_cases();
  const auto& c = cases.at(static_cast<std::size_t>(GetParam()));
  const DepthReport f = compare(c, Precision::f32);
  const DepthReport d = compare(c, Precision::f64);
  std::printf("%-22s float: median %.2e p99 %.2e max %.2e holes %d false %d thin %d | double: median %.2e p99 %.2e\n",
              c["case"].get<std::string>().c_str(), f.median, f.p99, f.max, f.holes, f.false_hits, f.thin_sheets, d.median,
              d.p99);
  EXPECT_GT(f.compared, c["hits"].get<int>() / 2);
  EXPECT_EQ(f.holes, 0);
  EXPECT_EQ(f.false_hits, 0);
  EXPECT_LE(f.median, 1e-3);
  EXPECT_LE(f.p99, 1e-2);
  EXPECT_EQ(d.holes, 0);
  EXPECT_EQ(d.false_hits, 0);
  EXPECT_LE(d.median, f.median);
  EXPECT_LE(d.p99, f.p99);
}

// Named after the case where the golden folder exists (names are generated at registration time).
std::string case_name(int index) {
  if (!test::shared_available()) return "case" + std::to_string(index);
  return load_cases().at(static_cast<std::size_t>(index))["case"].get<std::string>();
}

INSTANTIATE_TEST_SUITE_P(Cases, GoldenDepth, ::testing::Range(0, 30), [](const auto& param_info) { return case_name(param_info.param); });

}  // namespace
}  // namespace iso
