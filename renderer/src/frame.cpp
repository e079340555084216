// The frame types' names and the request checks every backend shares (frame.h).
#include "iso/frame.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <type_traits>

#include "iso/render_tree.h"

namespace iso {
namespace {
struct PrecisionName {
  const char* name;
  Precision value;
};
// Accepted spellings first, the canonical one (to_string's) first per value.
constexpr PrecisionName kPrecisionNames[] = {
    {"float", Precision::f32}, {"double", Precision::f64}, {"f32", Precision::f32},
    {"single", Precision::f32}, {"f64", Precision::f64}};
struct RootName {
  const char* name;
  RootMethod value;
};
constexpr RootName kRootNames[] = {
    {"bernstein", RootMethod::bernstein}, {"sturm", RootMethod::sturm}, {"march", RootMethod::march}};
}  // namespace

Precision parse_precision(const std::string& s) {
  for (const auto& n : kPrecisionNames)
    if (s == n.name) return n.value;
  throw std::invalid_argument("unknown precision '" + s + "' (use float or double)");
}
RootMethod parse_root_method(const std::string& s) {
  for (const auto& n : kRootNames)
    if (s == n.name) return n.value;
  throw std::invalid_argument("unknown root finder '" + s + "' (use bernstein, sturm or march)");
}
std::string to_string(Precision p) {
  for (const auto& n : kPrecisionNames)
    if (n.value == p) return n.name;
  return "?";
}
std::string to_string(RootMethod m) {
  for (const auto& n : kRootNames)
    if (n.value == m) return n.name;
  return "?";
}

void validate_request(const FrameRequest& r, const RenderTree& tree) {
  auto fail = [](const std::string& m) { throw std::invalid_argument(m); };
  const Camera& c = r.camera;
  if (c.width < 1 || c.height < 1 || c.width > kMaxImageSide || c.height > kMaxImageSide)
    fail("image size " + std::to_string(c.width) + "x" + std::to_string(c.height) + " is outside 1.." +
         std::to_string(kMaxImageSide));
  if (static_cast<std::int64_t>(c.width) * c.height > kMaxImagePixels)
    fail("image size " + std::to_string(c.width) + "x" + std::to_string(c.height) + " is over " +
         std::to_string(kMaxImagePixels) + " pixels");
  if (r.isos.empty() || static_cast<int>(r.isos.size()) > kMaxIsosurfaces)
    fail("between 1 and " + std::to_string(kMaxIsosurfaces) + " isosurfaces are needed, not " +
         std::to_string(r.isos.size()));
  for (const auto& s : r.isos) {
    if (!std::isfinite(s.value)) fail("isovalue must be finite");
    if (!(s.opacity >= 0 && s.opacity <= 1)) fail("opacity must be in [0, 1]");
    for (double ch : s.color)
      if (!(ch >= 0 && ch <= 1)) fail("colour components must be in [0, 1]");
  }
  if (r.level != kAutoLevel && (r.level < 0 || r.level >= tree.level_count()))
    fail("level " + std::to_string(r.level) + " is outside 0.." + std::to_string(tree.level_count() - 1));
  if (!(r.lod_bias > 0) || !std::isfinite(r.lod_bias)) fail("lod bias must be positive");
  if (!(r.lod_pixels > 0 && (r.lod_pixels <= kMaxLodPixels || r.lod_pixels == HUGE_VAL)))
    fail("lod pixels (the auto level's error budget) must be in (0, " + std::to_string(static_cast<int>(kMaxLodPixels)) +
         "] or +inf (fastest)");
  if (!(r.march_step_voxels > 0) || r.march_step_voxels > kMaxMarchStepVoxels)
    fail("march step must be in (0, 16] voxels");
  auto finite3 = [](const Vec3<double>& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); };
  if (!finite3(c.eye) || !finite3(c.target) || !finite3(c.up)) fail("camera vectors must be finite");
  Vec3<double> f = c.target - c.eye;
  if (!(length(f) > 0)) fail("camera eye and target coincide");
  // Finite coordinates can still overflow the frame's arithmetic (1e308 − (−1e308)); NaNs would pass the
  // comparisons below, so test for a finite, well-defined frame explicitly.
  if (!std::isfinite(length(f)) || !std::isfinite(length(c.up))) fail("camera vectors are too large");
  const double side = length(cross(normalize(f), normalize(c.up)));
  if (!(side >= 1e-9)) fail("camera up is zero or parallel to the view direction");
  if (!c.orthographic && !(c.fovy_deg > 0 && c.fovy_deg < 180)) fail("fovy must be in (0, 180) degrees");
  if (c.orthographic && !(c.ortho_height > 0 && std::isfinite(c.ortho_height)))
    fail("orthographic height must be positive and finite");
  validate_look_inside(r, tree);
}

