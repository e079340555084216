// The render scheduler: a render thread per frame in flight on the device (round robin over sessions, latest
// wins; a session is on at most one of them), encoder threads
// with a TurboJPEG handle each, a pool of frame buffers reused across frames and sessions.
#include "iso/server/scheduler.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "iso/render_tree.h"
#include "iso/server/admission.h"
#include "iso/server/jpeg_encoder.h"
#include "logging.h"

namespace iso::server {
namespace {
double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}
}  // namespace

RenderScheduler::RenderScheduler(Backend& backend, Metrics& metrics, SchedulerOptions options)
    : backend_(backend), metrics_(metrics), options_(options), frames_in_flight_(std::max(1, backend.frames_in_flight())) {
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
}

std::uint64_t RenderScheduler::open_session(Deliver deliver, bool paced) {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::uint64_t key = next_key_++;
  Session s;
  s.deliver = std::move(deliver);
  s.paced = paced;
  s.ratio = options_.initial_interactive_ratio;
  sessions_.emplace(key, std::move(s));
  return key;
}

void RenderScheduler::close_session(std::uint64_t key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(key);
  if (it == sessions_.end()) return;
  it->second.cancel->store(true);
  if (it->second.rendering) {
    // The render thread erases it when the frame on the device returns.
    it->second.closed = true;
    it->second.pending.reset();
    it->second.deliver = nullptr;
  } else {
    sessions_.erase(it);
  }
}

void RenderScheduler::frame_sent(std::uint64_t key) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(key);
    if (it == sessions_.end()) return;
    if (it->second.unsent > 0) --it->second.unsent;
  }
  wake_.notify_all();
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
    // A follow-up still on the device is only worth finishing while nothing newer was asked for.
    if (s.rendering && s.rendering_follow_up) s.cancel->store(true);
    s.pending = std::move(job);
  }
  wake_.notify_all();
}

