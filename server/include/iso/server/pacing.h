#pragma once
/// \file pacing.h
/// Interactive pacing (issue 22): how an interactive frame holds the frame-time budget. Two knobs trade error
/// for cost: the resolution ratio (a frame rendered at ratio r is r·W × r·H; one of its pixels is 1/r of the
/// requested pixels) and the detail, the request's own or a coarser error-bounded auto level. The Pacer keeps,
/// per detail option, a running estimate of its cost per rendered pixel and of the error it reported; from the
/// cost follows the ratio that holds the budget, from the ratio and the error the option's error in requested
/// pixels, and the option whose ratio holds the budget with the smallest such error is rendered.
///
/// Costs change with the view far more than between options, and only the option rendered now is measured now.
/// So an option's cost is kept as relative_cost × scale: the scale follows the frames rendered (smoothed), an
/// option's relative cost is its cost over the scale of the frame before when it was last rendered (smoothed over
/// its measurements). An option measured a while ago
/// at a cheaper view is thus compared at the present view, not at that one. Encoding costs the same per pixel at
/// any detail and is added to every option's cost.
///
/// Only interactive frames are paced (the still follow-up renders the client's request as it is). A detail
/// option is never finer than the request's: a request at level 0 or at auto with a small lod_pixels may be
/// rendered coarser while the user drags (as it is rendered at a lower resolution), a fixed coarser level or
/// "fastest" never changes, only its resolution does.
///
/// The error model, in pixels of the requested size: resolution alone misplaces an edge by up to half a
/// rendered pixel, 0.5/r; a bounded option adds its reported p99 error e (rendered pixels, so e/r requested
/// ones); the two are independent and add in quadrature: hypot(0.5, e)/r. "fastest" reports no bound: its error
/// counts as infinite, so it is rendered only when no bounded option holds the budget even at the smallest ratio
/// (then the cheapest option is rendered).
///
/// Options never rendered get an exploration frame: at most one in `explore_every` interactive frames, at the
/// ratio the current choice would render at (once an option has an estimate, at its own ratio for the budget; the
/// choice's ratio and its damping go on from the frame before), and only where it could win (the budget binds: the
/// choice renders below ratio 1; "fastest" only while no bounded option holds the budget; the request's own
/// detail whenever it is not the choice). An explored option that did not win is tried again after twice as many
/// frames, up to `explore_max_interval`, so a losing option costs ever fewer frames.
/// There is no prior for an option's cost: whether a coarse level is cheaper per ray depends on the device and
/// the scene (on a 2-core CPU the 0.5 px auto level measured half the speed of level 0), so only measurement
/// decides. Everything here is deterministic: no clock, no randomness.

#include <array>
#include <cstdint>

#include "iso/frame.h"

namespace iso::server {

/// What an interactive frame is rendered at besides its resolution.
enum class Detail {
  requested,  ///< the request's own level and lod_pixels
  auto_2px,   ///< level auto, lod_pixels PacingOptions::coarse_lod_pixels (2)
  fastest,    ///< level auto, lod_pixels "fastest" (no error bound)
};
inline constexpr int kDetailCount = 3;
/// "requested", "auto_2px", "fastest": the frame header's `detail` and the metrics' label.
const char* to_string(Detail detail);

struct PacingOptions {
  double budget_ms = 40;     ///< the frame-time budget (render + encode)
  double min_ratio = 0.25;
  double initial_ratio = 0.5;  ///< the first interactive frame's ratio
  /// Damping: the ratio changes by at most these factors from one frame to the next.
  double step_down = 0.7, step_up = 1.25;
  bool detail = true;         ///< false: resolution only (every frame at the request's detail)
  double coarse_lod_pixels = 2.0;
  int explore_every = 8;      ///< at most one exploration frame in this many interactive frames
  int explore_max_interval = 64;
  /// Hysteresis: another option replaces the current one only when its error is smaller by this fraction.
  double switch_margin = 0.1;
  double smoothing = 0.5;     ///< weight of the newest frame in an option's running estimates
};

using DetailSet = std::array<bool, kDetailCount>;
/// The options a request allows: always its own; auto_2px for level 0 or auto with lod_pixels below
/// coarse_lod_pixels; fastest for level 0 or auto with a finite lod_pixels; none but its own with detail off.
DetailSet allowed_details(const FrameRequest& request, const PacingOptions& options);
/// The request as rendered at `detail` (requested: unchanged).
void apply_detail(Detail detail, FrameRequest& request, const PacingOptions& options);

/// What the next interactive frame renders at.
struct PacePlan {
  Detail detail = Detail::requested;
  double ratio = 0.5;
  bool explore = false;  ///< an exploration frame (the choice itself is another option)
};

/// One rendered interactive frame, as the pacer learns from it.
struct PaceSample {
  Detail detail = Detail::requested;
  double pixels = 0;       ///< rendered pixels (width × height as rendered)
  double render_ms = 0;
  bool bounded = true;     ///< its lod report bounds its error
  double error_px = 0;     ///< its reported p99 error against level 0, in rendered pixels (bounded only)
};

class Pacer {
 public:
  explicit Pacer(PacingOptions options = {});

