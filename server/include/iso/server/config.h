#pragma once
/// \file config.h
/// Everything `isowave serve` can be told, with the documented defaults (README "The service"), and the parsing
/// of `--dataset name=path,option=value…` and of the `--config` JSON file.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "iso/render_tree.h"
#include "iso/volume.h"

namespace iso::server {

/// One dataset the server can serve: where its volume is and how to read and build it.
struct DatasetSpec {
  std::string name;
  std::string path;
  LoadOptions load;
  int downsample = 1;
  SplineMode mode = SplineMode::interpolate;
  int levels = -1;
  bool cell_ranges = true;            ///< `cell_ranges=off`: the smaller tree (BuildOptions::cell_ranges)
  int coef_bits = 32;                 ///< `coef_bits=16|8`: fixed-point coefficients (BuildOptions::coef_bits)
  std::vector<int> preload_degrees;  ///< trees built at start-up (the default dataset: degree 3)
};

struct ServerConfig {
  std::string listen_host = "127.0.0.1";
  int listen_port = 8080;            ///< 0: an ephemeral port (written to port_file)
  std::string port_file;             ///< where the bound port is written once listening (tests, scripts)
  std::vector<DatasetSpec> datasets; ///< empty: the bundled default (Colin27 head, or a synthetic head phantom)
  std::string data_dir;
  std::string token;                 ///< empty: no authentication
  /// Enables POST /api/admin/drain for a bearer of this token (empty: that endpoint is off).
  std::string admin_token;
  /// This server's name in a fleet: in hello, in every frame header and as X-Isowave-Instance (empty: the host name).
  std::string instance;
  /// On SIGTERM or an admin drain: seconds to wait for HTTP renders in flight before exiting anyway.
  double drain_timeout_s = 30;
  std::string backend = "auto";      ///< auto | cpu (| cuda when built)
  int threads = 0;                   ///< render threads (0: all cores)
  int io_threads = 1;
  int encoder_threads = 1;
  std::size_t memory_budget = std::size_t(8) << 30;
  /// Device bytes for render trees resident on the GPU (cuda backend); 0: 80% of the device's free memory, less
  /// what the kernels' local memory takes.
  std::size_t gpu_memory_budget = 0;
  int max_sessions = 64;
  /// Open connections (HTTP and WebSocket); one more is closed as soon as it is accepted.
  int max_connections = 1024;
  /// Seconds a failed build or load is answered with its error before it is tried again (0: every time).
  double failure_backoff_s = 30;
  /// WebSocket sessions plus HTTP renders in progress of one client (its address, the forwarded one behind a
  /// trusted proxy, IPv6 by /64): one shared token is common, so a token is not a client.
  int max_sessions_per_client = 16;
  std::string log_level = "info";
  std::string web_root;              ///< static files (default: web/ next to the binary's source tree)
  std::vector<std::string> allow_origins;  ///< empty: same host only
  /// Host names requests may carry besides IP literals, localhost and the listen host ("*": any): against DNS
  /// rebinding (browser_guard.h).
  std::vector<std::string> allow_hosts;
  /// Reverse proxies (addresses or CIDRs) whose X-Forwarded-For names the client (client_address.h).
  std::vector<std::string> trusted_proxies;
  // Limits a client cannot exceed (each a flag).
  std::size_t max_message_bytes = 64 * 1024;
  std::size_t max_body_bytes = 1024 * 1024;
  double max_request_rate = 120;     ///< render/pick requests per second per session (token bucket)
  int idle_timeout_s = 300;
  int request_timeout_s = 30;        ///< an HTTP request (headers and body) must arrive within this
  int max_auth_failures = 10;        ///< wrong tokens per address per minute before it gets 429 (0: off)
  double max_frame_cost = 1e10;      ///< estimated frame cost over which a frame is refused (admission.h; 0: off)
  int max_frame_ms = 10000;          ///< a frame that has rendered this long is stopped with an error (0: off)
  int slice_ms = 20;                 ///< a frame holds the device this long before the scheduler picks again
  bool private_static = false;       ///< with a token: the web page's files need it too (a cookie after the first)
  // Interaction.
  int interactive_budget_ms = 40;
  int still_delay_ms = 150;
  int interactive_jpeg_quality = 60;
  double min_interactive_ratio = 0.25;
  bool pace_detail = true;           ///< interactive frames may render coarser than asked (pacing.h); off: resolution only
  // What a listing says.
  bool hide_descriptions = false;    ///< leave DICOM series descriptions out of `datasets` (they may name people)
  // Uploads (POST /api/datasets): off unless allow_upload, which needs data_dir and an upload token.
  bool allow_upload = false;
  std::string upload_token;          ///< --upload-token-file: a bearer token of its own (not --token's)
  std::size_t max_upload_bytes = std::size_t(1) << 30;
  int max_uploads = 2;               ///< uploads streaming or loading at once; one more gets 503
  /// Bytes per second an upload must average once it has run --request-timeout seconds (and no gap between its
  /// bytes may be longer than that): a slow upload cannot hold a slot for hours.
  std::size_t min_upload_rate = std::size_t(256) << 10;
};

/// Parses `name=path[,key=value…]` (keys: spacing=sx,sy,sz dims=X,Y,Z dtype endian downsample mode levels
/// cell_ranges=on|off coef_bits=32|16|8 preload=1,2,3 series=N|UID). A value may contain commas: text up to the next `key=` belongs to the previous key.
/// Throws std::invalid_argument naming the problem.
DatasetSpec parse_dataset_spec(const std::string& text);

/// Reads a JSON config file into `config` (keys as the flags, without dashes, '-' as '_'; "datasets": a list of
/// {"name","path","spacing",...} objects). Throws std::invalid_argument naming the file and the key.
void load_config_file(const std::string& path, ServerConfig& config);

/// The token in the first line of `path` (trailing spaces and CR removed); throws std::invalid_argument when the
/// file cannot be read or holds no token.
std::string read_token_file(const std::string& path);

/// "8GiB", "512MiB", "1.5G", "1000000" → bytes; throws std::invalid_argument.
std::size_t parse_byte_size(const std::string& text);
/// "auto" → 0 (the backend's default), else a size of at least 1 MiB; throws std::invalid_argument.
std::size_t parse_gpu_budget(const std::string& text);

/// The datasets in `dir` that load_volume can read (raw with dims in the name, NRRD, NIfTI), named by their file
/// name without extensions (characters outside [A-Za-z0-9_.-] become '_'), and the series of every DICOM source
/// in it (a sub-folder, a .zip, a .dcm): one series is named after its source, each of several NAME-N (N its
/// SeriesNumber, or its position when numbers are missing or repeat) with DatasetSpec::load.series its UID.
/// Hidden entries (a leading '.', e.g. uploads in progress) are skipped. A DICOM source whose series cannot be
/// listed is left out, with "ENTRY: why" appended to `problems` when given. Sorted by name.
std::vector<DatasetSpec> scan_data_dir(const std::string& dir, std::vector<std::string>* problems = nullptr);

/// Why `spec` cannot be served, checked without loading it: its path does not exist or cannot be read, its format
/// is not one load_volume knows, a DICOM source lists no series, several series and none chosen (series=), or a
/// chosen series that is not there. nullopt when it looks usable (synth: specs always do).
std::optional<std::string> check_dataset(const DatasetSpec& spec);

/// A name an upload may take (as --dataset names: 1-64 of [A-Za-z0-9_.-], no leading '.').
bool valid_dataset_name(const std::string& name);

/// The bundled default: Debian mricron-data's Colin27 T1 head when installed, else a 128³ Shepp–Logan phantom.
DatasetSpec default_dataset();

}  // namespace iso::server
