#pragma once
/// \file service.h
/// The service's logic, free of Beast: HTTP routing, authentication, WebSocket sessions (message dispatch,
/// rate limits), on top of the dataset registry, the backend and the render scheduler. The Beast layer
/// (http_server.cpp) only moves bytes between sockets and these calls, so this part compiles fast and is tested
/// without sockets.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <condition_variable>
#include <deque>
#include <set>
#include <thread>
#include <variant>
#include <string>
#include <vector>

#include "iso/backend.h"
#include "iso/proto/messages.h"
#include "iso/server/auth_throttle.h"
#include "iso/server/client_address.h"
#include "iso/server/config.h"
#include "iso/server/dataset_registry.h"
#include "iso/server/metrics.h"
#include "iso/server/scheduler.h"

namespace iso {
class ThreadPool;
struct PickHit;
}

namespace iso::server {

struct HttpRequest {
  std::string method, target;                  ///< target with its query
  std::map<std::string, std::string> headers;  ///< lower-case names
  std::string body;
  std::string remote_address;                  ///< the peer's IP (wrong tokens are throttled per address)
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};
using Respond = std::function<void(HttpResponse&&)>;
/// What handle_http returns for a request whose answer is still being made (a render): the Beast layer calls it
/// when the client goes away before the answer is written, and the work for it stops. Empty: nothing to stop.
using Abandon = std::function<void()>;

/// What a WebSocket session offers the logic; implemented by the Beast session. Thread-safe.
class ClientConnection {
 public:
  virtual ~ClientConnection() = default;
  virtual void send_text(std::string text) = 0;
  /// Called once per frame: with the bytes written, or with 0 when the frame was dropped unsent (replaced by a
  /// newer one, the connection failed or closed). Runs on the connection's IO thread, or wherever it is destroyed.
  using FrameDone = std::function<void(std::size_t bytes_written)>;
  /// A frame: replaces a frame still waiting to be written (the client never gets a stale one).
  virtual void send_frame(std::vector<std::uint8_t> message, FrameDone done) = 0;
  virtual void close(int code, std::string reason) = 0;
};

class Service;

/// An upload (POST /api/datasets) that Service::begin_upload accepted: its name reserved, an upload slot and one
/// of its client's slots held, the temporary file under --data-dir its body is streamed to. Whatever way it ends
/// (loaded, refused, the client gone, the server stopping), the destructor removes the temporary file and gives
/// everything back; only a dataset the upload became stays.
class Upload {
 public:
  Upload(Service& service, std::string name, std::string client, std::string temp_path, std::size_t max_bytes);
  ~Upload();
  Upload(const Upload&) = delete;
  Upload& operator=(const Upload&) = delete;
  const std::string& name() const { return name_; }
  /// Where the Beast layer writes the body (the file does not exist yet: it is created, never overwritten).
  const std::string& temp_path() const { return temp_path_; }
  std::size_t max_bytes() const { return max_bytes_; }
  /// Bytes per second the body must average once it has taken --request-timeout seconds.
  std::size_t min_rate() const;
  /// Counted once, as accepted or refused (a ticket dropped unfinished counts as refused).
  void finish(bool accepted);

 private:
  friend class Service;
  Service& service_;
  std::string name_, client_, temp_path_;
  std::vector<std::string> more_files_;  ///< the renamed copy being loaded, removed as well unless it became the dataset
  std::size_t max_bytes_;
  bool counted_ = false;
};
using UploadPtr = std::shared_ptr<Upload>;

/// One WebSocket session's state: its default dataset, its scheduler session, its rate limit.
class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(Service& service, std::weak_ptr<ClientConnection> connection, std::string default_dataset,
            std::string client);
  ~WsSession();
  void start();
  void on_text(std::string_view text);
  void on_binary(std::size_t bytes);
  void on_close();
  const std::weak_ptr<ClientConnection>& connection() const { return connection_; }

 private:
  void handle_render(proto::RenderRequest&& request);
  void handle_pick(const proto::PickRequest& pick);
  void send_error(proto::ErrorCode code, const std::string& message, std::optional<std::int64_t> id,
                  const std::string& field = {});
  bool take_token();  ///< the per-session request rate (token bucket)

