// One WebSocket session's logic: message dispatch, defaults, the rate limit, frames and errors back.
#include <algorithm>

#include "iso/pick.h"
#include "iso/server/service.h"
#include "logging.h"

namespace iso::server {

WsSession::WsSession(Service& service, std::weak_ptr<ClientConnection> connection, std::string default_dataset,
                     std::string client)
    : service_(service),
      connection_(std::move(connection)),
      default_dataset_(std::move(default_dataset)),
      client_(std::move(client)),
      tokens_(service.config().max_request_rate),
      refill_(std::chrono::steady_clock::now()) {}

WsSession::~WsSession() { on_close(); }

void WsSession::start() {
  std::weak_ptr<WsSession> weak = weak_from_this();
  std::weak_ptr<ClientConnection> conn = connection_;
  RenderScheduler* sched = &service_.scheduler();
  Metrics* metrics = &service_.metrics();
  // Paced: the scheduler renders this session's next frame only once the last one was written, so a client that
  // stops reading costs no render time.
  key_ = sched->open_session(
      [weak, conn, sched, metrics](RenderOutcome&& out) {
        auto c = conn.lock();
        auto self = weak.lock();
        if (!c || !self) return;
        if (!out.ok) {
          self->send_error(out.code, out.message, out.id, out.field);
          return;
        }
        auto message = proto::pack_frame(out.header, out.jpeg);
        {
          std::lock_guard<std::mutex> lock(self->mutex_);
          ++self->frames_sent_;
        }
        const std::string quality = proto::to_string(out.header.quality);
        c->send_frame(std::move(message), [weak, sched, metrics, quality, key = self->key_](std::size_t written) {
          // Bytes and frames count when they were written: a frame replaced or dropped unsent adds nothing.
          if (written > 0) {
            metrics->bytes_sent(written);
            metrics->frame_sent(quality);
            if (auto s = weak.lock()) {
              std::lock_guard<std::mutex> lock(s->mutex_);
              s->bytes_sent_ += written;
            }
          }
          sched->frame_sent(key);
        });
      },
      /*paced=*/true);
  service_.metrics().sessions_delta(+1);
  log::session()->info("session open: {} default dataset '{}'", key_, default_dataset_);
  // The protocol's greeting: the client learns the limits and budgets before it asks for anything.
  if (auto c = connection_.lock()) c->send_text(service_.hello(0));
}

void WsSession::on_close() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (closed_) return;
    closed_ = true;
  }
  service_.scheduler().close_session(key_);
  service_.metrics().sessions_delta(-1);
  service_.give_session_slot(client_);
  log::session()->info("session close: {} after {} frames, {} errors", key_, frames_sent_, errors_sent_);
}

void WsSession::send_error(proto::ErrorCode code, const std::string& message, std::optional<std::int64_t> id,
                           const std::string& field) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++errors_sent_;
  }
  service_.metrics().error(proto::to_string(code));
  // Client text may be in the message (a name, a value): the log line keeps 300 characters of it.
  log::session()->info("error: session {} {} {}{}", key_, proto::to_string(code), field.empty() ? "" : field + ": ",
                       message.size() > 300 ? message.substr(0, 300) + "…" : message);
  if (auto c = connection_.lock()) c->send_text(proto::error_json(code, message, id, field));
}

bool WsSession::take_token() {
  std::lock_guard<std::mutex> lock(mutex_);
  const double rate = service_.config().max_request_rate;
  const auto now = std::chrono::steady_clock::now();
  tokens_ = std::min(rate, tokens_ + rate * std::chrono::duration<double>(now - refill_).count());
  refill_ = now;
  if (tokens_ < 1.0) return false;
  tokens_ -= 1.0;
  return true;
}

void WsSession::on_binary(std::size_t bytes) {
  send_error(proto::ErrorCode::bad_request,
             "binary messages are not accepted (" + std::to_string(bytes) + " bytes); send JSON text", std::nullopt);
}

void WsSession::on_text(std::string_view text) {
  proto::ClientMessage m;
  try {
    m = proto::parse_client_message(text, service_.limits());
  } catch (const proto::ProtocolError& e) {
    return send_error(e.code, e.what(), e.id, e.field);
  }
  auto conn = connection_.lock();
  if (!conn) return;
  switch (m.type) {
    case proto::MessageType::hello:
      conn->send_text(service_.hello(m.id));
      return;
    case proto::MessageType::datasets: {
      std::weak_ptr<ClientConnection> weak = connection_;
      const std::int64_t id = m.id;
      service_.registry().describe_async([weak, id, hide = service_.config().hide_descriptions](std::vector<DatasetSummary> all) {
        std::vector<proto::DatasetInfo> infos;
        for (const auto& s : all) infos.push_back(Service::to_info(s, hide));
        if (auto c = weak.lock()) c->send_text(proto::datasets_json(infos, id));
      });
      return;
    }
    case proto::MessageType::render:
      if (!take_token())
        return send_error(proto::ErrorCode::busy, "more than " + std::to_string(service_.config().max_request_rate) +
                                                      " requests per second; slow down", m.id);
      return handle_render(std::move(m.render));
    case proto::MessageType::pick:
      if (!take_token()) return send_error(proto::ErrorCode::busy, "too many requests per second; slow down", m.id);
      return handle_pick(m.pick);
    case proto::MessageType::stats: {
      const auto c = service_.scheduler().counters(key_);
      proto::SessionStats st;
      st.id = m.id;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        st.frames = frames_sent_;
        st.errors = errors_sent_;
        st.bytes_sent = bytes_sent_;
      }
      st.dropped = c.dropped;
      st.last_render_ms = c.last_render_ms;
      st.mean_render_ms = c.mean_render_ms;
      st.interactive_ratio = c.interactive_ratio;
      st.interactive_jpeg_quality = service_.config().interactive_jpeg_quality;
      st.sessions = service_.metrics().sessions();
      st.uptime_s = service_.uptime_s();
      conn->send_text(proto::stats_json(st));
      return;
    }
    case proto::MessageType::cancel: {
      // Also a request still waiting for its tree's build (submitted when the build ends): it sees the count move.
      std::lock_guard<std::mutex> lock(mutex_);
      ++renders_;
    }
      service_.scheduler().cancel(key_);
      return;
  }
}

