/// \file fuzz_proto_message.cpp
/// The wire protocol's parsers on arbitrary bytes: parse_client_message (WebSocket text), parse_render_body and
/// parse_pick_body (HTTP bodies), all with the default Limits, and unpack_frame + parse_frame_header (the binary
/// frame message). messages.h documents ProtocolError as the only exception; anything else escaping is a finding,
/// and so is a successful parse that breaks the documented limits.

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <string_view>

#include "iso/proto/messages.h"

namespace {

using iso::proto::Limits;
using iso::proto::ProtocolError;

void check(bool ok) {
  if (!ok) __builtin_trap();
}

/// What every accepted render request must satisfy (messages.h, protocol.md).
void check_render(const iso::proto::RenderRequest& r, const Limits& limits) {
  check(r.frame.camera.width >= 1 && r.frame.camera.width <= limits.max_image_side);
  check(r.frame.camera.height >= 1 && r.frame.camera.height <= limits.max_image_side);
  check(static_cast<std::int64_t>(r.frame.camera.width) * r.frame.camera.height <= limits.max_image_pixels);
  check(r.frame.isos.size() <= static_cast<std::size_t>(limits.max_isosurfaces));
  check(r.jpeg_quality >= 1 && r.jpeg_quality <= 100);
  check(r.degree >= 1 && r.degree <= 3);
  check(r.dataset.empty() || iso::proto::is_valid_dataset_name(r.dataset));
  // Looking inside: nothing the parser accepts is refused by the renderer's tree-free checks
  // (validate_look_inside), so a bad cut is always named by its JSON path, never by a renderer message.
  const iso::FrameRequest& f = r.frame;
  check(f.clip.size() <= static_cast<std::size_t>(iso::kMaxClipPlanes));
  for (const iso::ClipPlane& p : f.clip) {
    const double n = std::hypot(p.normal[0], p.normal[1], p.normal[2]);
    check(std::isfinite(n) && n >= 1e-12 && std::isfinite(p.offset));
  }
  if (f.crop.enabled)
    for (std::size_t a = 0; a < 3; ++a)
      check(std::isfinite(f.crop.lo[a]) && std::isfinite(f.crop.hi[a]) && f.crop.lo[a] <= f.crop.hi[a]);
  check(f.color.auto_range || (std::isfinite(f.color.lo) && std::isfinite(f.color.hi) && f.color.lo < f.color.hi));
  const bool curvature = f.color.by == iso::ColorBy::mean_curvature || f.color.by == iso::ColorBy::gaussian_curvature;
  check(!curvature || r.degree >= 2);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const Limits limits;
  try {
    const iso::proto::ClientMessage m = iso::proto::parse_client_message(text, limits);
    if (m.type == iso::proto::MessageType::render) check_render(m.render, limits);
    if (m.type == iso::proto::MessageType::pick) {
      check(m.pick.x >= 0 && m.pick.x < limits.max_image_side);
      check(m.pick.y >= 0 && m.pick.y < limits.max_image_side);
    }
  } catch (const ProtocolError&) {
  }
  try {
    check_render(iso::proto::parse_render_body(text, limits), limits);
  } catch (const ProtocolError&) {
  }
  try {
    const iso::proto::HttpPick p = iso::proto::parse_pick_body(text, limits);
    check_render(p.render, limits);
    check(p.x >= 0 && p.x < p.render.frame.camera.width && p.y >= 0 && p.y < p.render.frame.camera.height);
  } catch (const ProtocolError&) {
  }
  try {
    const iso::proto::UnpackedFrame f = iso::proto::unpack_frame(std::span<const std::uint8_t>(data, size));
    // The views must lie inside the message.
    check(!f.header_json.empty() && f.header_json.size() + f.jpeg.size() + 4 == size);
    check(f.jpeg.empty() || (f.jpeg.data() >= data && f.jpeg.data() + f.jpeg.size() <= data + size));
    try {
      (void)iso::proto::parse_frame_header(f.header_json);
    } catch (const ProtocolError&) {
    }
  } catch (const ProtocolError&) {
  }
  return 0;
}
