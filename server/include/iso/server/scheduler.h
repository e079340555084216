#pragma once
/// \file scheduler.h
/// The render scheduler of one device. Sessions submit render jobs; the scheduler renders them, taking sessions in
/// round-robin order, and hands each frame to an encoder thread (TurboJPEG), so encoding overlaps the next render.
/// It keeps the backend's frames_in_flight() frames on the device at once (one render thread each; 1 on the CPU,
/// whose frames use every core), never two of one session.
///
/// Latest wins: a session has at most one job on the device and one pending; a newer job replaces the pending
/// one, which is dropped unanswered. Interactive jobs render at a reduced resolution (the session's ratio,
/// adapted to hold the frame-time budget) and JPEG quality; `still_delay` after a session's last interactive job
/// the scheduler renders that view once more at full quality, unless something newer came.
///
/// Paced sessions (WebSocket clients) get their next frame rendered only once the previous one has left the
/// process (`frame_sent`): a client that stops reading holds at most two frames in the server (one being written,
/// one rendered while that one was encoding) and costs no device time; its newest request waits, latest wins,
/// until its socket drains.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "iso/backend.h"
#include "iso/proto/messages.h"
#include "iso/server/dataset_registry.h"
#include "iso/server/metrics.h"

namespace iso::server {

using Clock = std::chrono::steady_clock;

/// A render the scheduler was asked for (a parsed proto::RenderRequest with its tree).
struct RenderJob {
  proto::RenderRequest request;  ///< request.frame.camera has the full requested size
  TreeFuture tree;
  Clock::time_point submitted = Clock::now();
  std::uint64_t seq = 0;  ///< set by submit: frames of a session are delivered in this order, older ones dropped
  bool follow_up = false;  ///< the still the scheduler renders after an interactive frame (any newer request stops it)
};

/// What comes back for a job: a frame (header + JPEG, or depth), or an error.
struct RenderOutcome {
  std::int64_t id = 0;
  bool ok = false;
  proto::ErrorCode code = proto::ErrorCode::internal;
  std::string field, message;
  proto::FrameHeader header;
  std::vector<std::uint8_t> jpeg;
  std::vector<float> depth;  ///< Output::depth: H × W at the requested size
};

struct SchedulerOptions {
  int encoder_threads = 1;
  int interactive_budget_ms = 40;
  int still_delay_ms = 150;
  int interactive_jpeg_quality = 60;
  double min_interactive_ratio = 0.25;
  double initial_interactive_ratio = 0.5;
  /// Frames estimated to cost more are refused before rendering (admission.h); 0: no limit.
  double max_frame_cost = 1e10;
  /// A frame still rendering this long after it started is stopped and answered with an error; 0: no limit.
  int max_frame_ms = 10000;
};

class RenderScheduler {
 public:
  using Deliver = std::function<void(RenderOutcome&&)>;

  RenderScheduler(Backend& backend, Metrics& metrics, SchedulerOptions options);
  ~RenderScheduler();
  RenderScheduler(const RenderScheduler&) = delete;
  RenderScheduler& operator=(const RenderScheduler&) = delete;

  /// A new session; `deliver` is called from scheduler or encoder threads, one outcome at a time per session.
  /// With `paced`, every frame delivered must be answered by one `frame_sent` before the session renders again.
  std::uint64_t open_session(Deliver deliver, bool paced = false);
  /// One of the paced session's delivered frames was written (or dropped); with none left unsent it renders again.
  void frame_sent(std::uint64_t session);
  /// Drops the session's pending job and cancels the one on the device; nothing is delivered afterwards.
  void close_session(std::uint64_t session);
  /// Queues `job`, replacing (dropping) the session's pending one. Interactive jobs arm the still follow-up.
  void submit(std::uint64_t session, RenderJob job);
  /// Drops the pending job, cancels the one on the device and disarms the still follow-up.
  void cancel(std::uint64_t session);
  /// Runs `task` on an encoder thread (short CPU work that must not run on IO threads).
  void post_cpu_task(std::function<void()> task);
  /// The same for a pick, at most kMaxPendingPicks waiting: false (and nothing queued) when that many are, for
  /// the caller to answer `busy` (a client sending picks without waiting cannot grow the queue or starve the
  /// encoders).
  bool post_pick(std::function<void()> task);
  static constexpr int kMaxPendingPicks = 16;
  /// Wakes the render threads (a tree became ready).
  void notify();