  /// The next interactive frame of a request allowing `allowed`, of `request_pixels` (W × H asked for).
  PacePlan plan(const DetailSet& allowed, double request_pixels) const;
  /// An interactive frame was rendered at `ratio` (rendered width / requested width) as `plan` said.
  void rendered(const PaceSample& sample, double ratio, bool explore, const DetailSet& allowed, double request_pixels);
  /// A frame of `pixels` was JPEG-encoded in `encode_ms` (every frame: encoding costs the same at any detail).
  void encoded(double pixels, double encode_ms);
  /// Forgets every estimate (the request's dataset or detail changed); the ratio stays.
  void forget();

  /// An option as the choice sees it.
  struct Option {
    bool allowed = false, measured = false;
    double ms_per_pixel = 0;   ///< render + encode, per rendered pixel
    double target_ratio = 0;   ///< the ratio at which it costs the budget (not clamped)
    bool holds = false;        ///< target_ratio ≥ min_ratio
    double ratio = 0;          ///< target_ratio within [min_ratio, 1]
    double error_px = 0;       ///< at `ratio`, in requested pixels (+inf when unbounded)
  };
  std::array<Option, kDetailCount> evaluate(const DetailSet& allowed, double request_pixels) const;
  /// The option the next frame renders at, exploration aside.
  Detail choice() const { return choice_; }
  /// The ratio of the last interactive frame but exploration frames (the initial ratio before the first).
  double last_ratio() const { return last_ratio_; }
  std::uint64_t frames() const { return frames_; }

  struct Estimate {
    bool measured = false;
    /// Its render cost per pixel over scale() (the first option measured: 1), as last measured.
    double relative_cost = 1;
    bool bounded = true;
    double error_px = 0;             ///< rendered pixels
    std::uint64_t frame = 0;         ///< the interactive frame (1, 2, ...) it was last rendered in
    int explore_interval = 0;        ///< frames after `frame` before it is explored again
  };
  const Estimate& estimate(Detail d) const { return estimates_[static_cast<int>(d)]; }
  /// Render ms per pixel of an option of relative cost 1 at the present view.
  double scale() const { return scale_; }

 private:
  Detail choose(const std::array<Option, kDetailCount>& options) const;
  double damped(double target) const;

  PacingOptions o_;
  std::array<Estimate, kDetailCount> estimates_;
  double scale_ = 0, last_scale_ = 0;  ///< smoothed, and the last frame's (rendered at its choice)
  bool scale_measured_ = false;
  double encode_ms_per_pixel_ = 0;
  bool encode_measured_ = false;
  Detail choice_ = Detail::requested;
  double last_ratio_;
  std::uint64_t frames_ = 0, last_explore_ = 0;
};

}  // namespace iso::server
