// The render scheduler's sessions and its choice of the next slice (scheduler.h): stages, shares, latest wins,
// the still follow-up. The render and encoder threads' work is in scheduler_render.cpp.
#include "iso/server/scheduler.h"

#include <algorithm>

#include "logging.h"

namespace iso::server {

const char* to_string(Stage stage) {
  switch (stage) {
    case Stage::idle: return "idle";
    case Stage::rendering: return "rendering";
    case Stage::encoding: return "encoding";
    case Stage::sending: return "sending";
  }
  return "?";
}

RenderScheduler::RenderScheduler(Backend& backend, Metrics& metrics, SchedulerOptions options)
    : backend_(backend), metrics_(metrics), options_(options), frames_in_flight_(std::max(1, backend.frames_in_flight())) {
  options_.slice_ms = std::max(1, options_.slice_ms);
  pacing_.budget_ms = options_.interactive_budget_ms;
  pacing_.min_ratio = options_.min_interactive_ratio;
  pacing_.initial_ratio = options_.initial_interactive_ratio;
  pacing_.detail = options_.pace_detail;
  for (int i = 0; i < frames_in_flight_; ++i)
    render_threads_.emplace_back([this] { render_loop(); });
  for (int i = 0; i < std::max(1, options_.encoder_threads); ++i)
    encoder_threads_.emplace_back([this] { encode_loop(); });
}

RenderScheduler::~RenderScheduler() { stop(); }

void RenderScheduler::stop() {
  // One stop at a time: a second caller (the destructor after an explicit stop, a signal handler's thread) waits
  // for the first to have joined every thread instead of joining them again.
  std::lock_guard<std::mutex> once(stop_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_ && render_threads_.empty()) return;
    stop_ = true;
    for (auto& [key, s] : sessions_) {
      s.pending.reset();
      s.cancel->store(true);
    }
  }
  wake_.notify_all();
  for (auto& t : render_threads_)
    if (t.joinable()) t.join();
  render_threads_.clear();
  // Encoders stop after the render threads, so they finish whatever those handed them last.
  {
    std::lock_guard<std::mutex> lock(encode_mutex_);
    encoders_stop_ = true;
  }
  encode_wake_.notify_all();
  for (auto& t : encoder_threads_)
    if (t.joinable()) t.join();
  encoder_threads_.clear();
  // Last: the sessions' callbacks own connections (an HTTP render's respond holds its HttpConnection), which
  // must go before the io_context their sockets belong to.
  std::map<std::uint64_t, Session> sessions;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions.swap(sessions_);
    shares_.clear();
    named_shares_.clear();
  }
  std::lock_guard<std::mutex> encode(encode_mutex_);
  cpu_tasks_.clear();
}

std::uint64_t RenderScheduler::open_session(Deliver deliver, SessionOptions options) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::uint64_t key = next_key_++;
  Session s;
  s.deliver = std::move(deliver);
  s.paced = options.paced;
  s.ratio = options_.initial_interactive_ratio;
  s.pacer = Pacer(pacing_);
  auto named = options.share.empty() ? named_shares_.end() : named_shares_.find(options.share);
  if (named != named_shares_.end()) {
    s.share = named->second;
  } else {
    s.share = next_share_++;
    shares_[s.share].name = options.share;
    if (!options.share.empty()) named_shares_.emplace(options.share, s.share);
  }
  ++shares_[s.share].sessions;
  sessions_.emplace(key, std::move(s));
  return key;
}

void RenderScheduler::leave_share(std::uint64_t share) {
  auto it = shares_.find(share);
  if (it == shares_.end() || --it->second.sessions > 0) return;
  if (!it->second.name.empty()) named_shares_.erase(it->second.name);
  shares_.erase(it);
}

void RenderScheduler::drop_flight(Session& s) {
  if (s.flight) {
    log::scheduler()->debug("frame cancelled: id {} between its slices", s.flight->job.request.id);
    give_frame(std::move(s.flight->frame));
    s.flight.reset();
  }
  if (s.stage == Stage::rendering) s.stage = Stage::idle;
}

void RenderScheduler::close_session(std::uint64_t key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(key);
  if (it == sessions_.end()) return;
  Session& s = it->second;
  s.cancel->store(true);
  if (s.on_thread) {
    // The render thread erases it when its slice returns.
    s.closed = true;
    s.pending.reset();
    s.deliver = nullptr;
    return;
  }
  drop_flight(s);
  leave_share(s.share);
  sessions_.erase(it);
}

void RenderScheduler::frame_sent(std::uint64_t key) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(key);
    if (it == sessions_.end() || it->second.stage != Stage::sending) return;
    it->second.stage = Stage::idle;
  }
  wake_.notify_all();
}

Stage RenderScheduler::stage(std::uint64_t key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(key);
  return it == sessions_.end() ? Stage::idle : it->second.stage;
}

void RenderScheduler::submit(std::uint64_t key, RenderJob job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(key);
    if (it == sessions_.end() || it->second.closed || stop_) return;
    Session& s = it->second;
    job.seq = s.next_seq++;
    if (s.pending) {
      metrics_.dropped_request();  // latest wins: the older pending job is never answered
      ++s.counters.dropped;
    }
    // The still follow-up is armed when this interactive frame is delivered (encode_one), not now: counted from
    // submission it would start the moment a slow interactive frame ends, and the next drag would wait for it.
    if (job.request.quality == proto::Quality::interactive) s.last_interactive = job;
    else s.last_interactive.reset();
    s.still_due.reset();
    // A follow-up still is only worth finishing while nothing newer was asked for: stopped on the device, or
    // dropped between its slices.
    if (s.stage == Stage::rendering && s.follow_up_in_flight) {
      if (s.on_thread) s.cancel->store(true);
      else drop_flight(s);
    }
    s.pending = std::move(job);
  }
  wake_.notify_all();
}

