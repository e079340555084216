// HTTP routing, authentication and the registry/scheduler plumbing of the service (no Beast here).
#include "iso/server/service.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "iso/cpu_renderer.h"
#include "iso/pick.h"
#include "iso/cuda/cuda_backend.h"
#include "iso/server/browser_guard.h"
#include "iso/server/static_files.h"
#include "iso/thread_pool.h"
#include "logging.h"

#ifndef ISOWAVE_VERSION
#define ISOWAVE_VERSION "0.0.0"
#endif
#ifndef ISOWAVE_WEB_ROOT
#define ISOWAVE_WEB_ROOT "web"
#endif

namespace iso::server {
namespace {

HttpResponse json_response(int status, std::string body) {
  HttpResponse r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

HttpResponse error_response(proto::ErrorCode code, const std::string& message, const std::string& field = {}) {
  return json_response(proto::http_status(code), proto::http_error_json(code, message, field));
}

std::string target_path(std::string_view target) {
  const auto q = target.find('?');
  return std::string(target.substr(0, q));
}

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

/// cpu; cuda (a usable device or a clear error); auto (cuda when there is a device, else cpu with a warning).
std::unique_ptr<Backend> make_backend(const ServerConfig& c, ThreadPool* pool) {
  if (c.backend == "cpu") return std::make_unique<CpuRenderer>(pool);
  if (c.backend != "auto" && c.backend != "cuda")
    throw std::invalid_argument("--backend '" + c.backend + "': use auto, cpu or cuda");
  const cuda::DeviceInfo gpu = cuda::probe_device();
  std::string why = gpu.why;
  if (gpu.available) {
    try {
      cuda::CudaOptions o;
      o.memory_budget = c.gpu_memory_budget;
      return cuda::make_cuda_backend(o);
    } catch (const std::exception& e) {  // a device that is there but cannot be set up (memory, a broken driver)
      why = e.what();
    }
  }
  if (c.backend == "cuda") throw std::invalid_argument("--backend cuda: " + why);
  log::http()->warn("backend auto: {}; rendering on the CPU", why);
  return std::make_unique<CpuRenderer>(pool);
}

}  // namespace

bool constant_time_equal(std::string_view a, std::string_view b) {
  // Every byte of the longer string is looked at whatever the contents; only the lengths leak.
  const std::size_t n = std::max(a.size(), b.size());
  unsigned diff = a.size() == b.size() ? 0u : 1u;
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= static_cast<unsigned>(x ^ y);
  }
  return diff == 0;
}

std::optional<std::string> query_param(std::string_view target, std::string_view key) {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return std::nullopt;
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    std::string_view pair = rest.substr(0, amp);
    const auto eq = pair.find('=');
    if (pair.substr(0, eq) == key) {
      std::string value(eq == std::string_view::npos ? "" : pair.substr(eq + 1));
      std::replace(value.begin(), value.end(), '+', ' ');
      return percent_decode(value);
    }
    if (amp == std::string_view::npos) break;
    rest = rest.substr(amp + 1);
  }
  return std::nullopt;
}

std::string npy_float32(const std::vector<float>& data, int height, int width) {
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + std::to_string(height) + ", " +
                       std::to_string(width) + "), }";
  // Magic, version 1.0, header padded with spaces to a multiple of 64 bytes including the newline.
  const std::size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header += '\n';
  std::string out = "\x93NUMPY";
  out += '\x01';
  out += '\x00';
  const auto len = static_cast<std::uint16_t>(header.size());
  out += static_cast<char>(len & 0xff);
  out += static_cast<char>(len >> 8);
  out += header;
  out.append(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(float));
  return out;
}

