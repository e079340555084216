#pragma once
/// Helpers shared by the test suites: where ../shared is, and small readers for the golden files.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "iso/frame.h"
#include "iso/render_tree.h"

namespace iso::test {

/// A render tree of `v` with the given degree and coarse levels (the tests' usual build).
std::shared_ptr<const RenderTree> build_tree(const Volume& v, int degree, int levels,
                                             SplineMode mode = SplineMode::interpolate);

/// A w × h view of make_sphere(32) at isovalue 100 from outside, depth and normals asked for.
FrameRequest sphere32_view(int w, int h);

/// A volume of independent uniform samples in [0, 100) (seeded): noise, the hardest case for bounds.
Volume random_volume(std::array<int, 3> dims, unsigned seed);

/// Absolute path of `relative` inside the shared folder (ISO_SHARED_DIR, overridable with $ISO_SHARED_DIR).
std::string shared_path(const std::string& relative);
/// True when the shared folder holds data/ and golden/.
bool shared_available();

/// A NumPy .npy array (float64, float32 or bool), C order, as doubles.
struct NpyArray {
  std::vector<std::size_t> shape;
  std::vector<double> values;
};
/// Reads version 1/2 .npy files with dtypes <f8, <f4, |b1, |u1; throws std::runtime_error otherwise.
NpyArray read_npy(const std::string& path);

}  // namespace iso::test

/// Skips the test (with the reason) when ../shared is not there.
#define ISO_REQUIRE_SHARED()                                                   \
  do {                                                                         \
    if (!::iso::test::shared_available()) GTEST_SKIP() << "no ../shared folder"; \
  } while (0)
