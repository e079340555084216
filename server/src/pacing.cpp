// Interactive pacing (pacing.h): per detail option, running estimates of cost and error, and the choice of the
// option and ratio that hold the frame-time budget with the smallest error.
#include "iso/server/pacing.h"

#include <algorithm>
#include <cmath>

namespace iso::server {
namespace {
constexpr int index(Detail d) { return static_cast<int>(d); }
constexpr Detail kDetails[kDetailCount] = {Detail::requested, Detail::auto_2px, Detail::fastest};
}  // namespace

const char* to_string(Detail detail) {
  switch (detail) {
    case Detail::requested: return "requested";
    case Detail::auto_2px: return "auto_2px";
    case Detail::fastest: return "fastest";
  }
  return "?";
}

DetailSet allowed_details(const FrameRequest& request, const PacingOptions& options) {
  DetailSet allowed{};
  allowed[index(Detail::requested)] = true;
  if (!options.detail) return allowed;
  // A fixed coarser level is the client's explicit choice; "fastest" has nothing coarser.
  const bool exact = request.level == 0;
  const bool bounded_auto = request.level == kAutoLevel && std::isfinite(request.lod_pixels);
  allowed[index(Detail::auto_2px)] = exact || (bounded_auto && request.lod_pixels < options.coarse_lod_pixels);
  allowed[index(Detail::fastest)] = exact || bounded_auto;
  return allowed;
}

void apply_detail(Detail detail, FrameRequest& request, const PacingOptions& options) {
  switch (detail) {
    case Detail::requested: return;
    case Detail::auto_2px:
      request.level = kAutoLevel;
      request.lod_pixels = options.coarse_lod_pixels;
      return;
    case Detail::fastest:
      request.level = kAutoLevel;
      request.lod_pixels = HUGE_VAL;
      return;
  }
}

Pacer::Pacer(PacingOptions options) : o_(options), last_ratio_(std::clamp(options.initial_ratio, options.min_ratio, 1.0)) {
  o_.explore_every = std::max(1, o_.explore_every);
  o_.explore_max_interval = std::max(o_.explore_every, o_.explore_max_interval);
  forget();
}

void Pacer::forget() {
  for (Estimate& e : estimates_) e = Estimate{};
  scale_ = last_scale_ = 0;
  scale_measured_ = false;
  // "fastest" bounds nothing: known before it is ever rendered.
  estimates_[index(Detail::fastest)].bounded = false;
  for (Estimate& e : estimates_) e.explore_interval = o_.explore_every;
  // The next exploration is explore_every frames from now (frames_ keeps counting).
  last_explore_ = frames_;
  for (Estimate& e : estimates_) e.frame = frames_;
  choice_ = Detail::requested;
}

std::array<Pacer::Option, kDetailCount> Pacer::evaluate(const DetailSet& allowed, double request_pixels) const {
  std::array<Option, kDetailCount> out{};
  for (Detail d : kDetails) {
    Option& op = out[index(d)];
    const Estimate& e = estimates_[index(d)];
    op.allowed = allowed[index(d)];
    op.measured = op.allowed && e.measured;
    if (!op.measured) continue;
    op.ms_per_pixel = e.relative_cost * scale_ + (encode_measured_ ? encode_ms_per_pixel_ : 0.0);
    // Cost grows with the rendered pixels, ratio² × request_pixels: the ratio that costs the budget.
    op.target_ratio = op.ms_per_pixel > 0 && request_pixels > 0
                          ? std::sqrt(o_.budget_ms / (op.ms_per_pixel * request_pixels))
                          : HUGE_VAL;
    op.holds = op.target_ratio >= o_.min_ratio;
    op.ratio = std::clamp(op.target_ratio, o_.min_ratio, 1.0);
    // Half a rendered pixel of resolution and the level's own error, both in requested pixels (a rendered pixel
    // is 1/ratio of them), added in quadrature.
    op.error_px = e.bounded ? std::hypot(0.5, e.error_px) / op.ratio : HUGE_VAL;
  }
  return out;
}

Detail Pacer::choose(const std::array<Option, kDetailCount>& ops) const {
  const Option* cur = ops[index(choice_)].measured ? &ops[index(choice_)] : nullptr;
  bool any_holds = false, any = false;
  for (const Option& op : ops) {
    any = any || op.measured;
    any_holds = any_holds || (op.measured && op.holds);
  }
  if (!any) return Detail::requested;
  Detail best = Detail::requested;
  const Option* b = nullptr;
  if (any_holds) {
    // Of the options that hold the budget, the smallest error (unbounded ones: the cheapest of them).
    for (Detail d : kDetails) {
      const Option& op = ops[index(d)];
      if (!op.measured || !op.holds) continue;
      if (!b || op.error_px < b->error_px || (op.error_px == b->error_px && op.ms_per_pixel < b->ms_per_pixel)) {
        b = &op;
        best = d;
      }
    }
    if (cur && cur->holds && best != choice_ && !(b->error_px < (1 - o_.switch_margin) * cur->error_px))
      return choice_;
    return best;
  }
  // None holds the budget even at the smallest ratio: the cheapest comes nearest.
  for (Detail d : kDetails) {
    const Option& op = ops[index(d)];
    if (!op.measured) continue;
    if (!b || op.ms_per_pixel < b->ms_per_pixel) {
      b = &op;
      best = d;
    }
  }
  if (cur && best != choice_ && !(b->ms_per_pixel < (1 - o_.switch_margin) * cur->ms_per_pixel)) return choice_;
  return best;
}

double Pacer::damped(double target) const {
  const double r = std::clamp(target, o_.step_down * last_ratio_, o_.step_up * last_ratio_);
  return std::clamp(r, o_.min_ratio, 1.0);
}

PacePlan Pacer::plan(const DetailSet& allowed, double request_pixels) const {
  const auto ops = evaluate(allowed, request_pixels);
  PacePlan p;
  p.detail = choose(ops);
  const Option& chosen = ops[index(p.detail)];
  p.ratio = chosen.measured ? damped(chosen.target_ratio) : std::clamp(last_ratio_, o_.min_ratio, 1.0);
  if (frames_ < last_explore_ + static_cast<std::uint64_t>(o_.explore_every)) return p;
  // Could another option win? Only where the budget binds (the choice renders below ratio 1, or is not measured);
  // an unbounded one only while no bounded option holds the budget; the request's own detail always.
  const bool budget_binds = !chosen.measured || chosen.target_ratio < 1.0;
  bool bounded_holds = false;
  for (Detail d : kDetails) {
    const Option& op = ops[index(d)];
    bounded_holds = bounded_holds || (op.measured && op.holds && std::isfinite(op.error_px));
  }
  const Estimate* oldest = nullptr;
  Detail explore = p.detail;
  for (Detail d : kDetails) {
    const Estimate& e = estimates_[index(d)];
    if (!allowed[index(d)] || d == p.detail) continue;
    const bool could_win = d == Detail::requested || (e.bounded ? budget_binds : !bounded_holds);
    const bool due = frames_ >= e.frame + static_cast<std::uint64_t>(e.explore_interval);
    if (!could_win || !due) continue;
    if (!oldest || e.frame < oldest->frame) {
      oldest = &e;
      explore = d;
    }
  }
  if (!oldest) return p;
  p.explore = true;
  p.detail = explore;
  // At the choice's ratio, or, once it has an estimate, at its own ratio for the budget (undamped: one frame
  // aside, which the choice's ratio does not follow).
  if (ops[index(explore)].measured) p.ratio = ops[index(explore)].ratio;
  return p;
}

void Pacer::rendered(const PaceSample& s, double ratio, bool explore, const DetailSet& allowed, double request_pixels) {
  ++frames_;
  Estimate& e = estimates_[index(s.detail)];
  // An option rendered frame after frame has fresh estimates, smoothed; a stale one (explored, or back after a
  // while) is measured again.
  const bool fresh = e.measured && frames_ - e.frame <= 2;
  const double w = fresh ? o_.smoothing : 1.0;
  const double k = std::max(0.0, s.render_ms) / std::max(1.0, s.pixels);
  // Cost = relative_cost × scale_: the scale follows the view (the option rendered every frame keeps it up to
  // date), an option's relative cost is what it cost against that scale when it was last measured, so an
  // option not rendered for a while is still compared with the others at the present view.
  // A relative cost is measured against the frame just before (the nearest view; the smoothed scale lags
  // behind a change of view).
  if (!scale_measured_) {
    scale_ = last_scale_ = k;
    scale_measured_ = true;
    e.relative_cost = 1;
  } else if (!e.measured) {
    e.relative_cost = last_scale_ > 0 ? k / last_scale_ : 1;
  } else if (!fresh || explore) {
    const double rel = last_scale_ > 0 ? k / last_scale_ : e.relative_cost;
    e.relative_cost = o_.smoothing * rel + (1 - o_.smoothing) * e.relative_cost;
  } else if (e.relative_cost > 0) {
    last_scale_ = k / e.relative_cost;
    scale_ = o_.smoothing * last_scale_ + (1 - o_.smoothing) * scale_;
  }
  const double err = s.bounded ? std::max(0.0, s.error_px) : 0.0;
  e.error_px = fresh && e.bounded && s.bounded ? w * err + (1 - w) * e.error_px : err;
  e.bounded = s.bounded;
  e.measured = true;
  e.frame = frames_;
  if (explore) last_explore_ = frames_;
  else last_ratio_ = std::clamp(ratio, o_.min_ratio, 1.0);
  choice_ = choose(evaluate(allowed, request_pixels));
  if (!explore || choice_ == s.detail) e.explore_interval = o_.explore_every;
  else e.explore_interval = std::min(2 * e.explore_interval, o_.explore_max_interval);
}

void Pacer::encoded(double pixels, double encode_ms) {
  const double k = std::max(0.0, encode_ms) / std::max(1.0, pixels);
  encode_ms_per_pixel_ = encode_measured_ ? o_.smoothing * k + (1 - o_.smoothing) * encode_ms_per_pixel_ : k;
  encode_measured_ = true;
}

}  // namespace iso::server