Service::Service(ServerConfig config)
    : config_(std::move(config)),
      auth_throttle_(config_.max_auth_failures, std::chrono::seconds(60)) {
  log::set_level(config_.log_level);
  if (config_.private_static && config_.token.empty())
    throw std::invalid_argument("--private-static needs a token (--token or --token-file)");
  // The page's cookie carries the token as it is: only characters a cookie value may hold.
  if (config_.private_static &&
      std::any_of(config_.token.begin(), config_.token.end(),
                  [](char c) { return c <= ' ' || c >= 127 || c == ';' || c == ',' || c == '"' || c == '\\'; }))
    throw std::invalid_argument("--private-static: the token must be printable ASCII without spaces, ';', ',', '\"' or '\\'");
  if (config_.web_root.empty()) config_.web_root = ISOWAVE_WEB_ROOT;
  for (const auto& p : config_.trusted_proxies) {
    auto net = parse_network(p);
    if (!net) throw std::invalid_argument("--trusted-proxy '" + p + "' is neither an address nor a CIDR (10.0.0.0/8)");
    trusted_proxies_.push_back(*net);
  }
  std::vector<DatasetSpec> specs = config_.datasets;
  if (!config_.data_dir.empty()) {
    for (auto& s : scan_data_dir(config_.data_dir)) {
      const bool taken = std::any_of(specs.begin(), specs.end(), [&](const DatasetSpec& d) { return d.name == s.name; });
      if (!taken) specs.push_back(std::move(s));
    }
  }
  if (specs.empty()) specs.push_back(default_dataset());
  // One pool for the backend: frames use every thread, one frame at a time (cpu_renderer.h).
  if (config_.threads < 0) throw std::invalid_argument("--threads must be 0 (all cores) or more");
  if (config_.threads > 0) pool_ = std::make_unique<ThreadPool>(static_cast<unsigned>(config_.threads));
  backend_ = make_backend(config_, pool_ ? pool_.get() : &ThreadPool::global());
  registry_ = std::make_unique<DatasetRegistry>(specs, config_.memory_budget);
  SchedulerOptions so;
  so.encoder_threads = config_.encoder_threads;
  so.interactive_budget_ms = config_.interactive_budget_ms;
  so.still_delay_ms = config_.still_delay_ms;
  so.interactive_jpeg_quality = config_.interactive_jpeg_quality;
  so.min_interactive_ratio = config_.min_interactive_ratio;
  so.max_frame_cost = config_.max_frame_cost;
  so.max_frame_ms = config_.max_frame_ms;
  scheduler_ = std::make_unique<RenderScheduler>(*backend_, metrics_, so);
  for (const auto& s : specs) {
    log::http()->info("dataset: {} = {}", s.name, s.path);
    for (int d : s.preload_degrees) registry_->tree(s.name, d, [this] { scheduler_->notify(); });
  }
  log::http()->info("backend: {}", backend_->device());
}

Service::~Service() { shutdown(); }

void Service::shutdown() {
  std::vector<std::weak_ptr<ClientConnection>> conns;
  {
    std::lock_guard<std::mutex> lock(connections_mutex_);
    if (shut_down_) return;
    shut_down_ = true;
    conns.swap(connections_);
  }
  scheduler_->stop();
  for (auto& w : conns)
    if (auto c = w.lock()) c->close(1001, "server shutting down");
}

std::string Service::version() const { return ISOWAVE_VERSION; }

double Service::uptime_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
}

proto::ServerInfo Service::server_info() const {
  proto::ServerInfo info;
  info.version = version();
  info.backends = {backend_->device()};
  info.limits = limits();
  info.interactive_budget_ms = config_.interactive_budget_ms;
  info.still_delay_ms = config_.still_delay_ms;
  return info;
}

std::string Service::hello(std::int64_t id) const { return proto::hello_json(server_info(), id); }

proto::PickResult Service::to_pick_result(const PickHit& h, std::int64_t id) {
  proto::PickResult p;
  p.id = id;
  p.hit = h.hit;
  p.world = h.world;
  p.voxel = h.voxel;
  p.value = h.value;
  p.normal = h.normal;
  p.surface = h.surface;
  p.depth = h.depth;
  p.level = h.level;
  return p;
}

proto::Limits Service::limits() const {
  proto::Limits l;
  l.max_message_bytes = config_.max_message_bytes;
  return l;
}

proto::Limits Service::http_limits() const {
  proto::Limits l = limits();
  l.max_message_bytes = config_.max_body_bytes;  // a body is one message; Beast refused larger ones already
  return l;
}

namespace {
constexpr const char* kTokenCookie = "isowave_token";

/// The value of cookie `name` in a Cookie header ("a=1; isowave_token=x").
std::optional<std::string> cookie_value(const std::map<std::string, std::string>& headers, std::string_view name) {
  auto it = headers.find("cookie");
  if (it == headers.end()) return std::nullopt;
  std::string_view rest = it->second;
  while (!rest.empty()) {
    const auto semi = rest.find(';');
    std::string_view item = rest.substr(0, semi);
    rest = semi == std::string_view::npos ? std::string_view() : rest.substr(semi + 1);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    const auto eq = item.find('=');
    if (eq != std::string_view::npos && item.substr(0, eq) == name) return std::string(item.substr(eq + 1));
  }
  return std::nullopt;
}
}  // namespace

