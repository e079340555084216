// `isowave serve`: flags → ServerConfig → run_server (server/). With no dataset flag it serves the bundled
// default, so `isowave serve` alone gives a working server.
#include <CLI/CLI.hpp>

#include <fstream>
#include <stdexcept>

#include "iso/server/config.h"
#include "iso/server/server.h"
#include "isowave/commands.h"

namespace iso::cli {
namespace {

struct ServeArgs {
  std::string listen = "127.0.0.1:8080";
  std::string config_file;
  std::vector<std::string> datasets;
  std::string data_dir, token, token_file, backend = "auto", memory_budget = "8GiB", log_level = "info";
  std::string gpu_memory_budget = "auto";
  std::string port_file, web_root;
  std::string admin_token_file, instance;
  std::string upload_token_file, max_upload_bytes = "1GiB";
  bool hide_descriptions = false, allow_upload = false;
  double drain_timeout = 30;
  std::vector<std::string> allow_origin;
  std::vector<std::string> allow_host;
  std::vector<std::string> trusted_proxy;
  int threads = 0, max_sessions = 64, max_sessions_per_client = 16, io_threads = 2, encoder_threads = 1;
  int slice_ms = 20, max_connections = 1024;
  double failure_backoff = 30;
  std::size_t max_message_bytes = 64 * 1024, max_body_bytes = 1024 * 1024;
  double max_request_rate = 120;
  int idle_timeout = 300, frame_budget_ms = 40, still_delay_ms = 150, interactive_quality = 60;
  int request_timeout = 30, max_auth_failures = 10;
  double max_frame_cost = 1e10;
  int max_frame_ms = 10000;
  bool private_static = false;
  std::string pace_detail = "on";
};

void apply_listen(const std::string& text, server::ServerConfig& c) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == text.size())
    throw CLI::ValidationError("--listen", "expected HOST:PORT, got '" + text + "'");
  std::string host = text.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  c.listen_host = host;
  try {
    std::size_t used = 0;
    c.listen_port = std::stoi(text.substr(colon + 1), &used);
    if (used != text.size() - colon - 1) throw std::invalid_argument(text);
  } catch (const std::exception&) {
    throw CLI::ValidationError("--listen", "port in '" + text + "' is not a number");
  }
}

server::ServerConfig to_config(const ServeArgs& a, CLI::App& cmd) {
  server::ServerConfig c;
  // The config file first; flags given on the command line override it.
  if (!a.config_file.empty()) server::load_config_file(a.config_file, c);
  auto given = [&](const char* flag) { return cmd.count(flag) > 0; };
  if (given("--listen") || a.config_file.empty()) apply_listen(a.listen, c);
  for (const auto& d : a.datasets) c.datasets.push_back(server::parse_dataset_spec(d));
  if (given("--data-dir")) c.data_dir = a.data_dir;
  if (given("--token")) c.token = a.token;
  // A flag's parse error names the flag (CLI11 prints it with the usage).
  auto as_flag = [](const char* flag, auto parse) {
    try {
      return parse();
    } catch (const std::invalid_argument& e) {
      throw CLI::ValidationError(flag, e.what());
    }
  };
  if (given("--token-file")) c.token = as_flag("--token-file", [&] { return server::read_token_file(a.token_file); });
  if (given("--admin-token-file"))
    c.admin_token = as_flag("--admin-token-file", [&] { return server::read_token_file(a.admin_token_file); });
  if (given("--instance")) c.instance = a.instance;
  if (given("--hide-descriptions")) c.hide_descriptions = a.hide_descriptions;
  if (given("--allow-upload")) c.allow_upload = a.allow_upload;
  if (given("--upload-token-file"))
    c.upload_token = as_flag("--upload-token-file", [&] { return server::read_token_file(a.upload_token_file); });
  if (given("--max-upload-bytes"))
    c.max_upload_bytes = as_flag("--max-upload-bytes", [&] { return server::parse_byte_size(a.max_upload_bytes); });
  if (given("--drain-timeout")) c.drain_timeout_s = a.drain_timeout;
  if (given("--backend")) c.backend = a.backend;
  if (given("--threads")) c.threads = a.threads;
  if (given("--memory-budget")) c.memory_budget = server::parse_byte_size(a.memory_budget);
  if (given("--gpu-memory-budget"))
    c.gpu_memory_budget = as_flag("--gpu-memory-budget", [&] { return server::parse_gpu_budget(a.gpu_memory_budget); });
  if (given("--max-sessions")) c.max_sessions = a.max_sessions;
  if (given("--max-sessions-per-client")) c.max_sessions_per_client = a.max_sessions_per_client;
  if (given("--slice-ms")) c.slice_ms = a.slice_ms;
  if (given("--max-connections")) c.max_connections = a.max_connections;
  if (given("--failure-backoff")) c.failure_backoff_s = a.failure_backoff;
  if (given("--log-level")) c.log_level = a.log_level;
  if (given("--port-file")) c.port_file = a.port_file;
  if (given("--web-root")) c.web_root = a.web_root;
  if (given("--allow-origin")) c.allow_origins = a.allow_origin;
  if (given("--allow-host")) c.allow_hosts = a.allow_host;
  if (given("--trusted-proxy")) c.trusted_proxies = a.trusted_proxy;
  if (given("--io-threads")) c.io_threads = a.io_threads;
  if (given("--encoder-threads")) c.encoder_threads = a.encoder_threads;
  if (given("--max-message-bytes")) c.max_message_bytes = a.max_message_bytes;
  if (given("--max-body-bytes")) c.max_body_bytes = a.max_body_bytes;
  if (given("--max-request-rate")) c.max_request_rate = a.max_request_rate;
  if (given("--idle-timeout")) c.idle_timeout_s = a.idle_timeout;
  if (given("--request-timeout")) c.request_timeout_s = a.request_timeout;
  if (given("--max-auth-failures")) c.max_auth_failures = a.max_auth_failures;
  if (given("--max-frame-cost")) c.max_frame_cost = a.max_frame_cost;
  if (given("--max-frame-ms")) c.max_frame_ms = a.max_frame_ms;
  if (given("--private-static")) c.private_static = a.private_static;
  if (given("--frame-budget-ms")) c.interactive_budget_ms = a.frame_budget_ms;
  if (given("--still-delay-ms")) c.still_delay_ms = a.still_delay_ms;
  if (given("--interactive-quality")) c.interactive_jpeg_quality = a.interactive_quality;
  if (given("--pace-detail")) c.pace_detail = a.pace_detail == "on";
  return c;
}

}  // namespace

