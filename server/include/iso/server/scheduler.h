#pragma once
/// \file scheduler.h
/// The render scheduler of one device. Sessions submit render jobs; the scheduler renders them in time slices and
/// hands each finished frame to an encoder thread (TurboJPEG), so encoding overlaps the next render. It keeps the
/// backend's frames_in_flight() frames on the device at once (one render thread each; 1 on the CPU, whose frames
/// use every core), never two of one session.
///
/// Slices and shares. A frame is rendered a slice (`slice_ms` of tiles) at a time, and between slices the
/// scheduler picks again: interactive frames before stills (stills still get a slice after 4 slices' worth of
/// interactive time, so they never starve), and within each class round robin over shares, then over the
/// sessions of a share. A WebSocket session is a share of its own; all HTTP requests of one client are one share
/// together (SessionOptions::share), so parallel requests get one share, not one each. One long frame thus
/// delays another client's frame by at most one slice, whatever its size.
///
/// One pipeline stage per session (idle → rendering → encoding → sending → idle): a frame is in flight from its
/// first slice until it was written (paced sessions) or handed over (others), or dropped; nothing new renders
/// meanwhile, so the encode queue holds at most one frame per session.
///
/// Latest wins: a session has at most one frame in flight and one job pending; a newer job replaces the pending
/// one, which is dropped unanswered. Interactive jobs render at a reduced resolution and JPEG quality, and
/// possibly at a coarser detail than the request's: the session's Pacer (pacing.h) picks the ratio and detail
/// that hold the frame-time budget with the smallest error, from what its earlier frames cost and reported;
/// `still_delay` after a session's last interactive frame was delivered, the scheduler renders that view once more
/// at full quality and the request's own detail, unless something newer came (which also stops a follow-up
/// already rendering).
///
/// Paced sessions (WebSocket clients) get their next frame rendered only once the previous one has left the
/// process (`frame_sent`): a client that stops reading holds one frame in the server and costs no device time;
/// its newest request waits, latest wins, until its socket drains.
///
/// Limits (admission.h): a frame estimated to cost more than `max_frame_cost` is refused before any work, and one
/// that has rendered for `max_frame_ms` (its slices' time, not its waits) is stopped and answered with an error.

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
#include "iso/server/pacing.h"

namespace iso::server {

using Clock = std::chrono::steady_clock;

/// A render the scheduler was asked for (a parsed proto::RenderRequest with its tree).
struct RenderJob {
  proto::RenderRequest request;  ///< request.frame.camera has the full requested size
  TreeFuture tree;
  /// request.second_dataset's tree (at the request's degree), empty when it names none. The job waits for both
  /// trees; the frame holds both while it renders (FrameRequest::second_tree), so neither can go mid-frame.
  TreeFuture second_tree;
  Clock::time_point submitted = Clock::now();
  std::uint64_t seq = 0;  ///< set by submit: frames of a session are delivered in this order, older ones dropped
  bool follow_up = false;  ///< the still the scheduler renders after an interactive frame (any newer request stops it)
  /// last_rendered() only: the tree it was rendered with, held weakly (`tree` is empty there), so that a session's
  /// last frame does not keep an evicted tree resident; a pick takes it again from the registry if it is gone.
  std::weak_ptr<const RenderTree> rendered_tree;
  /// The same for the second dataset's tree (expired and null when the request names none).
  std::weak_ptr<const RenderTree> rendered_second_tree;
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

/// How a session takes its turns.
struct SessionOptions {
  /// Every delivered frame must be answered by one `frame_sent` before the session renders again.
  bool paced = false;
  /// Sessions naming the same share split one share of the device (all HTTP requests of one client); empty: a
  /// share of its own (a WebSocket session).
  std::string share;
};

/// Where a session's frame is: the one pipeline state (scheduler.h).
enum class Stage { idle, rendering, encoding, sending };
const char* to_string(Stage stage);

struct SchedulerOptions {
  int encoder_threads = 1;
  int interactive_budget_ms = 40;
  int still_delay_ms = 150;
  int interactive_jpeg_quality = 60;
  double min_interactive_ratio = 0.25;
  double initial_interactive_ratio = 0.5;
  /// Interactive frames may render at a coarser detail than requested where that holds the budget with a smaller
  /// error (pacing.h); false: only their resolution adapts.
  bool pace_detail = true;
  /// Frames estimated to cost more are refused before rendering (admission.h); 0: no limit.
  double max_frame_cost = 1e10;
  /// A frame that has rendered this long (its slices' time) is stopped and answered with an error; 0: no limit.
  int max_frame_ms = 10000;
  /// The length of one slice: how long one frame holds the device before the scheduler picks again.
  int slice_ms = 20;
  /// Written into every frame header (the server's --instance).
  std::string instance;
};

class RenderScheduler {
 public:
  using Deliver = std::function<void(RenderOutcome&&)>;

