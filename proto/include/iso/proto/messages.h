#pragma once
/// \file messages.h
/// The isowave wire protocol (proto/protocol.md, ../shared/CONVENTIONS.md §6) in C++: parsing and validating
/// client messages, serializing server messages. Free of Beast and sockets, so the server, the tests and the
/// fuzzers share it. Every parse error names the field; nothing here throws anything but ProtocolError.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>
#include <utility>

#include "iso/frame.h"

namespace iso::proto {

constexpr int kProtocolVersion = 1;

enum class ErrorCode { bad_json, bad_request, unknown_dataset, too_large, busy, unauthorized, forbidden, conflict, internal };
std::string to_string(ErrorCode code);
/// The HTTP status of an error answered over HTTP: 400, 400, 404, 413, 429, 401, 403, 409, 500.
int http_status(ErrorCode code);

/// A client message that cannot be served. `field` is the JSON path of the offending field ("camera.eye[1]"),
/// empty when the message as a whole is wrong; `id` is the request's id when it could be read.
struct ProtocolError : std::runtime_error {
  ProtocolError(ErrorCode c, std::string f, const std::string& message, std::optional<std::int64_t> request_id = {})
      : std::runtime_error(message), code(c), field(std::move(f)), id(request_id) {}
  ErrorCode code;
  std::string field;
  std::optional<std::int64_t> id;
};

/// What a client controls, with the documented defaults (README, protocol.md).
struct Limits {
  std::size_t max_message_bytes = 64 * 1024;
  int max_image_side = kMaxImageSide;
  std::int64_t max_image_pixels = kMaxImagePixels;
  int max_isosurfaces = kMaxIsosurfaces;
  int max_level = 15;  ///< the syntax limit; the dataset's own level count is checked by the server
};

enum class Quality { still, interactive };
enum class Output { jpeg, depth };  ///< depth: a float32 .npy (HTTP only)
std::string to_string(Quality q);
std::string to_string(Output o);

/// A render request: `{"type":"render","id":7,"dataset":"foot","camera":{...},"iso":[...],"width":800,...}`.
/// Parsed with the protocol's defaults (protocol.md): camera.up (0,0,1), fovy 40, 800x600, level kAutoLevel,
/// lod_bias 1, bernstein, float, culling on; frame.want_depth keeps FrameRequest's default (true).
/// The tree-free checks are done (sizes, ranges, finiteness, a well-defined camera frame); the server still
/// fills empty `isos` with the dataset's suggested isovalue and calls iso::validate_request against the tree.
struct RenderRequest {
  std::int64_t id = 0;
  std::string dataset;        ///< empty: the session's default dataset
  /// `second_dataset`: a dataset on the same grid whose field colours hits (color_by second_dataset) and picks
  /// report (second_value); empty: none. The server resolves it to frame.second_tree (the parser cannot).
  std::string second_dataset;
  FrameRequest frame;         ///< camera (with width/height), isos (empty: the dataset's suggested isovalue), level...
  Quality quality = Quality::still;
  int jpeg_quality = 90;      ///< 1..100
  int degree = 3;             ///< 1..3
  Output output = Output::jpeg;
};

/// `{"type":"pick","id":8,"x":400,"y":300}`: a pixel of the session's last render request, in the pixels of
/// the size it asked for (request_width x request_height, whatever ratio its frame was delivered at).
/// Parsing checks 0 <= x, y < limits.max_image_side; the server checks them against that request's size.
struct PickRequest {
  std::int64_t id = 0;
  int x = 0, y = 0;
};

enum class MessageType { hello, datasets, render, pick, stats, cancel };
std::string to_string(MessageType t);

struct ClientMessage {
  MessageType type = MessageType::hello;
  std::int64_t id = 0;
  RenderRequest render;  ///< type == render
  PickRequest pick;      ///< type == pick
};

/// Parses and validates one WebSocket text message. Throws ProtocolError: bad_json for text that is not a JSON
/// object, too_large over limits.max_message_bytes, bad_request naming the field for anything else invalid
/// (wrong type, out of range, NaN/inf, eye == target, unknown `type`, a dataset name that is not a plain name).
ClientMessage parse_client_message(std::string_view text, const Limits& limits);

/// Parses the body of `POST /api/render` (a render request without `type`; `output` allowed). `dataset` is
/// required unless the URL names it (`/api/render?dataset=NAME`: dataset_in_url).
RenderRequest parse_render_body(std::string_view body, const Limits& limits, bool dataset_in_url = false);

/// Parses the body of `POST /api/pick`: a render request plus `"x"`, `"y"` (the pixel to pick in that frame).
struct HttpPick {
  RenderRequest render;
  int x = 0, y = 0;
};
HttpPick parse_pick_body(std::string_view body, const Limits& limits, bool dataset_in_url = false);

/// The JSON field a message of iso::validate_request names (its messages start with the field's name), for the
/// server's answer when the renderer refuses a request the parser let through: "level 9 is outside 0..3" →
/// "level", "clip[2]: normal ..." → "clip[2]", "crop: ..." → "crop", "color_by ..." → "color_by", "color range
/// ..." → "color_range"; "" for a message naming no field a client sent.
std::string validation_field(std::string_view message);

/// A dataset name is 1..64 characters of [A-Za-z0-9_.-], not starting with '.', so it can never be a path.
bool is_valid_dataset_name(std::string_view name);

// ---- Server messages ----

/// The frame header's "lod" (protocol.md "frame"): the frame's geometric error against level 0, in pixels.
struct LodReport {
  /// max_px and p99_px bound the error (level 0, or level auto with a finite lod_pixels); false for "fastest"
  /// and for a fixed coarser level, whose error nobody measured (then max_px/p99_px are written as null).
  bool bounded = true;
  double max_px = 0, p99_px = 0;
  std::vector<std::uint64_t> levels;  ///< hit pixels by the level of their first hit, levels 0..level_count-1
};
/// The report of a frame rendered for `request` over a tree of `level_count` levels with these stats.
LodReport frame_lod(const FrameRequest& request, const LodErrorStats& stats, int level_count);

/// The binary frame message's header (CONVENTIONS §6).
struct FrameHeader {
  std::int64_t id = 0;
  std::string dataset;
  int width = 0, height = 0;   ///< the JPEG's own size
  int request_width = 0, request_height = 0;  ///< the size asked for (interactive frames are smaller)
  double ratio = 1.0;          ///< width / request_width
  Quality quality = Quality::still;
  int degree = 3;
  int level_min = 0, level_max = 0;
  double render_ms = 0, encode_ms = 0, queue_ms = 0;
  std::size_t hit_pixels = 0;
  std::size_t bytes = 0;       ///< JPEG bytes
  int jpeg_quality = 90;
  std::string instance;        ///< the server that rendered it (--instance): where a client behind a proxy landed
  /// What the frame's colours mean (look_inside.h, from the tree the frame was rendered with): sent as "legend"
  /// when the surfaces are coloured by a field or some plane or the crop box may draw caps (frame_legend).
  std::optional<ColorLegend> legend;
  /// The frame's level-of-detail error ("lod"); every frame the server sends has it.
  std::optional<LodReport> lod;
  /// What the frame was rendered at besides its size ("detail"): "requested" (the request's own level and
  /// lod_pixels; every still), or, for an interactive frame the server paced to a coarser detail, "auto_2px"
  /// (level auto, lod_pixels 2) or "fastest" (level auto, lod_pixels "fastest").
  std::string detail = "requested";
};
/// The legend a frame of `request` over `tree` carries in its header, or nothing for a plain frame (colour
/// fixed, no cut that draws caps), whose header then stays as it was before looking inside existed.
std::optional<ColorLegend> frame_legend(const RenderTree& tree, const FrameRequest& request);
std::string frame_header_json(const FrameHeader& header);
/// One binary WebSocket message: 4-byte little-endian header length N, N bytes of header JSON, the JPEG.
std::vector<std::uint8_t> pack_frame(const FrameHeader& header, std::span<const std::uint8_t> jpeg);
/// pack_frame writes header.bytes as jpeg.size(), whatever the header said.
/// The inverse (for clients and tests); throws ProtocolError(bad_request) on a malformed message.
struct UnpackedFrame {
  std::string header_json;
  std::span<const std::uint8_t> jpeg;
};
UnpackedFrame unpack_frame(std::span<const std::uint8_t> message);
/// Reads a frame header's JSON back (for clients and tests); throws ProtocolError(bad_request).
FrameHeader parse_frame_header(std::string_view json);

/// `{"type":"error","id":7,"code":"bad_request","field":"camera.eye","message":"..."}` (id/field only when known).
std::string error_json(ErrorCode code, std::string_view message, std::optional<std::int64_t> id = {},
                       std::string_view field = {});
/// HTTP error body: `{"error":{"code":"...","message":"...","field":"..."}}`.
std::string http_error_json(ErrorCode code, std::string_view message, std::string_view field = {});

struct ServerInfo {
  std::string name = "isowave", version;
  std::string instance;               ///< this server's name in a fleet (--instance; the host name by default)
  std::vector<std::string> backends;  ///< "cpu: 2 threads", ...
  Limits limits;
  int interactive_budget_ms = 40;
  int still_delay_ms = 150;
  /// POST /api/datasets (--allow-upload): whether uploads are taken, and the largest body (--max-upload-bytes).
  bool uploads_enabled = false;
  std::uint64_t max_upload_bytes = 0;
};
std::string hello_json(const ServerInfo& info, std::int64_t id);

struct DatasetInfo {
  std::string name;
  std::string source;                 ///< file name only (never a server path)
  bool loaded = false;                ///< the volume has been read (dims etc. are meaningful)
  std::string error;                  ///< why its last load or build failed (no server paths); empty if none
  std::array<int, 3> dims{};
  std::array<double, 3> spacing{};
  std::array<double, 2> value_range{};
  std::vector<std::uint64_t> histogram;  ///< 256 bins over value_range
  double suggested_isovalue = 0;
  std::vector<int> degrees_built;
  int levels = 0;                     ///< level count of a built tree (0 until one is built)
  std::string modality;               ///< DICOM Modality ("CT", "MR"); empty for other formats (then left out)
  std::string unit;                   ///< of the sample values ("HU" for rescaled CT); empty: left out
  /// DICOM SeriesDescription; empty (left out) when there is none or the server hides them (--hide-descriptions).
  std::string description;
  /// How the index axes lie in the patient (LPS): axes[n] the unit direction of index axis n, origin the LPS
  /// position of sample (0,0,0) in mm. Absent for volumes that do not say (raw, NRRD, synthetic).
  struct Orientation {
    std::array<std::array<double, 3>, 3> axes{};
    std::array<double, 3> origin{};
  };
  std::optional<Orientation> orientation;
};
/// One dataset's JSON object as in the `datasets` list (also the 201 answer of an upload).
std::string dataset_json(const DatasetInfo& dataset);
/// `{"type":"datasets","id":..,"datasets":[...]}`; with `id` empty, the bare HTTP form `{"datasets":[...]}`.
std::string datasets_json(const std::vector<DatasetInfo>& datasets, std::optional<std::int64_t> id);

struct PickResult {
  std::int64_t id = 0;
  bool hit = false;
  std::array<double, 3> world{};   ///< hit position, world units
  std::array<double, 3> voxel{};   ///< the same in index space (world / spacing)
  double value = 0;                ///< F at the hit (≈ the isovalue)
  std::array<double, 3> normal{};
  int surface = -1;                ///< index into the request's iso list
  double depth = 0;                ///< s along the ray, world units
  int level = 0;                   ///< the level the ray was traced at (iso::PickHit::level)
  bool cap = false;                ///< the hit is a cap where a clip plane or the crop box cuts the solid
  /// Curvatures of the isosurface at a surface hit (world units⁻¹, positive on a convex solid), degree 2 and 3.
  bool has_curvature = false;
  double mean_curvature = 0, gaussian_curvature = 0;
  /// The second dataset's field at the hit (level 0), when the request named `second_dataset`.
  bool has_second = false;
  double second_value = 0;
};
/// `{"type":"pick","id":8,"hit":true,"world":[..],"voxel":[..],"value":..,"normal":[..],"surface":0,"depth":..,
/// "level":0,"cap":false}` (with "mean_curvature" and "gaussian_curvature" when has_curvature, "second_value" when
/// has_second); a miss is `{"type":"pick","id":8,"hit":false}`.
std::string pick_json(const PickResult& pick);

/// The answer to `{"type":"stats","id":N}`: this session's counters and the server's adaptive state.
struct SessionStats {
  std::int64_t id = 0;
  std::uint64_t frames = 0;             ///< frames sent on this session
  std::uint64_t dropped = 0;            ///< render requests replaced by a newer one before they started
  std::uint64_t errors = 0;             ///< error messages sent on this session
  std::uint64_t bytes_sent = 0;         ///< frame message bytes
  double last_render_ms = 0, mean_render_ms = 0;  ///< over this session's frames
  double interactive_ratio = 1.0;       ///< the resolution ratio the next interactive frame will use
  int interactive_jpeg_quality = 90;    ///< and its JPEG quality
  int sessions = 0;                     ///< open WebSocket sessions on the server
  double uptime_s = 0;                  ///< server uptime
};
std::string stats_json(const SessionStats& stats);

/// What `GET /api/health` reports: starting (start-up preloads still building: 503), ready (200), draining (503).
enum class HealthState { starting, ready, draining };
const char* to_string(HealthState state);
struct Health {
  HealthState state = HealthState::ready;
  std::size_t dataset_count = 0;
  /// The trees resident now: dataset name and degree.
  std::vector<std::pair<std::string, int>> resident;
  double uptime_s = 0;
};
/// `GET /api/health`: `{"status":"ok","state":"ready","protocol":1,"name":"isowave","instance":"..","version":"..",
/// "datasets":N,"resident":[{"dataset":"head","degree":3}],"uptime_s":..}`; status is the state unless ready.
std::string health_json(const ServerInfo& info, const Health& health);

}  // namespace iso::proto