void RenderScheduler::cancel(std::uint64_t key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = sessions_.find(key);
  if (it == sessions_.end()) return;
  it->second.pending.reset();
  it->second.last_interactive.reset();
  it->second.still_due.reset();
  it->second.cancel->store(true);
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

std::optional<std::uint64_t> RenderScheduler::next_session(Clock::time_point now, Clock::time_point& wake_at) {
  wake_at = Clock::time_point::max();
  // Still follow-ups that are due become pending jobs (only when nothing newer is waiting).
  for (auto& [key, s] : sessions_) {
    if (!s.still_due || s.closed) continue;
    if (*s.still_due <= now && !s.pending && !s.rendering && s.last_interactive) {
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
  // Round robin: the first eligible session after the one rendered last.
  auto eligible = [](const Session& s) {
    if (!s.pending || s.rendering || s.encoding || s.closed || s.unsent > 0) return false;
    // A job without a tree is rendered at once so that render_one reports it as an error.
    return !s.pending->tree.valid() || s.pending->tree.wait_for(std::chrono::seconds(0)) == std::future_status::ready;
  };
  for (auto it = sessions_.upper_bound(rr_last_); it != sessions_.end(); ++it)
    if (eligible(it->second)) return it->first;
  for (auto it = sessions_.begin(); it != sessions_.end() && it->first <= rr_last_; ++it)
    if (eligible(it->second)) return it->first;
  return std::nullopt;
}

void RenderScheduler::render_loop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    Clock::time_point wake_at;
    auto key = next_session(Clock::now(), wake_at);
    if (!key) {
      if (wake_at == Clock::time_point::max()) wake_.wait(lock);
      else wake_.wait_until(lock, wake_at);
      continue;
    }
    Session& s = sessions_.at(*key);
    RenderJob job = std::move(*s.pending);
    s.pending.reset();
    s.rendering = true;
    s.rendering_follow_up = job.follow_up;
    s.cancel->store(false);
    rr_last_ = *key;
    auto cancel = s.cancel;
    const double ratio = s.ratio;
    lock.unlock();
    render_one(*key, std::move(job), cancel, ratio);
    lock.lock();
    auto it = sessions_.find(*key);
    if (it != sessions_.end()) {
      it->second.rendering = false;
      it->second.rendering_follow_up = false;
      if (it->second.closed) sessions_.erase(it);
    }
  }
}

void RenderScheduler::render_one(std::uint64_t key, RenderJob job, std::shared_ptr<std::atomic<bool>> cancel,
                                 double ratio) {
  const auto started = Clock::now();
  RenderOutcome fail;
  fail.id = job.request.id;
  TreePtr tree;
  try {
    if (!job.tree.valid()) throw std::runtime_error("no render tree was requested");
    tree = job.tree.get();
  } catch (const std::exception& e) {
    fail.code = proto::ErrorCode::internal;
    fail.field = "dataset";
    fail.message = std::string("dataset '") + job.request.dataset + "' could not be built: " + e.what();
    finish(key, std::move(fail));
    return;
  }
  // The request as rendered: interactive frames at the session's ratio, at least 16 pixels a side.
  FrameRequest req = job.request.frame;
  const bool interactive = job.request.quality == proto::Quality::interactive;
  if (interactive && ratio < 1.0) {
    req.camera.width = std::max(16, static_cast<int>(std::lround(req.camera.width * ratio)));
    req.camera.height = std::max(16, static_cast<int>(std::lround(req.camera.height * ratio)));
    req.camera.width = std::min(req.camera.width, job.request.frame.camera.width);
    req.camera.height = std::min(req.camera.height, job.request.frame.camera.height);
  }
  req.want_depth = job.request.output == proto::Output::depth;
  req.want_normals = false;
  // Admission (admission.h): a frame that would hold the device for too long is refused before any work.
  if (options_.max_frame_cost > 0) {
    const FrameCost cost = estimate_frame_cost(req, tree->dims());
    if (cost.total > options_.max_frame_cost) {
      fail.code = proto::ErrorCode::too_large;
      fail.field = cost.field;
      fail.message = describe_refusal(req, cost, options_.max_frame_cost);
      log::scheduler()->info("frame refused: session {} id {}: {}", key, job.request.id, fail.message);
      finish(key, std::move(fail));
      return;
    }
  }
  std::unique_ptr<Frame> frame = take_frame();
  FrameStats stats;
  try {
    RenderControl control;
    control.cancel = cancel.get();
    if (options_.max_frame_ms > 0) control.deadline = started + std::chrono::milliseconds(options_.max_frame_ms);
    stats = backend_.render(tree, req, *frame, control);
  } catch (const std::invalid_argument& e) {
    give_frame(std::move(frame));
    fail.code = proto::ErrorCode::bad_request;
    const std::string what = e.what();
    fail.field = what.rfind("level", 0) == 0 ? "level" : "";
    fail.message = what;
    finish(key, std::move(fail));
    return;
  } catch (const std::exception& e) {
    give_frame(std::move(frame));
    fail.code = proto::ErrorCode::internal;
    fail.message = std::string("render failed: ") + e.what();
    log::scheduler()->error("render failed: session {} id {}: {}", key, job.request.id, e.what());
    finish(key, std::move(fail));
    return;
  }
  if (stats.cancelled) {
    give_frame(std::move(frame));
    if (!cancel->load()) {  // not cancelled by anyone: its deadline stopped it
      fail.code = proto::ErrorCode::too_large;
      fail.message = "the frame was stopped after " + std::to_string(options_.max_frame_ms) +
                     " ms (--max-frame-ms), with " + std::to_string(stats.tiles_done) + " of " +
                     std::to_string(stats.tiles_total) + " tiles done: ask for fewer pixels or a cheaper finder";
      log::scheduler()->info("frame stopped at its deadline: session {} id {}", key, job.request.id);
      finish(key, std::move(fail));
      return;
    }
    log::scheduler()->debug("frame cancelled: session {} id {}", key, job.request.id);
    return;
  }
  const double queue_ms = ms_between(job.submitted, started);
  const double frame_ratio = double(req.camera.width) / job.request.frame.camera.width;
  {
    // Adapt the interactive ratio: render cost grows with the pixel count, ratio², so scale by the square root
    // of budget / cost, damped, within [min, 1].
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(key);
    if (it != sessions_.end()) {
      Session& s = it->second;
      s.encoding = true;  // until encode_done
      s.last_rendered = job;
      SessionCounters& c = s.counters;
      c.mean_render_ms = (c.mean_render_ms * double(c.frames) + stats.render_ms) / double(c.frames + 1);
      c.last_render_ms = stats.render_ms;
      ++c.frames;
      if (interactive) {
        const double cost = std::max(1.0, stats.render_ms + s.last_encode_ms);
        const double factor = std::clamp(std::sqrt(options_.interactive_budget_ms / cost), 0.7, 1.25);
        s.ratio = std::clamp(frame_ratio * factor, options_.min_interactive_ratio, 1.0);
      }
    }
  }
  EncodeTask task{key, std::move(job), std::move(frame), stats, queue_ms, frame_ratio};
  {
    std::lock_guard<std::mutex> lock(encode_mutex_);
    encode_queue_.push_back(std::move(task));
  }
  encode_wake_.notify_one();
}

void RenderScheduler::encode_loop() {
  JpegEncoder encoder;
  for (;;) {
    std::optional<EncodeTask> task;
    std::function<void()> cpu;
    {
      std::unique_lock<std::mutex> lock(encode_mutex_);
      encode_wake_.wait(lock, [&] { return encoders_stop_ || !encode_queue_.empty() || !cpu_tasks_.empty(); });
      if (!encode_queue_.empty()) {
        task.emplace(std::move(encode_queue_.front()));
        encode_queue_.pop_front();
      } else if (!cpu_tasks_.empty()) {
        cpu = std::move(cpu_tasks_.front());
        cpu_tasks_.pop_front();
      } else {
        return;  // stopping and nothing left
      }
    }
    try {
      if (task) encode_one(*task, encoder);
      else cpu();
    } catch (const std::exception& e) {
      log::scheduler()->error("encoder task failed: {}", e.what());
      if (task) {
        RenderOutcome fail;
        fail.id = task->job.request.id;
        fail.message = std::string("encoding failed: ") + e.what();
        finish(task->session, std::move(fail));
      }
    }
    if (task) encode_done(task->session);
    if (task && task->frame) give_frame(std::move(task->frame));
  }
}

void RenderScheduler::encode_done(std::uint64_t key) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(key);
    if (it == sessions_.end()) return;
    it->second.encoding = false;
  }
  wake_.notify_all();
}

