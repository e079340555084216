#pragma once
/// \file render_tree.h
/// The render tree: per resolution level, the B-spline coefficients (float32) and a min/max pyramid of
/// conservative cell bounds (CONVENTIONS §2–3, DESIGN.md). Built once per dataset, immutable afterwards, shared by
/// every session. Coefficients are stored, not per-voxel polynomials: a cell's polynomial is built on the fly.

#include <array>
#include <atomic>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "iso/big_buffer.h"
#include "iso/level_view.h"
#include "iso/packed_level.h"
#include "iso/volume.h"
#include "iso/wavelet.h"

namespace iso {

enum class SplineMode { interpolate, approximate };
SplineMode parse_spline_mode(const std::string& s);  ///< "interpolate" | "approximate"; throws std::invalid_argument
std::string to_string(SplineMode m);

/// Reports a build stage and its progress in [0, 1]; may be empty.
using BuildProgressFn = std::function<void(const std::string& stage, double fraction)>;

struct BuildOptions {
  int degree = 3;                    ///< 1, 2 or 3
  SplineMode mode = SplineMode::interpolate;
  int levels = -1;                   ///< coarse levels beyond level 0; −1 = automatic (down to ~8 cells per axis)
  int dual_order = 0;                ///< Ñ of the CDF pair; 0 = the default pair for the degree
  Border border = Border::mirror;    ///< DWT border rule
  double keep_fraction = 1.0;        ///< compression: keep this fraction of the largest detail coefficients
  double threshold = 0.0;            ///< compression: drop details with |d| < threshold (absolute)
  /// Per-cell Bernstein ranges (LevelView::cell_range; degree ≥ 2): one byte per cell, about half the candidate
  /// cells culled before their ray polynomial (15-25% off a frame), for ~19% more resident memory. Off: the
  /// tree of issue 2's 1.6× budget, the same images.
  bool cell_ranges = true;
  /// Coefficients stored as float32 (32), or as 16- or 8-bit fixed point over each level's coefficient range
  /// (half or a quarter of their memory). The bounds, cell ranges and error bounds are those of the rounded
  /// coefficients, so culling stays exact for the field rendered; the rounding shows in BuildStats::error.
  int coef_bits = 32;
  BuildProgressFn progress;
  /// Set from any thread to stop the build: it throws iso::Cancelled (thread_pool.h) within one plane's work.
  const std::atomic<bool>* cancel = nullptr;
};

/// How well the stored (possibly compressed) level 0 reproduces the original samples.
struct FieldError {
  double rmse = 0, max_abs = 0, psnr_db = 0;
};

/// A stretch of a level's buffer: a pointer and a count (std::span is C++20, and nvcc compiles this header as
/// C++17 in the CUDA backend).
template <class T>
struct StoredArray {
  T* ptr = nullptr;
  std::size_t count = 0;
  T* data() const { return ptr; }
  std::size_t size() const { return count; }
  bool empty() const { return count == 0; }
  T& operator[](std::size_t i) const { return ptr[i]; }
  T* begin() const { return ptr; }
  T* end() const { return ptr + count; }
  operator StoredArray<const T>() const { return {ptr, count}; }  ///< read-only, as a pass that only reads takes it
};

/// One resolution level as stored: one buffer, `storage`, holds its coefficients, min/max pyramid and cell
/// ranges at `layout`'s offsets (packed_level.h), so a backend copies a level to a device in one copy. The arrays
/// below point into it; a Level is move-only, so they always point into its own buffer.
struct Level {
  int level = 0;
  std::array<int, 3> dims{};        ///< coefficient grid
  std::array<int, 3> ncells{};
  std::array<double, 3> cell_lo{};
  double h = 1.0;
  std::vector<std::array<int, 3>> mip_dims;
  PackedLevelLayout layout;
  BigVector<float> storage;
  StoredArray<float> coef;                ///< float32 coefficients (empty once packed to fewer bits)
  StoredArray<std::uint16_t> coef16;      ///< 16-bit ones (coef_bits 16): q_lo + q·q_step
  StoredArray<std::uint8_t> coef8;        ///< 8-bit ones (coef_bits 8)
  int coef_bits = 32;
  float q_lo = 0, q_step = 0;             ///< the fixed point's offset and step (coef_bits < 32)
  std::vector<StoredArray<float>> mip_min, mip_max;  ///< float bounds (empty in a compact tree)
  /// A compact tree's bounds (coef_bits < 32; LevelView::mip_q16, leaf_q8): (min, max) code pairs per node of mip
  /// m, 16-bit over [b_lo, b_top] (mip_q16[m]; empty for the leaf mip when it has a parent) or 8-bit over the
  /// parent node's range (leaf_q8).
  std::vector<StoredArray<std::uint16_t>> mip_q16;
  StoredArray<std::uint8_t> leaf_q8;
  float b_lo = 0, b_top = 0;
  StoredArray<std::uint8_t> cell_range;  ///< per cell, its range in nibbles of its leaf block's (LevelView); d ≥ 2
  std::vector<StoredArray<float>> mip_err;  ///< per mip node, a bound of |F_level − F_0| (LevelView::mip_err); j ≥ 1
  double max_error = 0;                     ///< the largest of them: max |F_level − F_0| is at most this