void register_serve(CLI::App& app) {
  auto a = std::make_shared<ServeArgs>();
  CLI::App* cmd = app.add_subcommand("serve", "Serve isosurface frames over HTTP and WebSocket to browsers and scripts");
  cmd->add_option("--listen", a->listen, "HOST:PORT to bind (port 0: any free port)")->capture_default_str();
  cmd->add_option("--config", a->config_file, "JSON config file (keys as the flags, '_' for '-'); flags override it");
  cmd->add_option("--dataset", a->datasets,
                  "NAME=PATH[,spacing=sx,sy,sz][,dims=X,Y,Z][,dtype=T][,endian=E][,downsample=F][,mode=M]"
                  "[,levels=L][,cell_ranges=on|off][,coef_bits=32|16|8][,preload=1,2,3][,series=N|UID] (repeatable; PATH may be a "
                  "DICOM folder, .zip or .dcm)");
  cmd->add_option("--data-dir", a->data_dir,
                  "Also serve every readable volume in this folder (each DICOM series of its sub-folders, .zip and "
                  ".dcm files too); uploads land here");
  cmd->add_flag("--hide-descriptions", a->hide_descriptions,
                "Leave DICOM series descriptions out of the datasets listing (they may name a person)");
  cmd->add_flag("--allow-upload", a->allow_upload,
                "Take uploads (POST /api/datasets: NRRD, NIfTI or a zipped DICOM series) into --data-dir; needs "
                "--upload-token-file");
  cmd->add_option("--upload-token-file", a->upload_token_file,
                  "The upload token (first line of the file; sent as Authorization: Bearer; not --token's)");
  cmd->add_option("--max-upload-bytes", a->max_upload_bytes, "Largest upload accepted")->capture_default_str();
  auto* tok = cmd->add_option("--token", a->token, "Require this token on /ws, /api/* and /metrics");
  cmd->add_option("--token-file", a->token_file, "Read the token from this file (first line)")->excludes(tok);
  cmd->add_option("--admin-token-file", a->admin_token_file,
                  "Enable POST /api/admin/drain for this token (first line of the file; sent as Authorization: Bearer)");
  cmd->add_option("--instance", a->instance,
                  "This server's name in a fleet: in hello, frame headers and X-Isowave-Instance (default: the host name)");
  cmd->add_option("--drain-timeout", a->drain_timeout,
                  "Seconds a drain (SIGTERM, POST /api/admin/drain) waits for HTTP renders in flight before exiting")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_option("--backend", a->backend, "auto (cuda when a GPU is usable, else cpu), cpu or cuda")->capture_default_str();
  cmd->add_option("--threads", a->threads, "Render threads (0: every core)")->check(CLI::Range(0, 1024))->capture_default_str();
  cmd->add_option("--io-threads", a->io_threads, "Socket threads (they never render or encode)")->check(CLI::Range(1, 64))->capture_default_str();
  cmd->add_option("--encoder-threads", a->encoder_threads, "JPEG encoder threads")->check(CLI::Range(1, 64))->capture_default_str();
  cmd->add_option("--memory-budget", a->memory_budget, "Volumes and trees kept resident; the least recently used go first")->capture_default_str();
  cmd->add_option("--gpu-memory-budget", a->gpu_memory_budget,
                  "Device memory for render trees on the GPU (auto: 80% of its free memory, less the kernels' "
                  "local memory); the least recently used trees go first")->capture_default_str();
  cmd->add_option("--max-sessions", a->max_sessions, "Concurrent WebSocket sessions")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--max-sessions-per-client", a->max_sessions_per_client,
                  "WebSocket sessions plus HTTP renders in progress of one client address (IPv6: its /64)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("--max-connections", a->max_connections,
                  "Open HTTP and WebSocket connections; one more is closed as soon as it is accepted")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  cmd->add_option("--failure-backoff", a->failure_backoff,
                  "Seconds a dataset whose build or load failed is answered with that error before it is tried again")
      ->check(CLI::Range(0.0, 86400.0))
      ->capture_default_str();
  cmd->add_option("--slice-ms", a->slice_ms,
                  "How long one frame holds the device before the scheduler turns to another client's")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  cmd->add_option("--log-level", a->log_level, "trace, debug, info, warn, error or off")->capture_default_str();
  cmd->add_option("--port-file", a->port_file, "Write the bound port to this file once listening");
  cmd->add_option("--web-root", a->web_root, "Folder of the static web client (default: the source tree's web/)");
  cmd->add_option("--allow-origin", a->allow_origin,
                  "Origins allowed to use the WebSocket and the API (default: the server's own; * for any)");
  cmd->add_option("--trusted-proxy", a->trusted_proxy,
                  "A reverse proxy (address or CIDR) whose X-Forwarded-For names the client for the wrong-token "
                  "throttle (repeatable)");
  cmd->add_option("--allow-host", a->allow_host,
                  "Host names requests may carry besides IP literals, localhost and the --listen host (against DNS "
                  "rebinding; * for any)");
  cmd->add_option("--max-message-bytes", a->max_message_bytes, "Largest WebSocket message")->check(CLI::Range(256, 16 << 20))->capture_default_str();
  cmd->add_option("--max-body-bytes", a->max_body_bytes, "Largest HTTP request body")->check(CLI::Range(256, 64 << 20))->capture_default_str();
  cmd->add_option("--max-request-rate", a->max_request_rate, "Render and pick requests per second per session")->check(CLI::Range(1.0, 100000.0))->capture_default_str();
  cmd->add_option("--idle-timeout", a->idle_timeout, "Seconds before a silent WebSocket (no pong) is closed")->check(CLI::Range(5, 86400))->capture_default_str();
  cmd->add_option("--request-timeout", a->request_timeout, "Seconds an HTTP request (headers and body) may take to arrive")->check(CLI::Range(1, 3600))->capture_default_str();
  cmd->add_option("--max-frame-cost", a->max_frame_cost,
                  "Refuse frames whose estimated cost (pixels x samples per ray, x2 in double) is over this (0: no limit)")
      ->check(CLI::Range(0.0, 1e18))
      ->capture_default_str();
  cmd->add_option("--max-frame-ms", a->max_frame_ms, "Stop a frame that has rendered this long (its slices' time), with an error (0: no limit)")
      ->check(CLI::Range(0, 3600000))
      ->capture_default_str();
  cmd->add_option("--max-auth-failures", a->max_auth_failures, "Wrong tokens per address per minute before it gets 429 for the rest of that minute (0: no limit)")->check(CLI::Range(0, 1000000))->capture_default_str();
  cmd->add_flag("--private-static", a->private_static, "With a token: the web page's files need it too (the page sets a cookie)");
  cmd->add_option("--frame-budget-ms", a->frame_budget_ms, "Interactive frame-time budget the resolution adapts to")->check(CLI::Range(5, 10000))->capture_default_str();
  cmd->add_option("--still-delay-ms", a->still_delay_ms, "Still frame this long after the last interactive request")->check(CLI::Range(0, 60000))->capture_default_str();
  cmd->add_option("--interactive-quality", a->interactive_quality, "JPEG quality of interactive frames")->check(CLI::Range(1, 100))->capture_default_str();
  cmd->add_option("--pace-detail", a->pace_detail, "Interactive frames may render at a coarser level of detail than requested where that holds the frame budget with a smaller error (off: only their resolution adapts)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  cmd->callback([a, cmd] {
    const int rc = server::run_server(to_config(*a, *cmd));
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace iso::cli