std::string Service::client_of(const HttpRequest& r) const {
  const auto xff = r.headers.find("x-forwarded-for");
  return client_address(r.remote_address, xff == r.headers.end() ? std::string_view() : std::string_view(xff->second),
                        trusted_proxies_);
}

bool Service::token_matches(const HttpRequest& r, bool accept_cookie) const {
  auto it = r.headers.find("authorization");
  if (it != r.headers.end()) {
    const std::string prefix = "Bearer ";
    if (it->second.compare(0, prefix.size(), prefix) == 0 &&
        constant_time_equal(std::string_view(it->second).substr(prefix.size()), config_.token))
      return true;
  }
  if (auto q = query_param(r.target, "token"); q && constant_time_equal(*q, config_.token)) return true;
  if (accept_cookie)
    if (auto c = cookie_value(r.headers, kTokenCookie); c && constant_time_equal(*c, config_.token)) return true;
  return false;
}

std::optional<HttpResponse> Service::check_token(const HttpRequest& r, bool accept_cookie) {
  if (config_.token.empty()) return std::nullopt;
  // A throttled address is refused before its token is looked at: guessing gets no answer either way.
  const std::string client = client_of(r);
  const std::string key = throttle_key(client);
  if (const int wait_s = auth_throttle_.blocked_for(key); wait_s > 0) {
    metrics_.error("busy");
    HttpResponse resp = error_response(
        proto::ErrorCode::busy, "too many wrong tokens from this address; retry in " + std::to_string(wait_s) + " s");
    resp.headers.emplace_back("Retry-After", std::to_string(wait_s));
    return resp;
  }
  if (token_matches(r, accept_cookie)) return std::nullopt;
  metrics_.error("unauthorized");
  // Only a token that was tried counts against the address: a request with none (a page opened without its
  // ?token=, a script that forgot it) guesses nothing, and must not lock out the right token after it.
  const bool tried = r.headers.count("authorization") || query_param(r.target, "token") ||
                     (accept_cookie && cookie_value(r.headers, kTokenCookie));
  if (tried) auth_throttle_.failed(key);
  log::http()->info("unauthorized: {} {} from {} ({})", r.method, target_path(r.target), client,
                    tried ? "a wrong token" : "no token");
  return error_response(proto::ErrorCode::unauthorized,
                        tried ? "the token is wrong (--token of the server; Authorization: Bearer or ?token=)"
                              : "a token is needed: Authorization: Bearer T or ?token=T (the server's --token)");
}

proto::DatasetInfo Service::to_info(const DatasetSummary& s) {
  proto::DatasetInfo d;
  d.name = s.name;
  d.source = s.source;
  d.loaded = s.loaded;
  d.error = s.error;
  d.dims = s.dims;
  d.spacing = s.spacing;
  d.value_range = s.value_range;
  d.histogram = s.histogram;
  d.suggested_isovalue = s.suggested_isovalue;
  d.degrees_built = s.degrees_built;
  d.levels = s.levels;
  return d;
}

void Service::resolve_dataset(proto::RenderRequest& r, const std::string& default_dataset) {
  if (r.dataset.empty()) r.dataset = default_dataset;
  if (r.dataset.empty())
    throw proto::ProtocolError(proto::ErrorCode::bad_request, "dataset", "no dataset named (and no default)", r.id);
  if (!registry_->contains(r.dataset))
    throw proto::ProtocolError(proto::ErrorCode::unknown_dataset, "dataset", unknown_dataset_message(r.dataset), r.id);
}

std::string Service::unknown_dataset_message(const std::string& name) const {
  const auto names = registry_->names();
  std::string list;
  for (std::size_t i = 0; i < names.size() && i < 20; ++i) list += (i ? ", " : "") + names[i];
  if (names.size() > 20) list += ", … (" + std::to_string(names.size()) + " in all: GET /api/datasets)";
  return "unknown dataset '" + name.substr(0, 100) + "' (served: " + (list.empty() ? "none" : list) + ")";
}

void Service::add_suggested_isovalue(proto::RenderRequest& r) const {
  for (const auto& s : registry_->describe_now())
    if (s.name == r.dataset && s.loaded) r.frame.isos.push_back(IsoSurface{s.suggested_isovalue, {0.9, 0.9, 0.9}, 1.0});
}

void Service::register_connection(const std::shared_ptr<ClientConnection>& c) {
  std::lock_guard<std::mutex> lock(connections_mutex_);
  connections_.erase(std::remove_if(connections_.begin(), connections_.end(), [](const auto& w) { return w.expired(); }),
                     connections_.end());
  connections_.push_back(c);
}

