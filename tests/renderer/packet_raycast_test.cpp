// The CPU's ray packets (packet_raycast.h) against one ray at a time: the same cells per lane, in the same order,
// with bit-identical intervals, and the same frames (colour, depth, normals and counters) on hard cases.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <tuple>
#include <vector>

#include "iso/cpu_renderer.h"
#include "iso/packet_raycast.h"
#include "iso/synthetic.h"
#include "iso/traverse.h"
#include "support/frame_expect.h"
#include "support/test_support.h"

namespace iso {
namespace {

constexpr int kLanes = 16;

struct Visit {
  int i, j, k;
  float t0, t1;
  bool operator==(const Visit& o) const {
    return std::tie(i, j, k, t0, t1) == std::tie(o.i, o.j, o.k, o.t0, o.t1);
  }
};

// One ray alone: the cells traverse_level visits, stopping after `stop_after` of them (0: never).
template <TraversalOrder Order = TraversalOrder::nearest_in_place>
std::vector<Visit> scalar_visits(const LevelView& v, const CellRay<float>& ray, float t_len, const IsoSet<float>& isos,
                                 bool cull, int stop_after, TraversalCounters& counters) {
  std::vector<Visit> out;
  traverse_level<Order>(v, ray, isos, 0.0f, t_len, cull, counters, [&](int i, int j, int k, float t0, float t1) {
    out.push_back({i, j, k, t0, t1});
    return stop_after > 0 && static_cast<int>(out.size()) == stop_after;
  });
  return out;
}

// The packet's cell step for the test: records each lane's cells, and a lane is done after its stop_after-th.
struct RecordingStep {
  std::vector<Visit>* per_lane;
  const int* stop_after;
  std::uint32_t operator()(int i, int j, int k, std::uint32_t in, const float* a0, const float* a1) const {
    std::uint32_t done = 0;
    for (int l = 0; l < kLanes; ++l) {
      if (!((in >> l) & 1u)) continue;
      per_lane[l].push_back({i, j, k, a0[l], a1[l]});
      if (stop_after[l] > 0 && static_cast<int>(per_lane[l].size()) == stop_after[l]) done |= 1u << l;
    }
    return done;
  }
};

// Rays of one sign pattern from a common region, some of them degenerate: directions along the diagonals and
// origins on cell corners, so that mid-planes are crossed at equal parameters (the walk's ties). Each lane's
// cells are also those of the GPU's plain-stack traversal of the same ray, in the same order.
TEST(PacketTraverse, EachLaneVisitsItsOwnCellsInItsOwnOrder) {
  const auto tree = test::build_tree(test::random_volume({21, 19, 23}, 7), 3, 1);
  const LevelView v = tree->view(0);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  int packets = 0, degenerate_lanes = 0, stopped_lanes = 0, left_out_lanes = 0;
  std::size_t visits = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const bool degenerate = trial % 3 == 0;
    const Vec3<float> base{unit(rng) - 0.5f, unit(rng) - 0.5f, unit(rng) - 0.5f};
    const Vec3<float> centre{unit(rng) * 16.0f, unit(rng) * 16.0f, unit(rng) * 16.0f};
    IsoSet<float> isos;
    isos.count = 1;
    isos.value[0] = 20.0f + 60.0f * unit(rng);
    const bool cull = trial % 5 != 0;
    CellRay<float> rays[kLanes];
    float t_len[kLanes];
    int stop_after[kLanes];
    std::uint32_t lanes = 0;
    int mask = -1;
    for (int l = 0; l < kLanes; ++l) {
      Vec3<float> o = centre + Vec3<float>{unit(rng), unit(rng), unit(rng)} * 2.0f;
      Vec3<float> d = base + Vec3<float>{unit(rng), unit(rng), unit(rng)} * 0.1f;
      if (degenerate) {
        // A corner of the grid and a diagonal whose components have equal magnitude (or one of them zero).
        o = Vec3<float>{float(static_cast<int>(o.x)), float(static_cast<int>(o.y)), float(static_cast<int>(o.z))};
        const float sx = base.x < 0 ? -1.0f : 1.0f, sy = base.y < 0 ? -1.0f : 1.0f, sz = base.z < 0 ? -1.0f : 1.0f;
        d = l % 4 == 3 ? Vec3<float>{sx, sy, 0.0f} : Vec3<float>{sx, sy * float(1 + l % 2), sz};
        ++degenerate_lanes;
      }
      rays[l] = make_cell_ray(o, d);
      t_len[l] = 60.0f * (0.5f + unit(rng));
      stop_after[l] = l % 3 == 0 ? 1 + static_cast<int>(unit(rng) * 6.0f) : 0;
      if (mask < 0) mask = rays[l].sign_mask;
      if (rays[l].sign_mask == mask) lanes |= 1u << l;
    }
    std::vector<Visit> packet[kLanes];
    TraversalCounters packet_counters;
    traverse_packet<float, kLanes>(v, rays, t_len, lanes, mask, isos, cull, packet_counters,
                                   RecordingStep{packet, stop_after});
    TraversalCounters scalar_counters;
    for (int l = 0; l < kLanes; ++l) {
      if (!((lanes >> l) & 1u)) {
        EXPECT_TRUE(packet[l].empty()) << "lane " << l << " is not in the packet";
        ++left_out_lanes;
        continue;
      }
      const std::vector<Visit> alone = scalar_visits(v, rays[l], t_len[l], isos, cull, stop_after[l], scalar_counters);
      ASSERT_EQ(packet[l].size(), alone.size()) << "trial " << trial << " lane " << l;
      for (std::size_t q = 0; q < alone.size(); ++q)
        ASSERT_TRUE(packet[l][q] == alone[q]) << "trial " << trial << " lane " << l << " visit " << q << ": cell ("
                                              << packet[l][q].i << "," << packet[l][q].j << "," << packet[l][q].k
                                              << ") instead of (" << alone[q].i << "," << alone[q].j << ","
                                              << alone[q].k << ")";
      TraversalCounters plain_counters;
      const std::vector<Visit> plain =
          scalar_visits<TraversalOrder::plain_stack>(v, rays[l], t_len[l], isos, cull, stop_after[l], plain_counters);
      ASSERT_TRUE(plain == alone) << "trial " << trial << " lane " << l << ": the plain-stack traversal visits "
                                  << plain.size() << " cells, the nearest-in-place one " << alone.size();
      visits += alone.size();
      if (stop_after[l] > 0 && static_cast<int>(alone.size()) == stop_after[l]) ++stopped_lanes;
    }
    EXPECT_EQ(packet_counters.nodes, scalar_counters.nodes) << "trial " << trial;
    EXPECT_EQ(packet_counters.cells, scalar_counters.cells) << "trial " << trial;
    ++packets;
  }
  // The cases above must really have happened.
  EXPECT_EQ(packets, 400);
  EXPECT_GT(degenerate_lanes, 2000);
  EXPECT_GT(stopped_lanes, 300);
  EXPECT_GT(visits, 50000u);
  EXPECT_GT(left_out_lanes, 0);
}

struct FrameCase {
  const char* name;
  FrameRequest request;
};

FrameRequest view(std::vector<IsoSurface> isos, Vec3<double> eye, Vec3<double> target, int w, int h) {
  FrameRequest r;
  r.isos = std::move(isos);
  r.camera.eye = eye;
  r.camera.target = target;
  r.camera.up = {0, 0, 1};
  r.camera.width = w;
  r.camera.height = h;
  r.camera.fovy_deg = 35;
  r.want_normals = true;
  return r;
}

// Packets on and off give the same frame, bit for bit, and count the same work; so does the CUDA kernel's path
// (one ray at a time through the plain-stack traversal, TraversalOrder::plain_stack). Image sizes that are not
// multiples of 4 leave partial packets; cameras whose view holds an axis direction (the eye inside the volume,
// axis-aligned views) make packets whose rays differ in sign, traced alone.
void expect_same_frames(const std::shared_ptr<const RenderTree>& tree, const std::vector<FrameCase>& cases) {
  CpuRenderer renderer(tree);
  CpuRenderer device_path(tree);
  device_path.set_traversal_order(TraversalOrder::plain_stack);
  for (const FrameCase& c : cases) {
    for (Precision prec : {Precision::f32, Precision::f64}) {
      FrameRequest on = c.request;
      on.precision = prec;
      on.packets = true;
      FrameRequest off = on;
      off.packets = false;
      Frame a, b, d;
      const FrameStats sa = renderer.render(on, a), sb = renderer.render(off, b), sd = device_path.render(on, d);
      const std::string what = std::string(c.name) + (prec == Precision::f64 ? " (double)" : " (float)");
      test::expect_same_frame(a, sa, b, sb, what + ", one ray at a time");
      test::expect_same_frame(a, sa, d, sd, what + ", the GPU's plain-stack traversal");
      EXPECT_GT(sa.hit_pixels, 0u) << what << ": a case that hits nothing tests nothing";
    }
  }
}

std::vector<FrameCase> hard_cases(Vec3<double> mid, double extent, double iso_a, double iso_b) {
  std::vector<FrameCase> cases;
  cases.push_back({"oblique", view({IsoSurface{iso_a}}, mid + Vec3<double>{2.1, -2.6, 1.4} * extent, mid, 61, 47)});
  FrameCase two{"two surfaces, the front one transparent",
                view({IsoSurface{iso_a, {0.9, 0.6, 0.3}, 0.45}, IsoSurface{iso_b}},
                     mid + Vec3<double>{-2.3, 1.7, 0.9} * extent, mid, 45, 38)};
  cases.push_back(two);
  // The eye inside the volume: rays in every direction, packets straddling the axis planes through the eye.
  cases.push_back({"eye inside", view({IsoSurface{iso_a}}, mid + Vec3<double>{0.13, 0.07, -0.05} * extent,
                                      mid + Vec3<double>{1, 0.2, 0.1} * extent, 50, 42)});
  cases.back().request.camera.fovy_deg = 100;
  // Axis-aligned and orthographic: direction components exactly zero, rays along cell faces.
  FrameCase ortho{"orthographic along y",
                  view({IsoSurface{iso_a}}, mid + Vec3<double>{0, -3, 0} * extent, mid, 40, 36)};
  ortho.request.camera.orthographic = true;
  ortho.request.camera.ortho_height = 1.6 * extent;
  cases.push_back(ortho);
  FrameCase sturm = cases[0];
  sturm.name = "sturm";
  sturm.request.roots = RootMethod::sturm;
  cases.push_back(sturm);
  FrameCase march = cases[1];
  march.name = "march, two surfaces";
  march.request.roots = RootMethod::march;
  cases.push_back(march);
  FrameCase no_cull = cases[2];
  no_cull.name = "eye inside, no culling";
  no_cull.request.culling = false;
  cases.push_back(no_cull);
  FrameCase lod = cases[0];
  lod.name = "auto level";
  lod.request.level = kAutoLevel;
  lod.request.lod_bias = 6.0;
  cases.push_back(lod);
  return cases;
}

TEST(PacketFrames, SameFramesAsOneRayAtATimeOnNoise) {
  const Volume noise = test::random_volume({26, 22, 24}, 5);
  for (int degree = 1; degree <= 3; ++degree) {
    SCOPED_TRACE("degree " + std::to_string(degree));
    expect_same_frames(test::build_tree(noise, degree, 2), hard_cases({12.5, 10.5, 11.5}, 12.0, 50.0, 65.0));
  }
}

TEST(PacketFrames, SameFramesAsOneRayAtATimeOnTheSphere) {
  const Volume sphere = make_sphere(40);
  for (int degree = 2; degree <= 3; ++degree) {
    SCOPED_TRACE("degree " + std::to_string(degree));
    // Squared radii (the sphere's field is the squared distance from the middle).
    expect_same_frames(test::build_tree(sphere, degree, 2), hard_cases({19.5, 19.5, 19.5}, 19.5, 144.0, 36.0));
  }
}

}  // namespace
}  // namespace iso