void WsSession::handle_render(proto::RenderRequest&& request) {
  try {
    service_.resolve_dataset(request, default_dataset_);
  } catch (const proto::ProtocolError& e) {
    return send_error(e.code, e.what(), e.id ? e.id : std::optional<std::int64_t>(request.id), e.field);
  }
  RenderJob job;
  auto& sched = service_.scheduler();
  try {
    service_.request_trees(request, job, [&sched] { sched.notify(); });
  } catch (const proto::ProtocolError& e) {
    return send_error(e.code, e.what(), request.id, e.field);
  }
  std::uint64_t mine;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    mine = ++renders_;
  }
  if (!request.frame.isos.empty()) {
    job.request = std::move(request);
    sched.submit(key_, std::move(job));
    return;
  }
  // No isovalue given: the dataset's suggestion, known once its volume is loaded (the build loads it). Submitted
  // then, unless a newer request came in the meantime (latest wins).
  std::weak_ptr<WsSession> weak = weak_from_this();
  TreeFuture tf = job.tree;
  TreeFuture second = job.second_tree;  // the scheduler waits for it (its on_ready notifies)
  const std::string dataset = request.dataset;
  const int degree = request.degree;
  service_.registry().tree(dataset, degree, [weak, mine, tf, second, req = std::move(request)]() mutable {
    auto self = weak.lock();
    if (!self) return;
    {
      std::lock_guard<std::mutex> lock(self->mutex_);
      if (self->renders_ != mine) return;
    }
    self->service_.add_suggested_isovalue(req);
    RenderJob j;
    j.request = std::move(req);
    j.tree = tf;
    j.second_tree = second;
    self->service_.scheduler().submit(self->key_, std::move(j));
  });
}

void WsSession::handle_pick(const proto::PickRequest& pick) {
  auto last = service_.scheduler().last_rendered(key_);
  if (!last) return send_error(proto::ErrorCode::bad_request, "nothing rendered yet to pick from", pick.id);
  std::weak_ptr<ClientConnection> weak = connection_;
  const auto& cam = last->request.frame.camera;
  // Which coordinate is off (pick_pixel's error names the pixel, not the field).
  const std::string field = pick.x < 0 || pick.x >= cam.width ? "x" : (pick.y < 0 || pick.y >= cam.height ? "y" : "");
  // A tree the frame rendered with, if it is still alive; else the registry's at the frame's degree (rebuilt if the
  // budget evicted it meanwhile: then the pick is answered busy). False: an error was sent, naming `error_field`.
  auto frame_tree = [&](const std::weak_ptr<const RenderTree>& rendered, const std::string& dataset,
                        const std::string& what, const std::string& error_field, TreeFuture& out) {
    if (TreePtr alive = rendered.lock()) {
      std::promise<TreePtr> p;
      p.set_value(std::move(alive));
      out = p.get_future().share();
      return true;
    }
    try {
      out = service_.registry().tree(dataset, last->request.degree);
    } catch (const std::exception& e) {
      send_error(proto::ErrorCode::internal, e.what(), pick.id, error_field);
      return false;
    }
    if (out.wait_for(std::chrono::seconds(0)) == std::future_status::ready) return true;
    send_error(proto::ErrorCode::busy, what + " is being built again; retry the pick", pick.id, error_field);
    return false;
  };
  TreeFuture tf, second;
  if (!frame_tree(last->rendered_tree, last->request.dataset, "the dataset's tree", "", tf)) return;
  if (!last->request.second_dataset.empty() &&
      !frame_tree(last->rendered_second_tree, last->request.second_dataset, "the second dataset's tree",
                  "second_dataset", second))
    return;
  const bool posted = service_.scheduler().post_pick([weak, tf, second, job = std::move(*last), pick, field]() mutable {
    auto c = weak.lock();
    if (!c) return;
    // last_rendered holds its trees weakly (its request's second_tree is null): the pick takes them again.
    if (second.valid()) {
      try {
        job.request.frame.second_tree = second.get();
      } catch (const std::exception& e) {
        c->send_text(proto::error_json(proto::ErrorCode::bad_request, e.what(), pick.id, "second_dataset"));
        return;
      }
    }
    try {
      const PickHit h = pick_pixel(*tf.get(), job.request.frame, pick.x, pick.y);
      c->send_text(proto::pick_json(Service::to_pick_result(h, pick.id)));
    } catch (const std::invalid_argument& e) {
      // A pixel outside the image names x or y; a request the renderer refuses names its field.
      c->send_text(proto::error_json(proto::ErrorCode::bad_request, e.what(), pick.id,
                                     field.empty() ? proto::validation_field(e.what()) : field));
    } catch (const DatasetLoadError& e) {
      c->send_text(proto::error_json(proto::ErrorCode::bad_request, e.what(), pick.id, "dataset"));
    } catch (const std::exception& e) {
      c->send_text(proto::error_json(proto::ErrorCode::internal, e.what(), pick.id));
    }
  });
  if (!posted)
    send_error(proto::ErrorCode::busy, "too many picks are waiting (" + std::to_string(RenderScheduler::kMaxPendingPicks) +
                                           "); retry once they are answered",
               pick.id);
}

}  // namespace iso::server
