#pragma once
/// \file render_setup.h
/// Turning command-line text into a FrameRequest: isosurface specs, the camera and the default framing.

#include <optional>
#include <string>
#include <vector>

#include "iso/cpu_renderer.h"
#include "iso/render_tree.h"

namespace iso::cli {

/// "V[:r,g,b[:opacity]]" → IsoSurface; throws CLI::ValidationError on malformed text.
IsoSurface parse_iso(const std::string& text);

/// A camera that frames the whole domain box: looking at its centre from a three-quarter view, z up, at a
/// distance where the bounding sphere fits the vertical field of view.
/// The whole volume framed: a three-quarter view from +y, z up; for a patient scan (`orientation` given) the
/// anterior view with superior up, so the face is seen.
Camera default_camera(const RenderTree& tree, int width, int height, double fovy_deg,
                      const std::optional<PatientOrientation>& orientation = std::nullopt);

/// "WxH" → {W, H}; throws CLI::ValidationError.
std::array<int, 2> parse_size(const std::string& text);

/// Median, min and max of a list of times.
struct TimeSummary {
  double median = 0, min = 0, max = 0;
};
TimeSummary summarize(std::vector<double> ms);

}  // namespace iso::cli