void RenderScheduler::encode_one(EncodeTask& t, JpegEncoder& encoder) {
  const proto::RenderRequest& rq = t.job.request;
  const Frame& f = *t.frame;
  RenderOutcome out;
  out.id = rq.id;
  out.ok = true;
  proto::FrameHeader& h = out.header;
  h.id = rq.id;
  h.dataset = rq.dataset;
  h.width = f.width;
  h.height = f.height;
  h.request_width = rq.frame.camera.width;
  h.request_height = rq.frame.camera.height;
  h.ratio = t.ratio;
  h.quality = rq.quality;
  h.degree = rq.degree;
  h.level_min = t.stats.level_min;
  h.level_max = t.stats.level_max;
  h.render_ms = t.stats.render_ms;
  h.queue_ms = t.queue_ms;
  h.hit_pixels = t.stats.hit_pixels;
  const auto e0 = Clock::now();
  if (rq.output == proto::Output::depth) {
    out.depth.assign(f.depth.begin(), f.depth.end());
  } else {
    const int quality = rq.quality == proto::Quality::interactive ? options_.interactive_jpeg_quality : rq.jpeg_quality;
    auto jpeg = encoder.encode(f.rgb.data(), f.width, f.height, quality);
    out.jpeg.assign(jpeg.begin(), jpeg.end());
    h.jpeg_quality = quality;
  }
  h.encode_ms = ms_between(e0, Clock::now());
  h.bytes = out.jpeg.size();
  metrics_.frame(proto::to_string(rq.quality), h.render_ms / 1e3, h.encode_ms / 1e3, h.queue_ms / 1e3);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(t.session);
    if (it != sessions_.end()) it->second.last_encode_ms = h.encode_ms;
  }
  log::scheduler()->debug("frame: session {} id {} {}x{} {} render {:.1f} ms encode {:.1f} ms queue {:.1f} ms {} B",
                          t.session, rq.id, h.width, h.height, proto::to_string(rq.quality), h.render_ms, h.encode_ms,
                          h.queue_ms, h.bytes);
  out.header = h;
  // Delivered in submission order: a frame older than one already delivered is dropped (never shown stale).
  Deliver deliver;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(t.session);
    if (it == sessions_.end() || it->second.closed || !it->second.deliver) return;
    if (t.job.seq <= it->second.delivered_seq) return;
    it->second.delivered_seq = t.job.seq;
    // The newest interactive frame is on its way: its still follow-up is due still_delay_ms from now.
    const auto& last = it->second.last_interactive;
    if (rq.quality == proto::Quality::interactive && last && last->seq == t.job.seq)
      it->second.still_due = Clock::now() + std::chrono::milliseconds(options_.still_delay_ms);
    if (it->second.paced) ++it->second.unsent;
    deliver = it->second.deliver;
  }
  deliver(std::move(out));
}

void RenderScheduler::finish(std::uint64_t key, RenderOutcome&& outcome) {
  Deliver deliver;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(key);
    if (it == sessions_.end() || it->second.closed || !it->second.deliver) return;
    deliver = it->second.deliver;
  }
  metrics_.error(proto::to_string(outcome.code));
  deliver(std::move(outcome));
}

std::unique_ptr<Frame> RenderScheduler::take_frame() {
  std::lock_guard<std::mutex> lock(frames_mutex_);
  if (free_frames_.empty()) return std::make_unique<Frame>();
  auto f = std::move(free_frames_.back());
  free_frames_.pop_back();
  return f;
}

void RenderScheduler::give_frame(std::unique_ptr<Frame> frame) {
  std::lock_guard<std::mutex> lock(frames_mutex_);
  // A few buffers cover one frame on the device and one per encoder; more would only hold memory.
  if (free_frames_.size() < static_cast<std::size_t>(3 + frames_in_flight_ + options_.encoder_threads))
    free_frames_.push_back(std::move(frame));
}

}  // namespace iso::server