std::optional<HttpResponse> Service::check_host(const HttpRequest& r) {
  const auto h = r.headers.find("host");
  const std::string host = h == r.headers.end() ? std::string() : h->second;
  if (host_allowed(host, config_.listen_host, config_.allow_hosts)) return std::nullopt;
  metrics_.error("forbidden");
  log::http()->info("forbidden: {} {} from {}: Host '{}' is not this server's", r.method, target_path(r.target),
                    r.remote_address, host.substr(0, 100));
  return error_response(proto::ErrorCode::forbidden, "Host '" + host.substr(0, 100) + "' is not this server's (a "
                        "name it answers to must be given with --allow-host)");
}

std::optional<HttpResponse> Service::check_origin(const HttpRequest& r) {
  // Browsers send Origin on every WebSocket upgrade and on cross-site and non-GET fetches: a page of another
  // site must not drive this server with the user's token or cookie. Scripts send none.
  const auto o = r.headers.find("origin");
  if (o == r.headers.end()) return std::nullopt;
  const auto h = r.headers.find("host");
  if (origin_allowed(o->second, h == r.headers.end() ? std::string_view() : std::string_view(h->second),
                     config_.allow_origins))
    return std::nullopt;
  metrics_.error("forbidden");
  log::http()->info("forbidden: {} {} from {}: Origin '{}'", r.method, target_path(r.target), r.remote_address,
                    o->second.substr(0, 100));
  return error_response(proto::ErrorCode::forbidden,
                        "origin '" + o->second.substr(0, 100) + "' is not allowed (--allow-origin names others)");
}

std::optional<HttpResponse> Service::check_upgrade(const HttpRequest& r, const std::string& /*host*/) {
  if (auto refusal = check_host(r)) return refusal;
  if (auto refusal = check_origin(r)) return refusal;
  if (auto refusal = check_token(r)) return refusal;
  if (auto ds = query_param(r.target, "dataset"); ds && !ds->empty() && !registry_->contains(*ds))
    return error_response(proto::ErrorCode::unknown_dataset, unknown_dataset_message(*ds), "dataset");
  // Last, so that nothing after it can refuse the upgrade and leave its slot taken.
  if (!take_session_slot())
    return json_response(503, proto::http_error_json(proto::ErrorCode::busy, "the server has its maximum of " +
                                                                                  std::to_string(config_.max_sessions) + " sessions"));
  return std::nullopt;
}

bool Service::take_session_slot() {
  // Taken when the upgrade is allowed, not when the session opens after the handshake: a burst of upgrades that
  // all pass the check before any handshake ends must not exceed --max-sessions.
  int used = session_slots_.load();
  do {
    if (used >= config_.max_sessions) return false;
  } while (!session_slots_.compare_exchange_weak(used, used + 1));
  return true;
}

void Service::give_session_slot() { session_slots_.fetch_sub(1); }

std::shared_ptr<WsSession> Service::open_ws(const HttpRequest& r, std::weak_ptr<ClientConnection> connection) {
  std::string dataset;
  if (auto ds = query_param(r.target, "dataset"); ds && !ds->empty()) dataset = *ds;
  else {
    const auto names = registry_->names();
    if (names.size() >= 1) dataset = config_.datasets.empty() ? names.front() : config_.datasets.front().name;
  }
  if (auto c = connection.lock()) register_connection(c);
  auto s = std::make_shared<WsSession>(*this, std::move(connection), dataset);
  s->start();
  return s;
}

