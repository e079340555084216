// The render scheduler's threads (scheduler.h): render threads that run one slice at a time of the frame the
// policy picks (scheduler.cpp), encoder threads with a TurboJPEG handle each, and the pool of frame buffers.
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "iso/render_tree.h"
#include "iso/server/admission.h"
#include "iso/server/dataset_registry.h"
#include "iso/server/jpeg_encoder.h"
#include "iso/server/scheduler.h"
#include "logging.h"

namespace iso::server {
namespace {
double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}
/// Pooled frames larger than a 1080p frame are freed when they come back: one 16 MP still must not keep its
/// 112 MB of buffers for as long as the server runs.
constexpr std::size_t kMaxPooledPixels = 1920 * 1088;
}  // namespace

void RenderScheduler::render_loop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    Clock::time_point wake_at;
    auto found = next_session(Clock::now(), wake_at);
    if (!found) {
      if (wake_at == Clock::time_point::max()) wake_.wait(lock);
      else wake_.wait_until(lock, wake_at);
      continue;
    }
    const std::uint64_t key = *found;
    Session& picked = sessions_.at(key);
    picked.on_thread = true;
    const auto cancel = picked.cancel;
    const Class cls = class_of(picked);
    std::optional<Flight> flight;
    std::optional<RenderJob> job;
    PacePlan plan;
    if (picked.flight) {
      flight = std::move(picked.flight);
      picked.flight.reset();
    } else {
      job = std::move(picked.pending);
      picked.pending.reset();
      picked.stage = Stage::rendering;
      picked.follow_up_in_flight = job->follow_up;
      cancel->store(false);
      if (job->request.quality == proto::Quality::interactive) plan = plan_interactive(picked, *job);
    }
    lock.unlock();
    const auto t0 = Clock::now();
    if (job) flight = start_flight(key, std::move(*job), plan);
    if (flight && !render_slice(key, *flight, *cancel)) flight.reset();
    const double slice_ms = ms_between(t0, Clock::now());
    lock.lock();
    if (cls == Class::interactive) interactive_ms_while_still_waits_ += slice_ms;
    Session& s = sessions_.at(key);  // not erased while on a thread
    s.on_thread = false;
    if (s.closed) {
      if (flight) give_frame(std::move(flight->frame));
      leave_share(s.share);
      sessions_.erase(key);
      continue;
    }
    if (flight && cancel->load()) {  // cancelled after its slice ended: dropped unanswered
      give_frame(std::move(flight->frame));
      flight.reset();
    }
    if (!flight) {
      s.stage = Stage::idle;
      s.follow_up_in_flight = false;
      continue;
    }
    if (!flight->stats.complete()) {
      s.flight = std::move(flight);  // the next slice waits for its turn
      continue;
    }
    EncodeTask task = frame_rendered(s, key, std::move(*flight));
    lock.unlock();
    {
      std::lock_guard<std::mutex> encode(encode_mutex_);
      encode_queue_.push_back(std::move(task));
    }
    encode_wake_.notify_one();
    lock.lock();
  }
}

PacePlan RenderScheduler::plan_interactive(Session& s, const RenderJob& job) {
  const proto::RenderRequest& rq = job.request;
  PaceContext context{rq.dataset, rq.second_dataset, rq.degree, rq.frame.level, rq.frame.lod_pixels};
  if (s.pace_context != context) {
    // Another dataset or detail: what the earlier frames cost says nothing about these.
    if (s.pace_context) s.pacer.forget();
    s.pace_context = std::move(context);
  }
  const double pixels = double(rq.frame.camera.width) * rq.frame.camera.height;
  return s.pacer.plan(allowed_details(rq.frame, pacing_), pixels);
}