void RenderScheduler::cancel(std::uint64_t key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(key);
  if (it == sessions_.end()) return;
  Session& s = it->second;
  s.pending.reset();
  s.last_interactive.reset();
  s.still_due.reset();
  if (s.on_thread) s.cancel->store(true);
  else drop_flight(s);
}

void RenderScheduler::notify() {
  // Through the mutex: a render thread that has just found nothing ready holds it until it waits, so a wakeup
  // (a tree finished building) cannot fall between its check and its wait and be lost.
  { std::lock_guard<std::mutex> lock(mutex_); }
  wake_.notify_all();
}

std::size_t RenderScheduler::queue_depth() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::size_t n = 0;
  for (const auto& [k, s] : sessions_) n += s.pending ? 1 : 0;
  return n;
}

RenderScheduler::SessionCounters RenderScheduler::counters(std::uint64_t key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(key);
  if (it == sessions_.end()) return {};
  SessionCounters c = it->second.counters;
  c.interactive_ratio = it->second.ratio;
  return c;
}

std::optional<RenderJob> RenderScheduler::last_rendered(std::uint64_t key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(key);
  if (it == sessions_.end()) return std::nullopt;
  return it->second.last_rendered;
}

void RenderScheduler::post_cpu_task(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(encode_mutex_);
    cpu_tasks_.push_back(std::move(task));
  }
  encode_wake_.notify_one();
}

bool RenderScheduler::post_pick(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(encode_mutex_);
    if (pending_picks_ >= kMaxPendingPicks) return false;
    ++pending_picks_;
    cpu_tasks_.push_back([this, task = std::move(task)] {
      {
        std::lock_guard<std::mutex> picks(encode_mutex_);
        --pending_picks_;
      }
      task();
    });
  }
  encode_wake_.notify_one();
  return true;
}

// ---- The choice of the next slice ----

bool RenderScheduler::eligible(const Session& s) const {
  if (s.closed || s.on_thread) return false;
  if (s.stage == Stage::rendering) return s.flight.has_value();
  if (s.stage != Stage::idle || !s.pending) return false;
  // A job without a tree is started at once so that start_flight reports it as an error. One naming a second
  // dataset waits for that tree as well (the registry's on_ready notifies for each).
  auto ready = [](const TreeFuture& t) { return t.wait_for(std::chrono::seconds(0)) == std::future_status::ready; };
  if (!s.pending->tree.valid()) return true;
  return ready(s.pending->tree) && (!s.pending->second_tree.valid() || ready(s.pending->second_tree));
}

RenderScheduler::Class RenderScheduler::class_of(const Session& s) {
  const RenderJob& job = s.flight ? s.flight->job : *s.pending;
  return job.request.quality == proto::Quality::interactive ? Class::interactive : Class::still;
}

std::uint64_t RenderScheduler::next_in_class(Class c, const Candidates& by_share) {
  std::uint64_t& last_share = rr_share_[static_cast<int>(c)];
  auto share = by_share.upper_bound(last_share);
  if (share == by_share.end()) share = by_share.begin();
  last_share = share->first;
  // Within the share, the session after the one it rendered last.
  const std::vector<std::uint64_t>& keys = share->second;
  Share& sh = shares_[share->first];
  auto next = std::upper_bound(keys.begin(), keys.end(), sh.last_session);
  const std::uint64_t key = next == keys.end() ? keys.front() : *next;
  sh.last_session = key;
  return key;
}

std::optional<std::uint64_t> RenderScheduler::next_session(Clock::time_point now, Clock::time_point& wake_at) {
  wake_at = Clock::time_point::max();
  // Still follow-ups that are due become pending jobs (only when nothing newer is waiting).
  for (auto& [key, s] : sessions_) {
    if (!s.still_due || s.closed) continue;
    if (*s.still_due <= now && !s.pending && s.stage == Stage::idle && s.last_interactive) {
      RenderJob still = *s.last_interactive;
      still.request.quality = proto::Quality::still;
      still.follow_up = true;
      still.submitted = now;
      still.seq = s.next_seq++;
      s.pending = std::move(still);
      s.last_interactive.reset();
      s.still_due.reset();
    } else if (*s.still_due > now) {
      wake_at = std::min(wake_at, *s.still_due);
    }
  }
  // The eligible sessions by class and share (each share's in key order), in one pass over the sessions.
  Candidates candidates[2];
  for (const auto& [key, s] : sessions_)
    if (eligible(s)) candidates[static_cast<int>(class_of(s))][s.share].push_back(key);
  const Candidates& interactive = candidates[static_cast<int>(Class::interactive)];
  const Candidates& still = candidates[static_cast<int>(Class::still)];
  // Interactive first; a waiting still gets a slice once interactive ones have had 4 slices' time meanwhile.
  if (still.empty()) interactive_ms_while_still_waits_ = 0;
  const bool still_turn = !still.empty() && interactive_ms_while_still_waits_ >= 4.0 * options_.slice_ms;
  if (!interactive.empty() && !still_turn) return next_in_class(Class::interactive, interactive);
  if (!still.empty()) {
    interactive_ms_while_still_waits_ = 0;
    return next_in_class(Class::still, still);
  }
  return std::nullopt;
}

}  // namespace iso::server
