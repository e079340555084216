// The HTTP routes of the service: health, metrics, datasets, render and pick for scripts, and the web client's
// static files, with the browser rules and the token checked first (service_access.cpp). No Beast here.
#include <cctype>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "iso/pick.h"
#include "iso/server/browser_guard.h"
#include "iso/server/service.h"
#include "iso/server/static_files.h"
#include "logging.h"
#include "service_detail.h"

namespace iso::server {
using namespace detail;
namespace {

/// Every field of the frame header (the WebSocket frame's JSON, proto::frame_header_json) but `type`, as
/// `X-Isowave-Field-Name`: level_min → X-Isowave-Level-Min. Derived from the JSON so that no field is left out.
void add_frame_headers(HttpResponse& r, const proto::FrameHeader& h) {
  const nlohmann::json j = nlohmann::json::parse(proto::frame_header_json(h));
  for (const auto& [key, value] : j.items()) {
    if (key == "type") continue;
    std::string name = "X-Isowave-";
    bool upper = true;
    for (char c : key) {
      if (c == '_') {
        name += '-';
        upper = true;
      } else {
        name += upper ? static_cast<char>(std::toupper(static_cast<unsigned char>(c))) : c;
        upper = false;
      }
    }
    r.headers.emplace_back(name, value.is_string() ? value.get<std::string>() : value.dump());
  }
}

}  // namespace

void Service::annotate(HttpResponse& resp, std::string_view method, std::string_view path, std::string_view from) {
  // Which server of a fleet answered (a frame's header says it too).
  resp.headers.emplace_back("X-Isowave-Instance", instance_);
  metrics_.http_request(resp.status);
  metrics_.bytes_sent(resp.body.size());
  // One line per error answered (the body says what; client text is cut short).
  if (resp.status >= 400)
    log::http()->info("{} {} from {}: {} {}", method, path.substr(0, 200), from, resp.status,
                      resp.content_type == "application/json" ? resp.body.substr(0, 300) : std::string());
}

Abandon Service::handle_http(HttpRequest r, Respond respond) {
  const std::string path = target_path(r.target);
  // Returns an empty Abandon, so that `return done(...)` answers and ends the route in one.
  auto done = [this, respond, method = r.method, path, from = r.remote_address](HttpResponse&& resp) -> Abandon {
    annotate(resp, method, path, from);
    respond(std::move(resp));
    return {};
  };
  if (path == "/api/health") {
    // 503 unless ready: a proxy or Kubernetes sends no new work to a server still building or draining.
    // Open to probes; the dataset names it lists only to a holder of the token, when there is one.
    const proto::Health h = health(config_.token.empty() || token_seen(r, false) == TokenSeen::right);
    HttpResponse resp = json_response(h.state == proto::HealthState::ready ? 200 : 503, proto::health_json(server_info(), h));
    resp.headers.emplace_back("Cache-Control", "no-store");
    return done(std::move(resp));
  }
  // Browsers first (browser_guard.h): a rebound name or another site's page gets nothing, and is not counted
  // against the address as a wrong token would be.
  if (auto refusal = check_host(r)) return done(std::move(*refusal));
  const bool api = path.rfind("/api/", 0) == 0 || path == "/metrics";
  if (api) {
    if (auto refusal = check_origin(r)) return done(std::move(*refusal));
    // The admin API has its own token (not --token's) and takes no body.
    if (path == "/api/admin/drain") {
      if (r.method != "POST") return done(error_response(proto::ErrorCode::bad_request, "use POST for /api/admin/drain"));
      return done(admin_drain(r));
    }
    // An upload is read by the Beast layer (is_upload, begin_upload); one that reaches here came another way.
    if (is_upload(r.method, r.target))
      return done(error_response(proto::ErrorCode::forbidden, config_.allow_upload
                                                                  ? "uploads are read as a stream: send the file as the body of POST /api/datasets?name=NAME"
                                                                  : "uploads are off (start the server with --allow-upload)"));
    if (r.method == "POST") {
      const auto ct = r.headers.find("content-type");
      if (ct == r.headers.end() || !is_json_content_type(ct->second)) {
        metrics_.error("bad_request");
        HttpResponse resp = error_response(proto::ErrorCode::bad_request,
                                           "the body must be JSON sent as Content-Type: application/json, not '" +
                                               (ct == r.headers.end() ? std::string() : ct->second.substr(0, 100)) + "'");
        resp.status = 415;
        return done(std::move(resp));
      }
    }
    if (auto refusal = check_token(r)) return done(std::move(*refusal));
  }
  if (path == "/metrics") {
    Metrics::Gauges g;
    g.queue_depth = scheduler_->queue_depth();
    g.dataset_bytes = registry_->resident_bytes_by_dataset();
    g.device_bytes[backend_->name()] = backend_->resident_bytes();
    HttpResponse resp = json_response(200, metrics_.render_text(g));
    resp.content_type = "text/plain; version=0.0.4";
    return done(std::move(resp));
  }
  if (path == "/api/datasets") {
    if (r.method != "GET")
      return done(error_response(proto::ErrorCode::bad_request, "use GET for /api/datasets (POST uploads one)"));
    registry_->describe_async([done, hide = config_.hide_descriptions](std::vector<DatasetSummary> all) {
      std::vector<proto::DatasetInfo> infos;
      for (const auto& s : all) infos.push_back(to_info(s, hide));
      done(json_response(200, proto::datasets_json(infos, std::nullopt)));
    });
    return {};
  }
  if (path == "/api/render") {
    if (r.method != "POST") return done(error_response(proto::ErrorCode::bad_request, "use POST for /api/render"));
    if (auto refusal = draining_refusal()) return done(std::move(*refusal));
    return http_render(r, done);
  }
  if (path == "/api/pick") {
    if (r.method != "POST") return done(error_response(proto::ErrorCode::bad_request, "use POST for /api/pick"));
    if (auto refusal = draining_refusal()) return done(std::move(*refusal));
    http_pick(r, done);
    return {};
  }
  if (api) return done(error_response(proto::ErrorCode::bad_request, "no such endpoint: " + path));
  if (r.method != "GET" && r.method != "HEAD") {
    HttpResponse resp = error_response(proto::ErrorCode::bad_request, "static files answer GET and HEAD only");
    resp.status = 405;
    return done(std::move(resp));
  }
  // Private static files: the page's first request carries ?token=; the cookie set with it lets the browser
  // fetch the scripts and styles the page names (HttpOnly: page scripts never see it; Strict: no other site's).
  const bool private_static = config_.private_static;  // the constructor refused it without a token
  if (private_static)
    if (auto refusal = check_token(r, /*accept_cookie=*/true)) return done(std::move(*refusal));
  auto file = resolve_static_path(config_.web_root, r.target);
  if (!file) {
    HttpResponse resp = json_response(404, proto::http_error_json(proto::ErrorCode::bad_request, "not found: " + path));
    return done(std::move(resp));
  }
  std::ifstream in(*file, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  HttpResponse resp;
  resp.content_type = content_type_for(*file);
  resp.body = ss.str();
  resp.headers.emplace_back("Cache-Control", "no-cache");
  resp.headers.emplace_back("X-Content-Type-Options", "nosniff");
  if (private_static && query_param(r.target, "token"))
    resp.headers.emplace_back("Set-Cookie", std::string(kTokenCookie) + "=" + config_.token +
                                                "; Path=/; HttpOnly; SameSite=Strict");
  return done(std::move(resp));
}

Abandon Service::http_render(const HttpRequest& r, Respond respond) {
  proto::RenderRequest req;
  try {
    const auto url_dataset = query_param(r.target, "dataset");
    req = proto::parse_render_body(r.body, http_limits(), url_dataset.has_value());
    req.quality = proto::Quality::still;  // scripts always get full quality
    merge_url_dataset(url_dataset, req);
    resolve_dataset(req, {});
  } catch (const proto::ProtocolError& e) {
    metrics_.error(proto::to_string(e.code));
    respond(error_response(e.code, e.what(), e.field));
    return {};
  }
  // Fair share: every HTTP render of one client takes its turns in one share of the round robin, and a client
  // holds at most --max-sessions-per-client sessions and renders at once.
  const std::string client = client_key(r);
  if (!take_client_slot(client)) {
    metrics_.error("busy");
    respond(client_limit_refusal("wait for one"));
    return {};
  }
  // The slot goes back once: when the answer is made, or when the client went away first. A drain waits for
  // every render so counted.
  http_renders_.fetch_add(1);
  auto slot_held = std::make_shared<std::atomic<bool>>(true);
  auto release = [this, client, slot_held] {
    if (slot_held->exchange(false)) {
      give_client_slot(client);
      http_renders_.fetch_sub(1);
    }
  };
  // A one-shot scheduler session: it ends with its answer, or when the client goes away (Abandon).
  auto key = std::make_shared<std::uint64_t>(0);
  auto sched = scheduler_.get();
  const bool depth = req.output == proto::Output::depth;
  Metrics* metrics = &metrics_;
  SessionOptions share;
  share.share = "http " + client;
  *key = scheduler_->open_session(
      [respond, key, sched, depth, metrics, release](RenderOutcome&& out) {
        HttpResponse resp;
        if (!out.ok) {
          metrics->error(proto::to_string(out.code));
          resp = error_response(out.code, out.message, out.field);
        } else if (depth) {
          resp.content_type = "application/x-npy";
          resp.body = npy_float32(out.depth, out.header.height, out.header.width);
          add_frame_headers(resp, out.header);
        } else {
          resp.content_type = "image/jpeg";
          resp.body.assign(reinterpret_cast<const char*>(out.jpeg.data()), out.jpeg.size());
          add_frame_headers(resp, out.header);
        }
        if (out.ok) metrics->frame_sent(proto::to_string(out.header.quality));
        respond(std::move(resp));
        release();  // after the answer is handed to the connection, so that a drain waits for it
        sched->post_cpu_task([sched, key] { sched->close_session(*key); });
      },
      share);
  const std::uint64_t k = *key;
  Abandon abandon = [sched, k, release] {
    log::http()->debug("render abandoned: the client of scheduler session {} went away", k);
    sched->close_session(k);  // cancels the frame on the device within one row of packets
    release();
  };
  const std::string dataset = req.dataset;
  const int degree = req.degree;
  RenderJob job;
  try {
    request_trees(req, job, [sched] { sched->notify(); });
  } catch (const proto::ProtocolError& e) {
    scheduler_->close_session(k);
    release();
    respond(error_response(e.code, e.what(), e.field));
    return {};
  }
  // Isovalue default: the dataset's suggestion, known once its volume is loaded (the tree build loads it).
  if (req.frame.isos.empty()) {
    TreeFuture tf = job.tree;
    TreeFuture second = job.second_tree;  // the scheduler waits for it too
    registry_->tree(dataset, degree, [this, k, req, tf, second, dataset]() mutable {
      add_suggested_isovalue(req);
      RenderJob j;
      j.request = std::move(req);
      j.tree = tf;
      j.second_tree = second;
      scheduler_->submit(k, std::move(j));
    });
    return abandon;
  }
  job.request = std::move(req);
  scheduler_->submit(k, std::move(job));
  return abandon;
}

void Service::merge_url_dataset(const std::optional<std::string>& url, proto::RenderRequest& body) {
  if (!url || url->empty()) return;
  if (body.dataset.empty()) body.dataset = *url;
  else if (body.dataset != *url)
    throw proto::ProtocolError(proto::ErrorCode::bad_request, "dataset",
                               "the URL names dataset '" + url->substr(0, 100) + "' and the body '" +
                                   body.dataset.substr(0, 100) + "': name one, or the same in both",
                               body.id);
}

HttpResponse Service::admin_drain(const HttpRequest& r) {
  if (config_.admin_token.empty())
    return error_response(proto::ErrorCode::forbidden, "the admin API is off (start the server with --admin-token-file)");
  // The admin token as a bearer only: a query string lands in access logs.
  const std::string key = throttle_key(client_of(r));
  if (const int wait_s = admin_throttle_.blocked_for(key); wait_s > 0) {
    return throttled_response("admin tokens", wait_s);
  }
  const TokenSeen seen = bearer_seen(r, config_.admin_token);
  if (seen != TokenSeen::right) {
    // As for the user token: only a token that was tried counts against the address.
    if (seen == TokenSeen::wrong) admin_throttle_.failed(key);
    metrics_.error("unauthorized");
    return error_response(proto::ErrorCode::unauthorized, "POST /api/admin/drain needs the admin token "
                                                          "(--admin-token-file) as Authorization: Bearer");
  }
  drain("POST /api/admin/drain from " + client_of(r));
  HttpResponse resp = json_response(202, proto::health_json(server_info(), health()));
  return resp;
}

void Service::http_pick(const HttpRequest& r, Respond respond) {
  proto::HttpPick pick;
  try {
    const auto url_dataset = query_param(r.target, "dataset");
    pick = proto::parse_pick_body(r.body, http_limits(), url_dataset.has_value());
    merge_url_dataset(url_dataset, pick.render);
    resolve_dataset(pick.render, {});
  } catch (const proto::ProtocolError& e) {
    metrics_.error(proto::to_string(e.code));
    return respond(error_response(e.code, e.what(), e.field));
  }
  // Both trees first (the futures the pick reads), then one callback per tree: the pick is posted once the last
  // of them is ready, whichever that is.
  RenderJob trees;
  try {
    request_trees(pick.render, trees, {});
  } catch (const proto::ProtocolError& e) {
    return respond(error_response(e.code, e.what(), e.field));
  }
  TreeFuture tf = trees.tree, second = trees.second_tree;
  auto sched = scheduler_.get();
  auto post = [this, sched, tf, second, pick, respond]() mutable {
    const bool posted = sched->post_pick([this, tf, second, pick, respond]() mutable {
      if (second.valid()) {
        try {
          pick.render.frame.second_tree = second.get();
        } catch (const DatasetLoadError& e) {
          return respond(error_response(proto::ErrorCode::bad_request, e.what(), "second_dataset"));
        } catch (const std::exception& e) {
          return respond(error_response(proto::ErrorCode::internal, e.what(), "second_dataset"));
        }
      }
      try {
        TreePtr tree = tf.get();
        if (pick.render.frame.isos.empty()) add_suggested_isovalue(pick.render);
        const PickHit h = pick_pixel(*tree, pick.render.frame, pick.x, pick.y);
        respond(json_response(200, proto::pick_json(to_pick_result(h, pick.render.id))));
      } catch (const std::invalid_argument& e) {
        // validate_request's refusal names its field (the parser checked x and y against the size already).
        respond(error_response(proto::ErrorCode::bad_request, e.what(), proto::validation_field(e.what())));
      } catch (const DatasetLoadError& e) {
        respond(error_response(proto::ErrorCode::bad_request, e.what(), "dataset"));
      } catch (const std::exception& e) {
        respond(error_response(proto::ErrorCode::internal, e.what()));
      }
    });
    if (!posted)
      respond(error_response(proto::ErrorCode::busy, "too many picks are waiting (" +
                                                         std::to_string(RenderScheduler::kMaxPendingPicks) + "); retry"));
  };
  auto left = std::make_shared<std::atomic<int>>(second.valid() ? 2 : 1);
  auto when_ready = [left, post]() mutable {
    if (left->fetch_sub(1) == 1) post();
  };
  try {
    registry_->tree(pick.render.dataset, pick.render.degree, when_ready);
    if (second.valid()) registry_->tree(pick.render.second_dataset, pick.render.degree, when_ready);
  } catch (const std::exception& e) {
    // Stopped between the two calls (shutting down): the count never reaches 0, so this is the only answer.
    return respond(error_response(proto::ErrorCode::internal, e.what()));
  }
}

}  // namespace iso::server