std::optional<RenderScheduler::Flight> RenderScheduler::start_flight(std::uint64_t key, RenderJob job,
                                                                     const PacePlan& plan) {
  RenderOutcome fail;
  fail.id = job.request.id;
  Flight f;
  f.started = Clock::now();
  try {
    if (!job.tree.valid()) throw std::runtime_error("no render tree was requested");
    f.tree = job.tree.get();
  } catch (const DatasetLoadError& e) {
    // The dataset's volume cannot be read (its message names the file and the problem): not the server failing.
    fail.code = proto::ErrorCode::bad_request;
    fail.field = "dataset";
    fail.message = std::string("dataset '") + job.request.dataset + "' cannot be loaded: " + e.what();
    finish(key, std::move(fail));
    return std::nullopt;
  } catch (const std::exception& e) {
    fail.code = proto::ErrorCode::internal;
    fail.field = "dataset";
    fail.message = std::string("dataset '") + job.request.dataset + "' could not be built: " + e.what();
    finish(key, std::move(fail));
    return std::nullopt;
  }
  // The second dataset's tree, refused the same way but naming second_dataset: the client named two datasets and
  // must learn which one failed.
  TreePtr second;
  if (job.second_tree.valid()) {
    try {
      second = job.second_tree.get();
    } catch (const DatasetLoadError& e) {
      fail.code = proto::ErrorCode::bad_request;
      fail.field = "second_dataset";
      fail.message = "second_dataset '" + job.request.second_dataset + "' cannot be loaded: " + e.what();
      finish(key, std::move(fail));
      return std::nullopt;
    } catch (const std::exception& e) {
      fail.code = proto::ErrorCode::internal;
      fail.field = "second_dataset";
      fail.message = "second_dataset '" + job.request.second_dataset + "' could not be built: " + e.what();
      finish(key, std::move(fail));
      return std::nullopt;
    }
  }
  // The request as rendered: interactive frames at the pacer's ratio (at least 16 pixels a side) and detail;
  // stills as asked.
  FrameRequest& req = f.request;
  req = job.request.frame;
  // Held by the flight's request for every slice, so the registry counts it as resident until the frame ends
  // (dataset_registry.h: a tree evicted while held stays counted and is taken back, never built twice).
  req.second_tree = std::move(second);
  if (job.request.quality == proto::Quality::interactive) {
    if (plan.ratio < 1.0) {
      req.camera.width = std::max(16, static_cast<int>(std::lround(req.camera.width * plan.ratio)));
      req.camera.height = std::max(16, static_cast<int>(std::lround(req.camera.height * plan.ratio)));
      req.camera.width = std::min(req.camera.width, job.request.frame.camera.width);
      req.camera.height = std::min(req.camera.height, job.request.frame.camera.height);
    }
    // Never finer than asked: the plan names a coarser option only where allowed_details allows one.
    if (allowed_details(job.request.frame, pacing_)[static_cast<int>(plan.detail)]) {
      apply_detail(plan.detail, req, pacing_);
      f.detail = plan.detail;
      f.explore = plan.explore;
    }
  }
  req.want_depth = job.request.output == proto::Output::depth;
  req.want_normals = false;
  f.ratio = double(req.camera.width) / job.request.frame.camera.width;
  // Admission (admission.h): a frame that would hold the device for too long is refused before any work.
  if (options_.max_frame_cost > 0) {
    const FrameCost cost = estimate_frame_cost(req, f.tree->dims(), f.tree->level_count());
    if (cost.total > options_.max_frame_cost) {
      fail.code = proto::ErrorCode::too_large;
      fail.field = cost.field;
      fail.message = describe_refusal(req, cost, options_.max_frame_cost);
      log::scheduler()->info("frame refused: session {} id {}: {}", key, job.request.id, fail.message);
      finish(key, std::move(fail));
      return std::nullopt;
    }
  }
  f.job = std::move(job);
  f.frame = take_frame();
  return f;
}

bool RenderScheduler::render_slice(std::uint64_t key, Flight& f, const std::atomic<bool>& cancel) {
  RenderOutcome fail;
  fail.id = f.job.request.id;
  const auto now = Clock::now();
  RenderControl control;
  control.cancel = &cancel;
  control.first_tile = f.stats.next_tile;
  control.slice_end = now + std::chrono::milliseconds(options_.slice_ms);
  // The deadline counts the frame's render time, not its waits between slices (those depend on the others).
  if (options_.max_frame_ms > 0)
    control.deadline = now + std::chrono::duration_cast<Clock::duration>(
                                 std::chrono::duration<double, std::milli>(options_.max_frame_ms - f.stats.render_ms));
  FrameStats slice;
  try {
    slice = backend_.render(f.tree, f.request, *f.frame, control);
  } catch (const std::invalid_argument& e) {
    give_frame(std::move(f.frame));
    fail.code = proto::ErrorCode::bad_request;
    const std::string what = e.what();
    fail.field = proto::validation_field(what);  // validate_request's messages start with the field
    fail.message = what;
    finish(key, std::move(fail));
    return false;
  } catch (const std::exception& e) {
    give_frame(std::move(f.frame));
    fail.code = proto::ErrorCode::internal;
    fail.message = std::string("render failed: ") + e.what();
    log::scheduler()->error("render failed: session {} id {}: {}", key, f.job.request.id, e.what());
    finish(key, std::move(fail));
    return false;
  }
  add_slice(f.stats, slice);
  if (!slice.cancelled) return true;
  give_frame(std::move(f.frame));
  if (cancel.load()) {
    log::scheduler()->debug("frame cancelled: session {} id {}", key, f.job.request.id);
    return false;
  }
  // Not cancelled by anyone: its deadline stopped it.
  fail.code = proto::ErrorCode::too_large;
  fail.message = "the frame was stopped after " + std::to_string(options_.max_frame_ms) +
                 " ms of rendering (--max-frame-ms), with " + std::to_string(f.stats.tiles_done) + " of " +
                 std::to_string(f.stats.tiles_total) + " tiles done: ask for fewer pixels or a cheaper finder";
  log::scheduler()->info("frame stopped at its deadline: session {} id {}", key, f.job.request.id);
  finish(key, std::move(fail));
  return false;
}