  Service& service_;
  std::weak_ptr<ClientConnection> connection_;
  std::string default_dataset_;
  std::string client_;  ///< Service::client_key: its session slot is given back under this key
  std::uint64_t key_ = 0;
  std::uint64_t renders_ = 0;  ///< render requests so far; a deferred submit only goes on if none came since
  double tokens_;
  std::chrono::steady_clock::time_point refill_;
  std::mutex mutex_;
  std::uint64_t frames_sent_ = 0, errors_sent_ = 0, bytes_sent_ = 0;
  bool closed_ = false;
};

class Service {
 public:
  /// Builds the registry (and starts preloads), the backend and the scheduler. Throws std::invalid_argument
  /// on a bad configuration.
  explicit Service(ServerConfig config);
  ~Service();

  Abandon handle_http(HttpRequest request, Respond respond);
  /// nullopt when the upgrade may go on; else the response that refuses it: 403 (Host, Origin), 401 (token),
  /// 404 (dataset), 503 (--max-sessions), 429 (--max-sessions-per-client).
  std::optional<HttpResponse> check_upgrade(const HttpRequest& request, const std::string& host);
  /// Opens the session whose upgrade check_upgrade allowed (it holds a session slot from then on, given back when
  /// the session closes).
  std::shared_ptr<WsSession> open_ws(const HttpRequest& request, std::weak_ptr<ClientConnection> connection);
  /// Gives back the slot of an allowed upgrade whose handshake then failed (no session was opened), or of a
  /// session that ended; `client` is client_key of its request.
  void give_session_slot(const std::string& client);
  /// Who a request is for the per-client limits and the throttle: the client's address (the forwarded one behind
  /// a trusted proxy), IPv6 by its /64.
  std::string client_key(const HttpRequest& request) const;
  /// Stops the scheduler and closes every WebSocket with 1001 (going away).
  void shutdown();
  /// Starts a drain (SIGTERM, POST /api/admin/drain): health answers 503 `draining`, new sessions and renders are
  /// refused with 503 (a proxy sends them to another server), every WebSocket is closed with 1012 (service restart:
  /// its client reconnects at once, through the proxy to another server), HTTP renders in flight go on. The
  /// caller exits once drained() or after --drain-timeout (run_server). A second call does nothing.
  void drain(const std::string& why);
  /// Called once, from drain(), when a drain begins (run_server starts watching for its end then). Set before
  /// serving.
  void on_drain(std::function<void()> started) { on_drain_ = std::move(started); }
  bool draining() const { return draining_.load(); }
  /// Draining, no HTTP render is left, and no WebSocket session (or a second has passed since they were sent 1012).
  bool drained() const;
  /// Seconds since the drain started (0 when not draining).
  double drain_elapsed_s() const;
  /// What GET /api/health reports: starting while start-up preloads build, ready, or draining. With a --token,
  /// the trees resident (dataset names) only for a request that carries it (`with_resident`).
  proto::Health health(bool with_resident = true) const;
  const std::string& instance() const { return instance_; }

  const ServerConfig& config() const { return config_; }
  proto::Limits limits() const;
  /// The same for an HTTP body: its size limit is --max-body-bytes, not the WebSocket message limit.
  proto::Limits http_limits() const;
  DatasetRegistry& registry() { return *registry_; }
  RenderScheduler& scheduler() { return *scheduler_; }
  Metrics& metrics() { return metrics_; }
  Backend& backend() { return *backend_; }
  std::string version() const;
  double uptime_s() const;
  /// The `hello` answer (also sent unasked, with id 0, when a session opens).
  std::string hello(std::int64_t id) const;
  proto::ServerInfo server_info() const;

