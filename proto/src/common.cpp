// Names of the protocol's enums, dataset names, the binary frame envelope, the frame legend's presence, the frame's
// level-of-detail report and the field of a renderer's validation message.
#include <algorithm>
#include <cmath>

#include "iso/proto/messages.h"

namespace iso::proto {

std::string to_string(ErrorCode code) {
  switch (code) {
    case ErrorCode::bad_json: return "bad_json";
    case ErrorCode::bad_request: return "bad_request";
    case ErrorCode::unknown_dataset: return "unknown_dataset";
    case ErrorCode::too_large: return "too_large";
    case ErrorCode::busy: return "busy";
    case ErrorCode::unauthorized: return "unauthorized";
    case ErrorCode::forbidden: return "forbidden";
    case ErrorCode::conflict: return "conflict";
    case ErrorCode::internal: return "internal";
  }
  return "internal";
}

int http_status(ErrorCode code) {
  switch (code) {
    case ErrorCode::bad_json: return 400;
    case ErrorCode::bad_request: return 400;
    case ErrorCode::unknown_dataset: return 404;
    case ErrorCode::too_large: return 413;
    case ErrorCode::busy: return 429;
    case ErrorCode::unauthorized: return 401;
    case ErrorCode::forbidden: return 403;
    case ErrorCode::conflict: return 409;
    case ErrorCode::internal: return 500;
  }
  return 500;
}

std::string to_string(Quality q) { return q == Quality::interactive ? "interactive" : "still"; }
std::string to_string(Output o) { return o == Output::depth ? "depth" : "jpeg"; }

std::string to_string(MessageType t) {
  switch (t) {
    case MessageType::hello: return "hello";
    case MessageType::datasets: return "datasets";
    case MessageType::render: return "render";
    case MessageType::pick: return "pick";
    case MessageType::stats: return "stats";
    case MessageType::cancel: return "cancel";
  }
  return "hello";
}

bool is_valid_dataset_name(std::string_view name) {
  if (name.empty() || name.size() > 64 || name.front() == '.') return false;
  for (char ch : name) {
    const bool ok = (ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_' ||
                    ch == '.' || ch == '-';
    if (!ok) return false;
  }
  return name.find("..") == std::string_view::npos;
}

std::string validation_field(std::string_view m) {
  auto starts = [&](std::string_view p) { return m.substr(0, p.size()) == p; };
  if (starts("level ")) return "level";
  // "clip[2]: ..." names the plane; "clip: ..." the list.
  if (starts("clip[")) {
    const auto close = m.find(']');
    if (close != std::string_view::npos) return std::string(m.substr(0, close + 1));
  }
  if (starts("clip:")) return "clip";
  if (starts("crop:")) return "crop";
  if (starts("color_by ")) return "color_by";
  // "second_dataset: its grid ... is not the dataset's ...": the second dataset is the one at fault.
  if (starts("second_dataset:")) return "second_dataset";
  if (starts("color range")) return "color_range";
  return "";
}

std::optional<ColorLegend> frame_legend(const RenderTree& tree, const FrameRequest& request) {
  ColorLegend g = color_legend(tree, request);
  if (g.by == ColorBy::fixed && !g.caps) return std::nullopt;
  return g;
}

LodReport frame_lod(const FrameRequest& request, const LodErrorStats& stats, int level_count) {
  LodReport r;
  // A bound against level 0 exists for level 0 itself and for auto with a finite budget; "fastest" and a fixed
  // coarser level count their hits by level but measure no error.
  r.bounded = request.level == 0 || (request.level == kAutoLevel && std::isfinite(request.lod_pixels));
  if (r.bounded && request.level != 0) {
    r.max_px = stats.max_px;
    r.p99_px = stats.quantile_px(0.99);
  }
  const int n = std::clamp(level_count, 1, LodErrorStats::kLevels);
  r.levels.assign(stats.level_pixels.begin(), stats.level_pixels.begin() + n);
  return r;
}

std::vector<std::uint8_t> pack_frame(const FrameHeader& header, std::span<const std::uint8_t> jpeg) {
  FrameHeader h = header;
  h.bytes = jpeg.size();
  const std::string json = frame_header_json(h);
  const auto n = static_cast<std::uint32_t>(json.size());
  std::vector<std::uint8_t> out;
  out.reserve(4 + json.size() + jpeg.size());
  for (int shift = 0; shift < 32; shift += 8) out.push_back(static_cast<std::uint8_t>((n >> shift) & 0xffu));
  out.insert(out.end(), json.begin(), json.end());
  out.insert(out.end(), jpeg.begin(), jpeg.end());
  return out;
}

UnpackedFrame unpack_frame(std::span<const std::uint8_t> message) {
  if (message.size() < 4)
    throw ProtocolError(ErrorCode::bad_request, "", "frame message of " + std::to_string(message.size()) +
                                                        " bytes is shorter than its 4-byte header length");
  const std::uint64_t n = static_cast<std::uint64_t>(message[0]) | (static_cast<std::uint64_t>(message[1]) << 8) |
                          (static_cast<std::uint64_t>(message[2]) << 16) |
                          (static_cast<std::uint64_t>(message[3]) << 24);
  if (n == 0) throw ProtocolError(ErrorCode::bad_request, "", "frame header length is 0");
  if (n > message.size() - 4)
    throw ProtocolError(ErrorCode::bad_request, "", "frame header length " + std::to_string(n) + " runs past the " +
                                                        std::to_string(message.size()) + "-byte message");
  UnpackedFrame u;
  u.header_json.assign(reinterpret_cast<const char*>(message.data() + 4), static_cast<std::size_t>(n));
  u.jpeg = message.subspan(4 + static_cast<std::size_t>(n));
  return u;
}

}  // namespace iso::proto