  std::size_t queue_depth() const;
  /// Finishes or cancels what is on the device, drops everything pending, joins the threads. Idempotent.
  void stop();

  /// The last job rendered for `session`, at its requested size (for picks); empty before the first frame.
  std::optional<RenderJob> last_rendered(std::uint64_t session) const;

  /// What a session's `stats` answer reports from the scheduler's side.
  struct SessionCounters {
    std::uint64_t frames = 0, dropped = 0;
    double last_render_ms = 0, mean_render_ms = 0;
    double interactive_ratio = 1;
  };
  SessionCounters counters(std::uint64_t session) const;

 private:
  struct Session {
    Deliver deliver;
    std::optional<RenderJob> pending;
    std::optional<RenderJob> last_interactive;  ///< re-rendered as still when the follow-up fires
    bool rendering_follow_up = false;           ///< the job on the device is a follow-up still
    std::optional<RenderJob> last_rendered;
    std::optional<Clock::time_point> still_due;
    bool rendering = false;
    /// Its frame is waiting for or in an encoder: the session renders nothing new until it is delivered, so the
    /// encode queue holds at most one frame per session (a client that sends without waiting cannot fill it).
    bool encoding = false;
    bool closed = false;
    bool paced = false;
    int unsent = 0;  ///< paced: frames delivered and not yet reported sent
    std::shared_ptr<std::atomic<bool>> cancel = std::make_shared<std::atomic<bool>>(false);
    double ratio = 0.5;
    double last_encode_ms = 0;
    std::uint64_t next_seq = 1, delivered_seq = 0;
    SessionCounters counters;
  };
  struct EncodeTask {
    std::uint64_t session;
    RenderJob job;
    std::unique_ptr<Frame> frame;
    FrameStats stats;
    double queue_ms = 0;
    double ratio = 1;
  };

  void render_loop();
  void encode_loop();
  /// Picks the next session to render (round robin), promoting due still follow-ups. mutex_ held.
  std::optional<std::uint64_t> next_session(Clock::time_point now, Clock::time_point& wake_at);
  void render_one(std::uint64_t key, RenderJob job, std::shared_ptr<std::atomic<bool>> cancel, double ratio);
  void encode_one(EncodeTask& task, class JpegEncoder& encoder);
  /// The session's frame left the encoder (delivered, dropped or failed): it may render again.
  void encode_done(std::uint64_t session);
  void finish(std::uint64_t key, RenderOutcome&& outcome);
  std::unique_ptr<Frame> take_frame();
  void give_frame(std::unique_ptr<Frame> frame);

  Backend& backend_;
  Metrics& metrics_;
  SchedulerOptions options_;
  const int frames_in_flight_;  ///< render threads: the backend's frames_in_flight()

  std::mutex stop_mutex_;  ///< serialises stop()
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::map<std::uint64_t, Session> sessions_;
  std::uint64_t next_key_ = 1;
  std::uint64_t rr_last_ = 0;  ///< the session rendered last: the round robin continues after it
  bool stop_ = false;

  std::mutex encode_mutex_;
  std::condition_variable encode_wake_;
  std::deque<EncodeTask> encode_queue_;
  std::deque<std::function<void()>> cpu_tasks_;
  int pending_picks_ = 0;  ///< picks in cpu_tasks_ (encode_mutex_)
  bool encoders_stop_ = false;  ///< set once the render threads have ended (encode_mutex_)

  std::mutex frames_mutex_;
  std::vector<std::unique_ptr<Frame>> free_frames_;

  std::vector<std::thread> render_threads_;
  std::vector<std::thread> encoder_threads_;
};

}  // namespace iso::server