RenderScheduler::EncodeTask RenderScheduler::frame_rendered(Session& s, std::uint64_t key, Flight&& f) {
  s.stage = Stage::encoding;
  s.follow_up_in_flight = false;
  s.last_rendered = f.job;
  s.last_rendered->tree = TreeFuture();  // weakly: the session's last frame must not pin an evicted tree
  s.last_rendered->rendered_tree = f.tree;
  s.last_rendered->second_tree = TreeFuture();  // weakly too, for the same reason
  s.last_rendered->rendered_second_tree = f.request.second_tree;
  SessionCounters& c = s.counters;
  const double render_ms = f.stats.render_ms;
  c.mean_render_ms = (c.mean_render_ms * double(c.frames) + render_ms) / double(c.frames + 1);
  c.last_render_ms = render_ms;
  ++c.frames;
  proto::LodReport lod = proto::frame_lod(f.request, f.stats.lod, f.tree->level_count());
  if (f.job.request.quality == proto::Quality::interactive) {
    // The pacer learns what this detail cost per pixel and the error it reported (pacing.h), and picks the next
    // interactive frame's ratio and detail: damped, within [min, 1], as the ratio always was.
    const FrameRequest& asked = f.job.request.frame;
    const double request_pixels = double(asked.camera.width) * asked.camera.height;
    PaceSample sample;
    sample.detail = f.detail;
    sample.pixels = double(f.request.camera.width) * f.request.camera.height;
    sample.render_ms = render_ms;
    sample.bounded = lod.bounded;
    sample.error_px = lod.p99_px;
    const DetailSet allowed = allowed_details(asked, pacing_);
    s.pacer.rendered(sample, f.ratio, f.explore, allowed, request_pixels);
    s.ratio = s.pacer.plan(allowed, request_pixels).ratio;
  }
  const double queue_ms = ms_between(f.job.submitted, f.started);
  std::optional<ColorLegend> legend = proto::frame_legend(*f.tree, f.request);
  return EncodeTask{key,      std::move(f.job), std::move(f.frame), f.stats,        queue_ms,
                    f.ratio,  f.detail,         f.explore,          std::move(legend), std::move(lod)};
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
    if (it->second.stage == Stage::encoding) it->second.stage = Stage::idle;  // dropped or failed, not delivered
  }
  wake_.notify_all();
}

bool RenderScheduler::encode_one(EncodeTask& t, JpegEncoder& encoder) {
  const proto::RenderRequest& rq = t.job.request;
  const Frame& f = *t.frame;
  RenderOutcome out;
  out.id = rq.id;
  out.ok = true;
  proto::FrameHeader& h = out.header;
  h.id = rq.id;
  h.dataset = rq.dataset;
  h.instance = options_.instance;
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
  h.legend = t.legend;
  h.lod = t.lod;
  h.detail = to_string(t.detail);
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
  log::scheduler()->debug("frame: session {} id {} {}x{} {} render {:.1f} ms encode {:.1f} ms queue {:.1f} ms {} B",
                          t.session, rq.id, h.width, h.height, proto::to_string(rq.quality), h.render_ms, h.encode_ms,
                          h.queue_ms, h.bytes);
  // Delivered in submission order: a frame older than one already delivered is dropped (never shown stale).
  Deliver deliver;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(t.session);
    if (it == sessions_.end()) return false;
    Session& s = it->second;
    if (rq.quality == proto::Quality::interactive) s.pacer.encoded(double(f.width) * f.height, h.encode_ms);
    if (s.closed || !s.deliver || t.job.seq <= s.delivered_seq) return false;
    s.delivered_seq = t.job.seq;
    // The newest interactive frame is on its way: its still follow-up is due still_delay_ms from now.
    if (rq.quality == proto::Quality::interactive && s.last_interactive && s.last_interactive->seq == t.job.seq)
      s.still_due = Clock::now() + std::chrono::milliseconds(options_.still_delay_ms);
    // Set before the frame is handed over: its frame_sent may come back before this thread goes on.
    s.stage = s.paced ? Stage::sending : Stage::idle;
    deliver = s.deliver;
  }
  metrics_.frame(proto::to_string(rq.quality), h.render_ms / 1e3, h.encode_ms / 1e3, h.queue_ms / 1e3);
  metrics_.frame_lod(t.lod.bounded, t.lod.max_px, t.lod.p99_px, t.lod.levels);
  if (rq.quality == proto::Quality::interactive) metrics_.interactive_detail(to_string(t.detail), t.explore);
  deliver(std::move(out));
  return true;
}

void RenderScheduler::finish(std::uint64_t key, RenderOutcome&& outcome) {
  Deliver deliver;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = sessions_.find(key);
    if (it == sessions_.end() || it->second.closed || !it->second.deliver) return;
    deliver = it->second.deliver;
  }
  // Errors are counted where they are answered (the WebSocket session, the HTTP route), once each.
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
  if (!frame) return;
  if (frame->rgb.capacity() > kMaxPooledPixels * 3 || frame->depth.capacity() > kMaxPooledPixels) return;
  std::lock_guard<std::mutex> lock(frames_mutex_);
  // A few buffers cover the frames on the device and one per encoder; more would only hold memory. Frames
  // waiting between slices hold their own.
  if (free_frames_.size() < static_cast<std::size_t>(3 + frames_in_flight_ + options_.encoder_threads))
    free_frames_.push_back(std::move(frame));
}

}  // namespace iso::server