  Level() = default;
  Level(Level&&) = default;
  Level& operator=(Level&&) = default;
  Level(const Level&) = delete;
  Level& operator=(const Level&) = delete;

  /// Sizes the level for coefficient grid `dims` with `ncells` cells: its mips, layout and one buffer for them
  /// all, written by the build (only the padding between arrays is zeroed here).
  void allocate(const std::array<int, 3>& dims, const std::array<int, 3>& ncells, bool cell_ranges,
                bool error_bounds = false, int coef_bits = 32, bool compact_bounds = false);
  std::size_t coef_bytes() const { return layout.coef_count * static_cast<std::size_t>(layout.coef_bits) / 8; }
  std::size_t bounds_bytes() const;
  std::size_t stored_bytes() const { return storage.size() * sizeof(float); }  ///< with the alignment padding
};

struct BuildStats {
  double prefilter_ms = 0, dwt_ms = 0, compress_ms = 0, bounds_ms = 0, total_ms = 0;  ///< total = the build
  double error_ms = 0;  ///< measuring `error` (after the build)
  double lod_error_ms = 0;   ///< the coarse levels' error bounds against level 0 (part of the build)
  double pack_ms = 0;        ///< a compact tree's codes: coefficients, bounds and cell ranges (part of the build)
  double quantize_step = 0;  ///< level 0's fixed-point step (coef_bits < 32): its values are within step/2
  std::size_t detail_coefficients = 0, kept_details = 0;
  double compression_ratio = 1.0;   ///< all coefficients / kept coefficients (1 without compression)
  bool compressed = false;
  FieldError error;                 ///< stored level 0 at the sample points against the samples
};

class RenderTree {
 public:
  /// Builds every level from `volume`. Throws std::invalid_argument on bad options.
  static std::shared_ptr<const RenderTree> build(const Volume& volume, const BuildOptions& options);

  int degree() const { return degree_; }
  SplineMode mode() const { return mode_; }
  const WaveletPair& wavelet() const { return wavelet_; }
  int level_count() const { return static_cast<int>(levels_.size()); }
  const Level& level(int j) const { return levels_.at(static_cast<std::size_t>(j)); }
  std::array<int, 3> dims() const { return dims_; }          ///< sample grid
  std::array<double, 3> spacing() const { return spacing_; }
  std::array<float, 2> value_range() const { return value_range_; }
  const BuildStats& stats() const { return stats_; }
  std::size_t resident_bytes() const;  ///< the levels' buffers, alignment padding included
  const std::string& source() const { return source_; }

  /// The pointer view of level j for the per-ray code (valid while the tree lives).
  LevelView view(int j) const;

  /// F_j at a point in level-0 index space (host convenience; the per-ray code has its own).
  double evaluate(int j, double x, double y, double z) const;

 private:
  int degree_ = 3;
  SplineMode mode_ = SplineMode::interpolate;
  WaveletPair wavelet_;
  std::array<int, 3> dims_{};
  std::array<double, 3> spacing_{1, 1, 1};
  std::array<float, 2> value_range_{0, 0};
  std::vector<Level> levels_;
  BuildStats stats_;
  std::string source_;
};

/// The interpolating prefilter (CONVENTIONS §2): B-spline coefficients c with F(i,j,k) = v[i,j,k] under
/// whole-sample mirror extension, computed in place (scipy.ndimage.spline_filter, mode='mirror'). Degree 1 is
/// the identity.
void prefilter_inplace(Array3<float>& values, int degree);
/// The same on a padded grid inside a larger array: element (i, j, k) is base[i + j·stride_y + k·stride_z].
void prefilter_inplace(float* base, std::array<int, 3> dims, std::size_t stride_y, std::size_t stride_z, int degree);

}  // namespace iso
