// The GPU's traversal on the CPU: the CUDA kernel traces one ray per pixel through the plain-stack traversal
// (TraversalOrder::plain_stack), the CPU its packets through the nearest-in-place one. CpuRenderer's
// set_traversal_order(plain_stack) runs the kernel's path, so the two orders must give the same frame bit for
// bit (colour, depth, normals and every counter) on the golden cases and on the synthetic hard cases here, in
// float and double. packet_raycast_test.cpp checks the same on its hard cases (noise, the sphere) and cell by
// cell along random and degenerate rays. The sanitizer build runs all of it (deploy/sanitize.sh).
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "iso/cpu_renderer.h"
#include "iso/synthetic.h"
#include "support/frame_expect.h"
#include "support/golden_cases.h"
#include "support/test_support.h"

namespace iso {
namespace {

/// Renders `req` with the CPU's packets and with the GPU's per-pixel path and expects identical frames.
void expect_same_frame_both_orders(const std::shared_ptr<const RenderTree>& tree, FrameRequest req,
                                   const std::string& what) {
  CpuRenderer cpu(tree);
  CpuRenderer device_path(tree);
  device_path.set_traversal_order(TraversalOrder::plain_stack);
  for (Precision precision : {Precision::f32, Precision::f64}) {
    req.precision = precision;
    req.want_depth = true;
    req.want_normals = true;
    Frame a, b;
    const FrameStats sa = cpu.render(req, a), sb = device_path.render(req, b);
    const std::string name = what + " " + to_string(precision);
    ASSERT_GT(sa.hit_pixels, 0u) << name << ": a frame that hits nothing tests nothing";
    test::expect_same_frame(a, sa, b, sb, name);
  }
}

class GoldenTraversalOrder : public ::testing::TestWithParam<std::string> {};

TEST_P(GoldenTraversalOrder, PlainStackGivesTheCpuFrame) {
  ISO_REQUIRE_SHARED();
  const auto c = test::golden_case(GetParam());
  expect_same_frame_both_orders(test::golden_tree(c), test::golden_request(c, Precision::f32), GetParam());
}

GTEST_ALLOW_UNINSTANTIATED_PARAMETERIZED_TEST(GoldenTraversalOrder);
INSTANTIATE_TEST_SUITE_P(Cases, GoldenTraversalOrder, ::testing::ValuesIn(test::golden_case_names()),
                         [](const auto& p) { return p.param; });

/// The mid-range isosurface of a tree from outside its box (the GPU parity test's view), at `level`.
FrameRequest outside_view(const RenderTree& tree, int level, double iso_fraction) {
  FrameRequest req;
  const auto range = tree.value_range();
  req.isos = {IsoSurface{range[0] + iso_fraction * (range[1] - range[0])}};
  const auto d = tree.dims();
  const Vec3<double> mid{0.5 * (d[0] - 1), 0.5 * (d[1] - 1), 0.5 * (d[2] - 1)};
  req.camera.target = mid;
  req.camera.eye = mid + Vec3<double>{1.7 * d[0], -1.1 * d[1], 0.9 * d[2]};
  req.camera.up = {0, 0, 1};
  req.camera.width = 83;
  req.camera.height = 61;
  req.level = level;
  return req;
}

// Fields with structure at every scale, at fixed coarse levels and auto level (levels change between tiles),
// with all three root finders, two surfaces, no culling and the eye inside the volume.
TEST(TraversalOrder, PlainStackGivesTheCpuFrameOnHardFields) {
  struct Case {
    const char* field;
    int n, degree, level;
  };
  const Case cases[] = {{"marschner-lobb", 41, 3, 0}, {"marschner-lobb", 41, 1, kAutoLevel},
                        {"torus", 40, 2, 1},          {"shepp-logan", 48, 3, kAutoLevel},
                        {"shepp-logan", 48, 2, 2}};
  for (const Case& c : cases) {
    auto tree = test::build_tree(make_synthetic(c.field, c.n), c.degree, 2);
    const std::string what = std::string(c.field) + " d" + std::to_string(c.degree) + " level " +
                             (c.level == kAutoLevel ? std::string("auto") : std::to_string(c.level));
    FrameRequest req = outside_view(*tree, c.level, 0.5);
    req.lod_bias = 8.0;  // coarse levels within reach of an 83×61 frame
    expect_same_frame_both_orders(tree, req, what);
    FrameRequest sturm = req;
    sturm.roots = RootMethod::sturm;
    expect_same_frame_both_orders(tree, sturm, what + " sturm");
    FrameRequest march = req;
    march.roots = RootMethod::march;
    expect_same_frame_both_orders(tree, march, what + " march");
    FrameRequest two = req;
    two.isos = {IsoSurface{req.isos[0].value, {0.8, 0.5, 0.2}, 0.4},
                IsoSurface{tree->value_range()[0] + 0.3 * (tree->value_range()[1] - tree->value_range()[0])}};
    expect_same_frame_both_orders(tree, two, what + " two surfaces");
    FrameRequest inside = req;
    inside.camera.eye = inside.camera.target + Vec3<double>{0.11 * c.n, 0.05 * c.n, -0.07 * c.n};
    inside.camera.fovy_deg = 100;
    inside.culling = false;
    expect_same_frame_both_orders(tree, inside, what + " eye inside, no culling");
  }
}

}  // namespace
}  // namespace iso