  /// Fills a parsed request's defaults from the dataset (isovalue) and checks what the registry knows.
  /// Throws proto::ProtocolError.
  void resolve_dataset(proto::RenderRequest& request, const std::string& default_dataset);
  /// Asks the registry for the job's trees: request.dataset's into job.tree and, when it names one,
  /// request.second_dataset's into job.second_tree, both at the request's degree and the same way (built or
  /// loaded on demand, under the memory budget); `on_ready` runs once for each when it is ready. Throws
  /// proto::ProtocolError naming `degree` or `second_dataset` when the registry cannot be asked (shutting down).
  void request_trees(const proto::RenderRequest& request, RenderJob& job, const std::function<void()>& on_ready);
  /// Gives a request without isosurfaces the dataset's suggested isovalue (known once its volume is loaded,
  /// which the tree build does); leaves it empty otherwise, and validation then names `iso`.
  void add_suggested_isovalue(proto::RenderRequest& request) const;
  /// The summary as clients see it: without the series description under --hide-descriptions.
  static proto::DatasetInfo to_info(const DatasetSummary& s, bool hide_descriptions);
  proto::DatasetInfo to_info(const DatasetSummary& s) const { return to_info(s, config_.hide_descriptions); }

  // ---- Uploads (POST /api/datasets?name=NAME, the raw file as the body) ----
  /// Whether a request is an upload: the Beast layer then reads its header only and calls begin_upload.
  static bool is_upload(std::string_view method, std::string_view target);
  /// Checks an upload's header (`request` has no body; `content_length` as declared, nullopt when chunked or
  /// absent), in this order: Host and Origin (403), uploads off (403), the upload token (401; wrong ones
  /// throttled: 429), draining (503), the name (400 bad, 409 taken), Content-Length over --max-upload-bytes
  /// (413), --max-uploads at once (503), the client's --max-sessions-per-client (429). The refusal, or the
  /// accepted upload.
  std::variant<HttpResponse, UploadPtr> begin_upload(const HttpRequest& request, std::optional<std::uint64_t> content_length);
  /// The body is whole in upload->temp_path(): it is recognised by its magic bytes, loaded on the upload worker
  /// (never a socket thread), moved to --data-dir/NAME.EXT and registered; 201 with its dataset entry, or 400
  /// naming the problem (409 when the name was taken meanwhile, 413 over the memory budget).
  void finish_upload(UploadPtr upload, Respond respond);
  /// The answer to an upload whose body did not arrive whole (413 streamed past the limit, 408 too slow);
  /// counted as refused.
  HttpResponse upload_refused(const UploadPtr& upload, int status, proto::ErrorCode code, const std::string& message);
  /// "unknown dataset 'Head' (served: head, foot)".
  std::string unknown_dataset_message(const std::string& name) const;
  static proto::PickResult to_pick_result(const PickHit& hit, std::int64_t id);

 private:
  friend class WsSession;
  friend class Upload;
  /// What every HTTP answer gets: X-Isowave-Instance, the metrics, one log line for an error.
  void annotate(HttpResponse& resp, std::string_view method, std::string_view path, std::string_view from);
  /// The upload worker's job: what finish_upload answers.
  HttpResponse load_upload(Upload& upload);
  void upload_worker_loop();
  /// The request's token against --token: none given (no header, query or, with `accept_cookie`, cookie), a wrong
  /// one, or the right one.
  enum class TokenSeen { none, wrong, right };
  TokenSeen token_seen(const HttpRequest& request, bool accept_cookie) const;
  /// The request's `Authorization: Bearer` header against `token` (the user's or the admin's).
  static TokenSeen bearer_seen(const HttpRequest& request, std::string_view token);
  /// The client behind the request: its peer, or the address a trusted proxy forwards (client_address.h).
  std::string client_of(const HttpRequest& request) const;
  /// nullopt when the request's Host is this server's (browser_guard.h); else 403 `forbidden`.
  std::optional<HttpResponse> check_host(const HttpRequest& request);
  /// nullopt when the request has no Origin or an allowed one; else 403 `forbidden` naming --allow-origin.
  std::optional<HttpResponse> check_origin(const HttpRequest& request);
  /// nullopt when the request may go on; else 401 (no or a wrong token, counted against its address) or 429 (its
  /// address failed too often lately). `accept_cookie`: static files also take the cookie set with the page.
  std::optional<HttpResponse> check_token(const HttpRequest& request, bool accept_cookie = false);
  Abandon http_render(const HttpRequest& request, Respond respond);
  void http_pick(const HttpRequest& request, Respond respond);
  /// POST /api/admin/drain: needs --admin-token-file's token as a bearer.
  HttpResponse admin_drain(const HttpRequest& request);
  /// 503 `busy` while draining (a proxy retries it on another server); nullopt otherwise.
  std::optional<HttpResponse> draining_refusal() const;
  /// The dataset a request's URL names (/api/render?dataset=NAME, for a proxy's hashing) merged into its body's:
  /// the body may leave it out; if both name one, they must agree. Throws proto::ProtocolError.
  static void merge_url_dataset(const std::optional<std::string>& url_dataset, proto::RenderRequest& body);
  void register_connection(const std::shared_ptr<ClientConnection>& c);
  /// A session slot (global and per client); false when either limit is reached, with the refusal in `why`.
  bool take_session_slot(const std::string& client, HttpResponse& why);
  /// One of the client's --max-sessions-per-client (an HTTP render in progress); false when it has them all.
  bool take_client_slot(const std::string& client);
  void give_client_slot(const std::string& client);
  /// 429 `busy` for a client at --max-sessions-per-client, ending with what to do (`advice`).
  HttpResponse client_limit_refusal(const std::string& advice) const;

