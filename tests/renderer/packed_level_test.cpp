// The packed level layout the render tree stores and the CUDA backend uploads (packed_level.h), checked on the
// CPU: the tree's views point into each level's one buffer at the layout's aligned, non-overlapping offsets, and a
// copy of that buffer alone (as a device holds it) gives, through its relocated views, bit for bit the same rays
// at every level and degree.
#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "iso/dispatch_degree.h"
#include "iso/packed_level.h"
#include "iso/pixel_kernel_setup.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

TEST(PackedLevel, OffsetsAreAlignedAndDisjoint) {
  for (const bool cell_ranges : {true, false}) {
    BuildOptions opt;
    opt.degree = 3;
    opt.levels = 2;
    opt.cell_ranges = cell_ranges;
    auto tree = RenderTree::build(make_marschner_lobb(40), opt);
    for (int j = 0; j < tree->level_count(); ++j) {
      const Level& L = tree->level(j);
      const PackedLevelLayout& p = L.layout;
      const LevelView v = tree->view(j);
      const float* base = L.storage.data();
      ASSERT_EQ(p.mip_count, static_cast<int>(L.mip_min.size()));
      ASSERT_EQ(v.coef, base + p.coef);
      ASSERT_EQ(L.coef.size(), static_cast<std::size_t>(L.dims[0]) * L.dims[1] * L.dims[2]);
      std::size_t end = p.coef + L.coef.size();
      for (int m = 0; m < p.mip_count; ++m) {
        const auto mm = static_cast<std::size_t>(m);
        EXPECT_EQ(p.mip_min[m] % 64, 0u);
        EXPECT_EQ(p.mip_max[m] % 64, 0u);
        EXPECT_EQ(v.mip_min[m], base + p.mip_min[m]);
        EXPECT_EQ(v.mip_max[m], base + p.mip_max[m]);
        const auto& md = L.mip_dims[mm];
        EXPECT_EQ(L.mip_min[mm].size(), static_cast<std::size_t>(md[0]) * md[1] * md[2]);
        EXPECT_GE(p.mip_min[m], end) << "level " << j << " mip " << m << " overlaps the array before it";
        end = p.mip_min[m] + L.mip_min[mm].size();
        EXPECT_GE(p.mip_max[m], end);
        end = p.mip_max[m] + L.mip_max[mm].size();
      }
      EXPECT_EQ(p.has_cell_range, cell_ranges);
      if (cell_ranges) {
        EXPECT_EQ(p.cell_range % 64, 0u);
        EXPECT_GE(p.cell_range, end);
        EXPECT_EQ(v.cell_range, reinterpret_cast<const std::uint8_t*>(base + p.cell_range));
        EXPECT_EQ(L.cell_range.size(), 8 * L.mip_min[0].size());
        end = p.cell_range + (L.cell_range.size() + 3) / 4;
      } else {
        EXPECT_EQ(v.cell_range, nullptr);
      }
      EXPECT_GE(p.total_floats, end);
      EXPECT_EQ(L.storage.size(), p.total_floats);
      EXPECT_EQ(L.stored_bytes(), p.bytes());
    }
  }
}

TEST(PackedLevel, RaysThroughACopyOfTheBufferMatchTheTreesViewsExactly) {
  for (int degree = 1; degree <= 3; ++degree) {
    auto tree = test::build_tree(make_marschner_lobb(40), degree, 2);
    FrameRequest r;
    r.camera.eye = {95, -60, 70};
    r.camera.target = {19.5, 19.5, 19.5};
    r.camera.up = {0, 0, 1};
    r.camera.width = 48;
    r.camera.height = 36;
    r.isos = {IsoSurface{0.5}};
    const PixelKernel<float> k = make_pixel_kernel<float>(*tree, r);
    for (int j = 0; j < tree->level_count(); ++j) {
      // The level's buffer alone, copied elsewhere: what a device upload holds.
      const Level& L = tree->level(j);
      const std::vector<float> buffer(L.storage.begin(), L.storage.end());
      const LevelView own = tree->view(j);
      const LevelView packed = packed_view(own, L.layout, buffer.data());
      // Every array of the relocated view lies in the copy, so the copy alone serves the rays below.
      auto in_copy = [&](const void* p) {
        const auto* b = reinterpret_cast<const char*>(buffer.data());
        return p >= b && p < b + buffer.size() * sizeof(float);
      };
      ASSERT_TRUE(in_copy(packed.coef));
      for (int m = 0; m < packed.mip_count; ++m) {
        ASSERT_TRUE(in_copy(packed.mip_min[m])) << "mip " << m;
        ASSERT_TRUE(in_copy(packed.mip_max[m])) << "mip " << m;
      }
      ASSERT_TRUE(degree == 1 ? packed.cell_range == nullptr : in_copy(packed.cell_range));
      std::size_t hits = 0;
      dispatch_degree(tree->degree(), [&](auto deg) {
        constexpr int D = decltype(deg)::value;
        for (int py = 0; py < r.camera.height; ++py)
          for (int px = 0; px < r.camera.width; ++px) {
            const Ray<float> ray = pixel_ray(k.camera, float(px), float(py));
            const TraceResult<float> a = trace_ray<float, D>(own, k.params, ray);
            const TraceResult<float> b = trace_ray<float, D>(packed, k.params, ray);
            ASSERT_EQ(a.hit, b.hit) << "degree " << D << " level " << j << " pixel " << px << "," << py;
            hits += a.hit ? 1 : 0;
            if (a.hit) {
              ASSERT_EQ(std::memcmp(&a.depth, &b.depth, sizeof(float)), 0);
            }
            ASSERT_EQ(std::memcmp(a.rgb, b.rgb, sizeof(a.rgb)), 0);
          }
      });
      EXPECT_GT(hits, 100u) << "degree " << degree << " level " << j << ": the view shows too little to compare";
    }
  }
}

}  // namespace
}  // namespace iso