  RenderScheduler(Backend& backend, Metrics& metrics, SchedulerOptions options);
  ~RenderScheduler();
  RenderScheduler(const RenderScheduler&) = delete;
  RenderScheduler& operator=(const RenderScheduler&) = delete;

  /// A new session; `deliver` is called from scheduler or encoder threads, one outcome at a time per session.
  std::uint64_t open_session(Deliver deliver, SessionOptions options = {});
  std::uint64_t open_session(Deliver deliver, bool paced) { return open_session(std::move(deliver), {paced, {}}); }
  /// The paced session's delivered frame was written (or dropped): it may render again.
  void frame_sent(std::uint64_t session);
  /// The session's stage now (tests, stats); idle for an unknown session.
  Stage stage(std::uint64_t session) const;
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
  /// Finishes or cancels what is on the device, drops everything pending, joins the threads, then drops every
  /// session (their callbacks hold connections, released here before the sockets' io_context goes). Idempotent.
  void stop();

  /// The last job rendered for `session`, at its requested size (for picks; its tree in rendered_tree only);
  /// empty before the first frame.
  std::optional<RenderJob> last_rendered(std::uint64_t session) const;

  /// What a session's `stats` answer reports from the scheduler's side.
  struct SessionCounters {
    std::uint64_t frames = 0, dropped = 0;
    double last_render_ms = 0, mean_render_ms = 0;
    double interactive_ratio = 1;
  };
  SessionCounters counters(std::uint64_t session) const;

 private:
  enum class Class { interactive, still };
  /// A frame between its first slice and the encoder: what the next slice needs.
  struct Flight {
    RenderJob job;
    TreePtr tree;
    FrameRequest request;  ///< as rendered: interactive frames at the session's ratio and detail
    std::unique_ptr<Frame> frame;
    FrameStats stats;      ///< the slices so far
    Clock::time_point started;
    double ratio = 1;      ///< rendered width / requested width
    Detail detail = Detail::requested;  ///< what `request` renders at (pacing.h); stills: requested
    bool explore = false;  ///< an interactive frame exploring a detail option that is not the pacer's choice
  };
  /// What an interactive frame's estimates hold for: another dataset or requested detail starts them again.
  struct PaceContext {
    std::string dataset, second_dataset;
    int degree = 0, level = 0;
    double lod_pixels = 0;
    bool operator==(const PaceContext&) const = default;
  };
  struct Session {
    Deliver deliver;
    Stage stage = Stage::idle;
    bool on_thread = false;  ///< a render thread holds its flight (a slice is running)
    bool follow_up_in_flight = false;  ///< the frame in flight is a still follow-up (a newer request stops it)
    std::optional<Flight> flight;  ///< stage rendering, between slices
    std::optional<RenderJob> pending;
    std::optional<RenderJob> last_interactive;  ///< re-rendered as still when the follow-up fires
    std::optional<RenderJob> last_rendered;
    std::optional<Clock::time_point> still_due;
    bool closed = false;
    bool paced = false;
    std::uint64_t share = 0;
    std::shared_ptr<std::atomic<bool>> cancel = std::make_shared<std::atomic<bool>>(false);
    double ratio = 0.5;  ///< the ratio the next interactive frame renders at (stats)
    Pacer pacer;
    std::optional<PaceContext> pace_context;
    std::uint64_t next_seq = 1, delivered_seq = 0;
    SessionCounters counters;
  };
  struct Share {
    std::string name;  ///< empty: one session's own
    int sessions = 0;
    std::uint64_t last_session = 0;  ///< the round robin within the share continues after it
  };
  struct EncodeTask {
    std::uint64_t session;
    RenderJob job;
    std::unique_ptr<Frame> frame;
    FrameStats stats;
    double queue_ms = 0;
    double ratio = 1;
    Detail detail = Detail::requested;  ///< the header's `detail`
    bool explore = false;
    /// The header's legend, from the tree the frame was rendered with (its value range and spacing give the
    /// auto ranges); the encoder no longer holds that tree.
    std::optional<ColorLegend> legend;
    /// The header's lod report (its levels cut to that tree's level count).
    proto::LodReport lod;
  };