  ServerConfig config_;
  Metrics metrics_;
  AuthThrottle auth_throttle_;
  /// Wrong admin tokens, counted apart: guesses at the admin token must not lock a client out of the user API.
  AuthThrottle admin_throttle_;
  std::vector<IpNetwork> trusted_proxies_;
  std::unique_ptr<ThreadPool> pool_;  ///< only with --threads; else the process-wide pool
  std::unique_ptr<Backend> backend_;
  std::unique_ptr<DatasetRegistry> registry_;
  std::unique_ptr<RenderScheduler> scheduler_;
  std::string instance_;
  std::atomic<int> preloads_pending_{0};  ///< start-up builds not yet done: health is `starting` until none is
  std::atomic<bool> draining_{false};
  std::function<void()> on_drain_;
  std::atomic<std::int64_t> drain_started_ns_{0};  ///< steady clock
  std::atomic<int> http_renders_{0};  ///< HTTP renders accepted and not yet answered or abandoned
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  std::mutex connections_mutex_;
  std::vector<std::weak_ptr<ClientConnection>> connections_;
  bool shut_down_ = false;
  std::atomic<int> session_slots_{0};  ///< sessions open plus upgrades allowed and still in their handshake
  std::mutex clients_mutex_;
  std::map<std::string, int> client_slots_;  ///< per client_key: its sessions plus its HTTP renders in progress
  /// Wrong upload tokens, counted apart from the user's and the admin's.
  AuthThrottle upload_throttle_;
  std::mutex uploads_mutex_;
  std::set<std::string> upload_names_;  ///< names of uploads in progress (a second one is refused: 409)
  int uploads_active_ = 0;              ///< uploads streaming or loading (--max-uploads)
  std::uint64_t upload_serial_ = 0;
  std::deque<std::function<void()>> upload_jobs_;
  std::condition_variable upload_cv_;
  bool upload_stop_ = false;
  std::thread upload_thread_;
};

/// The extension an upload is read as, from its first bytes (at least 352 of them, or all there are): ".nii.gz"
/// (gzip), ".nrrd" ("NRRD"), ".zip" ("PK\3\4": a zipped DICOM series), ".nii" (a NIfTI-1 header); "" for
/// anything else.
std::string upload_format(std::string_view head);

/// Compares two strings in time that depends only on their lengths (tokens).
bool constant_time_equal(std::string_view a, std::string_view b);
/// The value of `key` in a target's query string ("/ws?dataset=foot&token=x"), percent-decoded.
std::optional<std::string> query_param(std::string_view target, std::string_view key);
/// A float32 depth map as a NumPy .npy file (shape H × W, row 0 at the top).
std::string npy_float32(const std::vector<float>& data, int height, int width);

}  // namespace iso::server
