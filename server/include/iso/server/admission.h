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

/// The estimate: pixels × samples per ray × 2 in double × 2 for the error-bounded auto level. A ray's samples:
/// with `march`, the volume's diagonal over the step; with culling off, the cells it crosses (each one's
/// polynomial is solved); with culling on, one (the min/max pyramid keeps a ray to the few cells near its
/// surface). The auto level with a finite `lod_pixels` may refine a ray through every level: its worst valid
/// request (lod_bias 100, lod_pixels 1e-9) measured 2.0× level 0's time on the 256³ foot. A coarse model, but
/// monotone in every factor a client controls; on the project's 2-core VM the CPU does about 1.2e9 of these
/// units a second (march, double).
struct FrameCost {
  double pixels = 0, samples_per_ray = 0, precision_factor = 1, lod_factor = 1, total = 0;
  std::string field;  ///< the factor that dominates, named in the refusal: "march_step", "culling" or "width"
};
/// What an error-bounded auto-level frame may cost against the same frame at level 0 (FrameCost::lod_factor).
constexpr double kLodCostFactor = 2.0;
FrameCost estimate_frame_cost(const FrameRequest& request, const std::array<int, 3>& dims);

/// "estimated cost 3.2e+10 (640×480 pixels × 5210 samples per ray × 2 for double) is over --max-frame-cost
/// 1e+10; ..." — what a refusal says.
std::string describe_refusal(const FrameRequest& request, const FrameCost& cost, double limit);

}  // namespace iso::server