void Service::handle_http(HttpRequest r, Respond respond) {
  const std::string path = target_path(r.target);
  auto done = [this, respond, method = r.method, path, from = r.remote_address](HttpResponse&& resp) {
    metrics_.http_request(resp.status);
    metrics_.bytes_sent(resp.body.size());
    // One line per error answered (the body says what; client text is cut short).
    if (resp.status >= 400)
      log::http()->info("{} {} from {}: {} {}", method, path.substr(0, 200), from, resp.status,
                        resp.content_type == "application/json" ? resp.body.substr(0, 300) : std::string());
    respond(std::move(resp));
  };
  if (path == "/api/health") {
    return done(json_response(200, proto::health_json(server_info(), registry_->names().size(), uptime_s())));
  }
  // Browsers first (browser_guard.h): a rebound name or another site's page gets nothing, and is not counted
  // against the address as a wrong token would be.
  if (auto refusal = check_host(r)) return done(std::move(*refusal));
  const bool api = path.rfind("/api/", 0) == 0 || path == "/metrics";
  if (api) {
    if (auto refusal = check_origin(r)) return done(std::move(*refusal));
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
    if (r.method != "GET") return done(error_response(proto::ErrorCode::bad_request, "use GET for /api/datasets"));
    registry_->describe_async([done](std::vector<DatasetSummary> all) {
      std::vector<proto::DatasetInfo> infos;
      for (const auto& s : all) infos.push_back(to_info(s));
      done(json_response(200, proto::datasets_json(infos, std::nullopt)));
    });
    return;
  }
  if (path == "/api/render") {
    if (r.method != "POST") return done(error_response(proto::ErrorCode::bad_request, "use POST for /api/render"));
    return http_render(r, done);
  }
  if (path == "/api/pick") {
    if (r.method != "POST") return done(error_response(proto::ErrorCode::bad_request, "use POST for /api/pick"));
    return http_pick(r, done);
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
  done(std::move(resp));
}

void Service::http_render(const HttpRequest& r, Respond respond) {
  proto::RenderRequest req;
  try {
    req = proto::parse_render_body(r.body, http_limits());
    req.quality = proto::Quality::still;  // scripts always get full quality
    resolve_dataset(req, {});
  } catch (const proto::ProtocolError& e) {
    metrics_.error(proto::to_string(e.code));
    return respond(error_response(e.code, e.what(), e.field));
  }
  // A one-shot scheduler session: scripts take their turn in the same round robin as the browsers.
  auto key = std::make_shared<std::uint64_t>(0);
  auto sched = scheduler_.get();
  const bool depth = req.output == proto::Output::depth;
  *key = scheduler_->open_session([respond, key, sched, depth](RenderOutcome&& out) {
    HttpResponse resp;
    if (!out.ok) {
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
    respond(std::move(resp));
    sched->post_cpu_task([sched, key] { sched->close_session(*key); });
  });
  const std::string dataset = req.dataset;
  const int degree = req.degree;
  const std::uint64_t k = *key;
  RenderJob job;
  try {
    job.tree = registry_->tree(dataset, degree, [sched] { sched->notify(); });
  } catch (const std::exception& e) {
    scheduler_->close_session(k);
    return respond(error_response(proto::ErrorCode::bad_request, e.what(), "degree"));
  }
  // Isovalue default: the dataset's suggestion, known once its volume is loaded (the tree build loads it).
  if (req.frame.isos.empty()) {
    TreeFuture tf = job.tree;
    registry_->tree(dataset, degree, [this, k, req, tf, dataset]() mutable {
      add_suggested_isovalue(req);
      RenderJob j;
      j.request = std::move(req);
      j.tree = tf;
      scheduler_->submit(k, std::move(j));
    });
    return;
  }
  job.request = std::move(req);
  scheduler_->submit(k, std::move(job));
}

void Service::http_pick(const HttpRequest& r, Respond respond) {
  proto::HttpPick pick;
  try {
    pick = proto::parse_pick_body(r.body, http_limits());
    resolve_dataset(pick.render, {});
  } catch (const proto::ProtocolError& e) {
    metrics_.error(proto::to_string(e.code));
    return respond(error_response(e.code, e.what(), e.field));
  }
  TreeFuture tf;
  try {
    tf = registry_->tree(pick.render.dataset, pick.render.degree);
  } catch (const std::exception& e) {
    return respond(error_response(proto::ErrorCode::bad_request, e.what(), "degree"));
  }
  auto sched = scheduler_.get();
  registry_->tree(pick.render.dataset, pick.render.degree, [this, sched, tf, pick, respond]() mutable {
    const bool posted = sched->post_pick([this, tf, pick, respond]() mutable {
      try {
        TreePtr tree = tf.get();
        if (pick.render.frame.isos.empty()) add_suggested_isovalue(pick.render);
        const PickHit h = pick_pixel(*tree, pick.render.frame, pick.x, pick.y);
        respond(json_response(200, proto::pick_json(to_pick_result(h, pick.render.id))));
      } catch (const std::invalid_argument& e) {
        respond(error_response(proto::ErrorCode::bad_request, e.what()));
      } catch (const std::exception& e) {
        respond(error_response(proto::ErrorCode::internal, e.what()));
      }
    });
    if (!posted)
      respond(error_response(proto::ErrorCode::busy, "too many picks are waiting (" +
                                                         std::to_string(RenderScheduler::kMaxPendingPicks) + "); retry"));
  });
}

}  // namespace iso::server