  void render_loop();
  void encode_loop();
  /// Turns due still follow-ups into pending jobs and picks the session whose slice runs next (the policy in the
  /// file comment), or nothing; `wake_at` is the next follow-up's time. mutex_ held.
  std::optional<std::uint64_t> next_session(Clock::time_point now, Clock::time_point& wake_at);
  /// Eligible sessions of one class by share, each share's in key order.
  using Candidates = std::map<std::uint64_t, std::vector<std::uint64_t>>;
  /// The round robin within a class (non-empty `by_share`): the share after the one served last, then the
  /// session after the one that share rendered last. mutex_ held.
  std::uint64_t next_in_class(Class c, const Candidates& by_share);
  bool eligible(const Session& s) const;
  static Class class_of(const Session& s);
  /// Starts a frame: its tree, its size and detail as `plan` says (interactive frames only), admission. nullopt
  /// when it ended at once (an error delivered). No lock held.
  std::optional<Flight> start_flight(std::uint64_t key, RenderJob job, const PacePlan& plan);
  /// The pacer's plan for an interactive job of session `s` (its estimates forgotten first when the job's dataset
  /// or detail differ from the last one's). mutex_ held.
  PacePlan plan_interactive(Session& s, const RenderJob& job);
  /// Renders one slice of `flight`; false when the frame ended (an error delivered, or cancelled). No lock held.
  bool render_slice(std::uint64_t key, Flight& flight, const std::atomic<bool>& cancel);
  /// The frame is complete: counters, the interactive ratio, stage encoding; returns the encoder's task. mutex_ held.
  EncodeTask frame_rendered(Session& s, std::uint64_t key, Flight&& flight);
  /// Drops a session's flight (cancelled, superseded follow-up): its frame goes back to the pool. mutex_ held.
  void drop_flight(Session& s);
  void leave_share(std::uint64_t share);
  /// Delivers the frame, or drops it when stale or the session is gone; true when delivered.
  bool encode_one(EncodeTask& task, class JpegEncoder& encoder);
  /// The session's frame left the encoder: idle again unless delivered to a paced session (then sending).
  void encode_done(std::uint64_t session);
  void finish(std::uint64_t key, RenderOutcome&& outcome);
  std::unique_ptr<Frame> take_frame();
  void give_frame(std::unique_ptr<Frame> frame);

  Backend& backend_;
  Metrics& metrics_;
  SchedulerOptions options_;
  PacingOptions pacing_;  ///< every session's Pacer's, from options_
  const int frames_in_flight_;  ///< render threads: the backend's frames_in_flight()

  std::mutex stop_mutex_;  ///< serialises stop()
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::map<std::uint64_t, Session> sessions_;
  std::map<std::uint64_t, Share> shares_;
  std::map<std::string, std::uint64_t> named_shares_;
  std::uint64_t next_key_ = 1, next_share_ = 1;
  std::uint64_t rr_share_[2] = {0, 0};  ///< per class, the share served last: the round robin continues after it
  /// Interactive slice time given while a still waited; at 4 slices' worth a still gets the next slice.
  double interactive_ms_while_still_waits_ = 0;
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
