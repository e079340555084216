#pragma once
/// \file admission.h
/// What a frame may cost before any work is done on it. One valid request can otherwise hold the device for
/// minutes (a fine march step in double with culling off), and every other session waits behind it; so each
/// frame's cost is estimated from what it asks for and the tree it names, and refused over the limit
/// (`--max-frame-cost`), and each frame gets a deadline (`--max-frame-ms`) after which it is stopped.

#include <array>
#include <string>

#include "iso/frame.h"

namespace iso::server {

/// The estimate: pixels × samples per ray × 2 in double × the auto level's refinements. A ray's samples: with
/// `march`, the volume's diagonal over the step; with culling off, the cells it crosses (each one's polynomial
/// is solved); with culling on, one (the min/max pyramid keeps a ray to the few cells near its surface). The
/// error-bounded auto level (a finite `lod_pixels`) starts a tile at its footprint's level, or up to s levels
/// above it with `lod_bias`, and refines each ray through them, each coarse traversal with bounds widened by the
/// level's error: × (1 + 3·s), s = log2(lod_bias) rounded up, within [0, the tree's coarse levels]. The default
/// bias 1 adds nothing: the footprint's level is level 0's cost or less (measured 1.0× on the foot and below).
/// Measured on a 128³ Marschner-Lobb field (5 levels), lod_pixels 1e-9, against level 0: lod_bias 1 1.0×, 4
/// 1.5×, 100 4.7× at 512×384; at 4096×4096 lod_bias 100 was stopped by the 10 s deadline with 48% of its tiles
/// done, about 10.5× level 0's 2.0 s (estimated 1, 7 and 13; bench/lod_expensive.py). A coarse model, but monotone in every factor
/// a client controls; on the project's 2-core VM the CPU does about 1.2e9 of these units a second (march,
/// double).
struct FrameCost {
  double pixels = 0, samples_per_ray = 0, precision_factor = 1, lod_factor = 1, total = 0;
  std::string field;  ///< the factor that dominates, named in the refusal: "march_step", "culling" or "width"
};
/// `levels`: the tree's level count (the auto level's refinements are bounded by it).
FrameCost estimate_frame_cost(const FrameRequest& request, const std::array<int, 3>& dims, int levels = 1);

std::string describe_refusal(const FrameRequest& request, const FrameCost& cost, double limit);

}  // namespace iso::server
