// The service: its construction (backend, registry, scheduler), WebSocket sessions and their slots, the dataset
// plumbing. The HTTP routes are in service_http.cpp, authentication and the browser rules in service_access.cpp;
// no Beast here.
#include "iso/server/service.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>
#include <stdexcept>

#include "iso/cpu_renderer.h"
#include "iso/pick.h"
#include "iso/server/static_files.h"
#include "iso/cuda/cuda_backend.h"
#include "iso/thread_pool.h"
#include "logging.h"
#include "service_detail.h"

#ifndef ISOWAVE_VERSION
#define ISOWAVE_VERSION "0.0.0"
#endif
#ifndef ISOWAVE_WEB_ROOT
#define ISOWAVE_WEB_ROOT "web"
#endif

namespace iso::server {
using namespace detail;
namespace {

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

/// --instance, else the host name (a pod's name under a StatefulSet), else "isowave".
std::string instance_name(const std::string& configured) {
  if (!configured.empty()) return configured.substr(0, 100);
  char host[256] = {};
  if (::gethostname(host, sizeof(host) - 1) == 0 && host[0] != '\0') return host;
  return "isowave";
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
      auth_throttle_(config_.max_auth_failures, std::chrono::seconds(60)),
      admin_throttle_(config_.max_auth_failures, std::chrono::seconds(60)),
      upload_throttle_(config_.max_auth_failures, std::chrono::seconds(60)) {
  log::set_level(config_.log_level);
  if (config_.allow_upload) {
    if (config_.data_dir.empty())
      throw std::invalid_argument("--allow-upload needs --data-dir (uploads are stored there)");
    if (config_.upload_token.empty())
      throw std::invalid_argument("--allow-upload needs --upload-token-file (the token an upload must carry)");
    if (config_.upload_token == config_.token || config_.upload_token == config_.admin_token)
      throw std::invalid_argument("--upload-token-file: the upload token must differ from --token and the admin token");
    if (config_.max_uploads < 1) throw std::invalid_argument("--max-uploads must be 1 or more");
    if (config_.max_upload_bytes < 1024) throw std::invalid_argument("--max-upload-bytes must be at least 1 KiB");
    const auto probe = config_.data_dir + "/.upload-probe-" + std::to_string(::getpid());
    if (FILE* f = std::fopen(probe.c_str(), "wb")) {
      std::fclose(f);
      std::remove(probe.c_str());
    } else {
      throw std::invalid_argument("--allow-upload: cannot write into --data-dir '" + config_.data_dir + "'");
    }
  }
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
  // Every configured path is checked now: one line for each that cannot be served and why. Those stay listed
  // (with their error once a client asks), the server starts with the rest.
  std::set<std::string> unusable;
  for (const auto& s : specs)
    if (auto why = check_dataset(s)) {
      log::http()->warn("dataset unusable: {}: {}", s.name, *why);
      unusable.insert(s.name);
    }
  if (!config_.data_dir.empty()) {
    std::vector<std::string> problems;
    auto found = scan_data_dir(config_.data_dir, &problems);
    for (const auto& p : problems) log::http()->warn("data dir: left out {}", p);
    for (auto& s : found) {
      const bool taken = std::any_of(specs.begin(), specs.end(), [&](const DatasetSpec& d) { return d.name == s.name; });
      if (!taken) specs.push_back(std::move(s));
    }
  }
  if (specs.empty()) specs.push_back(default_dataset());
  // One pool for the backend: frames use every thread, one frame at a time (cpu_renderer.h).
  if (config_.threads < 0) throw std::invalid_argument("--threads must be 0 (all cores) or more");
  if (config_.threads > 0) pool_ = std::make_unique<ThreadPool>(static_cast<unsigned>(config_.threads));
  backend_ = make_backend(config_, pool_ ? pool_.get() : &ThreadPool::global());
  RegistryOptions ro;
  ro.failure_backoff = std::chrono::milliseconds(static_cast<long long>(std::max(0.0, config_.failure_backoff_s) * 1e3));
  ro.on_build = [this](const std::string& dataset, bool cold, bool ok) { metrics_.tree_build(dataset, cold, ok); };
  registry_ = std::make_unique<DatasetRegistry>(specs, config_.memory_budget, ro);
  SchedulerOptions so;
  so.encoder_threads = config_.encoder_threads;
  so.interactive_budget_ms = config_.interactive_budget_ms;
  so.still_delay_ms = config_.still_delay_ms;
  so.interactive_jpeg_quality = config_.interactive_jpeg_quality;
  so.min_interactive_ratio = config_.min_interactive_ratio;
  so.pace_detail = config_.pace_detail;
  so.max_frame_cost = config_.max_frame_cost;
  so.max_frame_ms = config_.max_frame_ms;
  so.slice_ms = config_.slice_ms;
  instance_ = instance_name(config_.instance);
  so.instance = instance_;
  scheduler_ = std::make_unique<RenderScheduler>(*backend_, metrics_, so);
  for (const auto& s : specs) {
    log::http()->info("dataset: {} = {}{}", s.name, s.path, s.load.series ? " series " + *s.load.series : std::string());
    if (unusable.count(s.name)) continue;  // no preload of what cannot load
    for (int d : s.preload_degrees) {
      // Counted, not kept: a future held here would keep its tree alive after an eviction.
      preloads_pending_.fetch_add(1);
      registry_->tree(s.name, d, [this] {
        preloads_pending_.fetch_sub(1);
        scheduler_->notify();
      });
    }
  }
  log::http()->info("backend: {}; instance: {}", backend_->device(), instance_);
  if (config_.allow_upload) {
    // Uploads a crashed server left half-written (".upload-…" files are never datasets): removed once they are an
    // hour old, so an upload of another server sharing the folder is left alone.
    std::error_code ec;
    int swept = 0;
    for (const auto& entry : std::filesystem::directory_iterator(config_.data_dir, ec)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind(".upload-", 0) != 0 || !entry.is_regular_file(ec)) continue;
      const auto age = std::filesystem::file_time_type::clock::now() - entry.last_write_time(ec);
      if (!ec && age > std::chrono::hours(1) && std::filesystem::remove(entry.path(), ec)) ++swept;
    }
    if (swept > 0) log::http()->warn("uploads: removed {} unfinished upload file(s) left by an earlier run", swept);
    upload_thread_ = std::thread([this] { upload_worker_loop(); });
    log::http()->info("uploads: on, into {} (at most {} bytes, {} at once)", config_.data_dir, config_.max_upload_bytes,
                      config_.max_uploads);
  }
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
  // Staged, each stage before what it calls is gone (the listener already stopped accepting): the registry's
  // build is cancelled and its waiters dropped (they call the scheduler), then the scheduler cancels the frames,
  // joins its threads and drops its sessions (they hold connections), then every WebSocket gets 1001; the caller
  // stops the io_context after a short drain, and destroys this before it.
  // Uploads waiting to load are dropped (their tickets remove their files); one loading ends first.
  std::deque<std::function<void()>> uploads;
  {
    std::lock_guard<std::mutex> lock(uploads_mutex_);
    upload_stop_ = true;
    uploads.swap(upload_jobs_);
  }
  upload_cv_.notify_all();
  uploads.clear();
  if (upload_thread_.joinable()) upload_thread_.join();
  log::http()->info("shutdown: cancelling builds");
  registry_->stop();
  log::http()->info("shutdown: stopping the scheduler");
  scheduler_->stop();
  log::http()->info("shutdown: closing {} connections", conns.size());
  for (auto& w : conns)
    if (auto c = w.lock()) c->close(1001, "server shutting down");
}

void Service::drain(const std::string& why) {
  if (draining_) return;
  // The start time before the flag: drained() reads it once the flag is seen (a second caller racing this one
  // writes about the same time, and returns at the exchange).
  drain_started_ns_ = std::chrono::steady_clock::now().time_since_epoch().count();
  if (draining_.exchange(true)) return;
  metrics_.drain();
  std::vector<std::weak_ptr<ClientConnection>> conns;
  {
    std::lock_guard<std::mutex> lock(connections_mutex_);
    conns = connections_;
  }
  log::http()->info("drain ({}): refusing new sessions and renders, closing {} WebSockets with 1012, {} HTTP renders "
                    "in flight", why, conns.size(), http_renders_.load());
  // 1012 (service restart): the client reconnects at once, and the proxy, which no longer sends new sessions
  // here (health is 503), gives it another server. Its frame in flight is dropped: the client asks again there.
  for (auto& w : conns)
    if (auto c = w.lock()) c->close(1012, "service restart");
  if (on_drain_) on_drain_();
}

bool Service::drained() const {
  // WebSockets were sent 1012: a second lets their closing handshakes end; one whose client reads nothing (its
  // close frame waits behind unsent frames) does not hold the exit until --drain-timeout.
  return draining_ && http_renders_.load() == 0 && (session_slots_.load() == 0 || drain_elapsed_s() > 1.0);
}

double Service::drain_elapsed_s() const {
  if (!draining_) return 0;
  const auto started = std::chrono::steady_clock::time_point(std::chrono::steady_clock::duration(drain_started_ns_.load()));
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
}

proto::Health Service::health(bool with_resident) const {
  proto::Health h;
  h.dataset_count = registry_->names().size();
  h.uptime_s = uptime_s();
  if (with_resident)
    for (const auto& s : registry_->describe_now())
      for (int d : s.degrees_built) h.resident.emplace_back(s.name, d);
  h.state = draining_ ? proto::HealthState::draining
                      : preloads_pending_.load() > 0 ? proto::HealthState::starting : proto::HealthState::ready;
  return h;
}

std::optional<HttpResponse> Service::draining_refusal() const {
  if (!draining_) return std::nullopt;
  HttpResponse r = json_response(503, proto::http_error_json(proto::ErrorCode::busy,
                                                              "this server (" + instance_ + ") is draining for a "
                                                              "restart; retry: a proxy sends it to another server"));
  r.headers.emplace_back("Retry-After", "1");
  return r;
}

std::string Service::version() const { return ISOWAVE_VERSION; }

double Service::uptime_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
}

proto::ServerInfo Service::server_info() const {
  proto::ServerInfo info;
  info.version = version();
  info.instance = instance_;
  info.backends = {backend_->device()};
  info.limits = limits();
  info.interactive_budget_ms = config_.interactive_budget_ms;
  info.still_delay_ms = config_.still_delay_ms;
  info.uploads_enabled = config_.allow_upload;
  info.max_upload_bytes = config_.max_upload_bytes;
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
  p.cap = h.cap;
  p.has_curvature = h.has_curvature;
  p.mean_curvature = h.mean_curvature;
  p.gaussian_curvature = h.gaussian_curvature;
  p.has_second = h.has_second;
  p.second_value = h.second_value;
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


proto::DatasetInfo Service::to_info(const DatasetSummary& s, bool hide_descriptions) {
  proto::DatasetInfo d;
  d.modality = s.modality;
  d.unit = s.unit;
  if (!hide_descriptions) d.description = s.description;
  if (s.orientation) d.orientation = proto::DatasetInfo::Orientation{s.orientation->axes, s.orientation->origin};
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
  // The second dataset passes the same check as the first: a session may name as second only what it could
  // render as its primary. (The server has no per-dataset access rules beyond being served: the token, when
  // configured, grants every dataset, and names with a leading '.' are never served.)
  if (!r.second_dataset.empty() && !registry_->contains(r.second_dataset))
    throw proto::ProtocolError(proto::ErrorCode::unknown_dataset, "second_dataset",
                               "second_dataset: " + unknown_dataset_message(r.second_dataset), r.id);
}

void Service::request_trees(const proto::RenderRequest& r, RenderJob& job, const std::function<void()>& on_ready) {
  try {
    job.tree = registry_->tree(r.dataset, r.degree, on_ready);
  } catch (const std::exception& e) {
    throw proto::ProtocolError(proto::ErrorCode::bad_request, "degree", e.what(), r.id);
  }
  job.second_tree = TreeFuture();
  if (r.second_dataset.empty()) return;
  try {
    // The request's degree, as for the first: one tree per (dataset, degree) is what the registry caches and
    // budgets, and a second session colouring by the same dataset shares it.
    job.second_tree = registry_->tree(r.second_dataset, r.degree, on_ready);
  } catch (const std::exception& e) {
    throw proto::ProtocolError(proto::ErrorCode::bad_request, "second_dataset", e.what(), r.id);
  }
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

std::optional<HttpResponse> Service::check_upgrade(const HttpRequest& r, const std::string& /*host*/) {
  if (auto refusal = check_host(r)) return refusal;
  if (auto refusal = check_origin(r)) return refusal;
  if (auto refusal = check_token(r)) return refusal;
  if (auto refusal = draining_refusal()) return refusal;
  if (auto ds = query_param(r.target, "dataset"); ds && !ds->empty() && !registry_->contains(*ds))
    return error_response(proto::ErrorCode::unknown_dataset, unknown_dataset_message(*ds), "dataset");
  // Last, so that nothing after it can refuse the upgrade and leave its slot taken.
  HttpResponse why;
  if (!take_session_slot(client_key(r), why)) {
    metrics_.error("busy");
    return why;
  }
  return std::nullopt;
}

std::string Service::client_key(const HttpRequest& r) const { return throttle_key(client_of(r)); }

HttpResponse Service::client_limit_refusal(const std::string& advice) const {
  return error_response(proto::ErrorCode::busy, "this client already has " +
                                                    std::to_string(config_.max_sessions_per_client) +
                                                    " sessions and HTTP renders in progress "
                                                    "(--max-sessions-per-client); " + advice);
}

bool Service::take_client_slot(const std::string& client) {
  std::lock_guard<std::mutex> lock(clients_mutex_);
  int& n = client_slots_[client];
  if (n >= config_.max_sessions_per_client) {
    if (n == 0) client_slots_.erase(client);
    return false;
  }
  ++n;
  return true;
}

void Service::give_client_slot(const std::string& client) {
  std::lock_guard<std::mutex> lock(clients_mutex_);
  auto it = client_slots_.find(client);
  if (it != client_slots_.end() && --it->second <= 0) client_slots_.erase(it);
}

bool Service::take_session_slot(const std::string& client, HttpResponse& why) {
  // Taken when the upgrade is allowed, not when the session opens after the handshake: a burst of upgrades that
  // all pass the check before any handshake ends must not exceed --max-sessions.
  int used = session_slots_.load();
  do {
    if (used >= config_.max_sessions) {
      why = json_response(503, proto::http_error_json(proto::ErrorCode::busy, "the server has its maximum of " +
                                                                                  std::to_string(config_.max_sessions) + " sessions"));
      return false;
    }
  } while (!session_slots_.compare_exchange_weak(used, used + 1));
  if (!take_client_slot(client)) {
    session_slots_.fetch_sub(1);
    why = client_limit_refusal("close one");
    return false;
  }
  return true;
}

void Service::give_session_slot(const std::string& client) {
  give_client_slot(client);
  session_slots_.fetch_sub(1);
}

std::shared_ptr<WsSession> Service::open_ws(const HttpRequest& r, std::weak_ptr<ClientConnection> connection) {
  std::string dataset;
  if (auto ds = query_param(r.target, "dataset"); ds && !ds->empty()) dataset = *ds;
  else {
    const auto names = registry_->names();
    if (names.size() >= 1) dataset = config_.datasets.empty() ? names.front() : config_.datasets.front().name;
  }
  if (auto c = connection.lock()) register_connection(c);
  auto s = std::make_shared<WsSession>(*this, std::move(connection), dataset, client_key(r));
  s->start();
  // An upgrade allowed just before a drain began was not among the connections the drain closed.
  if (draining_)
    if (auto c = s->connection().lock()) c->close(1012, "service restart");
  return s;
}

}  // namespace iso::server