void Frame::use_memory(std::pmr::memory_resource* memory) {
  if (memory == this->memory()) return;
  width = height = 0;
  auto renew = [memory](auto& buffer) {
    using Buffer = std::remove_reference_t<decltype(buffer)>;
    std::destroy_at(&buffer);
    std::construct_at(&buffer, typename Buffer::allocator_type(memory));  // noexcept: nothing allocated yet
  };
  renew(rgb);
  renew(depth);
  renew(normals);
}

double LodErrorStats::bin_upper_px(int b) {
  if (b <= 0) return 0.0;
  if (b >= kBins - 1) return HUGE_VAL;
  return std::ldexp(1.0, b - 9);
}

double LodErrorStats::quantile_px(double p) const {
  std::uint64_t total = 0;
  for (std::uint64_t n : bins) total += n;
  if (total == 0) return 0.0;
  // The smallest bin whose cumulative count reaches p of the total.
  const double need = p * static_cast<double>(total);
  std::uint64_t seen = 0;
  for (int b = 0; b < kBins; ++b) {
    seen += bins[static_cast<std::size_t>(b)];
    if (static_cast<double>(seen) >= need && seen > 0) return std::min(bin_upper_px(b), max_px);
  }
  return max_px;
}

void LodErrorStats::add(const LodErrorStats& o) {
  for (int b = 0; b < kBins; ++b) bins[static_cast<std::size_t>(b)] += o.bins[static_cast<std::size_t>(b)];
  for (int j = 0; j < kLevels; ++j) level_pixels[static_cast<std::size_t>(j)] += o.level_pixels[static_cast<std::size_t>(j)];
  max_px = std::max(max_px, o.max_px);
}

void add_slice(FrameStats& total, const FrameStats& slice) {
  if (slice.tiles_done > 0) {
    total.level_min = total.tiles_done > 0 ? std::min(total.level_min, slice.level_min) : slice.level_min;
    total.level_max = total.tiles_done > 0 ? std::max(total.level_max, slice.level_max) : slice.level_max;
  }
  total.render_ms += slice.render_ms;
  total.rays = slice.rays;
  total.hit_pixels += slice.hit_pixels;
  total.nodes += slice.nodes;
  total.cells += slice.cells;
  total.polys += slice.polys;
  total.roots += slice.roots;
  total.lod.add(slice.lod);
  total.tiles_done += slice.tiles_done;
  total.tiles_total = slice.tiles_total;
  total.next_tile = slice.next_tile;
  total.cancelled = slice.cancelled;
}

void prepare_frame(const FrameRequest& r, Frame& out) {
  const int w = r.camera.width, h = r.camera.height;
  const std::size_t pixels = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  if (out.width != w || out.height != h || out.rgb.size() != pixels * 3) {
    out.width = w;
    out.height = h;
    out.rgb.clear();
    out.rgb.resize(pixels * 3);  // default-initialised (FrameAllocator), then zeroed in one memset
    if (!out.rgb.empty()) std::memset(out.rgb.data(), 0, out.rgb.size());
  }
  // New elements are zero, as a value-initialising resize would make them; kept ones are left alone.
  auto size_zeroed = [](FrameBuffer<float>& buffer, std::size_t n) {
    const std::size_t old = std::min(buffer.size(), n);
    buffer.resize(n);
    if (n > old) std::memset(buffer.data() + old, 0, (n - old) * sizeof(float));
  };
  size_zeroed(out.depth, r.want_depth ? pixels : 0);
  size_zeroed(out.normals, r.want_normals ? pixels * 3 : 0);
}

}  // namespace iso
