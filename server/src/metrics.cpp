#include "iso/server/metrics.h"

#include <cstdio>

namespace iso::server {
namespace {
std::string number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}
void header(std::string& out, const std::string& name, const char* type, const char* help) {
  out += "# HELP " + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
}
}  // namespace

void Histogram::observe(double value) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::size_t b = 0;
  while (b < bounds_.size() && value > bounds_[b]) ++b;
  ++counts_[b];
  sum_ += value;
  ++count_;
}

void Histogram::write(std::string& out, const std::string& name, const std::string& labels) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::string sep = labels.empty() ? "" : labels + ",";
  std::uint64_t cumulative = 0;
  for (std::size_t b = 0; b < bounds_.size(); ++b) {
    cumulative += counts_[b];
    out += name + "_bucket{" + sep + "le=\"" + number(bounds_[b]) + "\"} " + std::to_string(cumulative) + "\n";
  }
  cumulative += counts_[bounds_.size()];
  out += name + "_bucket{" + sep + "le=\"+Inf\"} " + std::to_string(cumulative) + "\n";
  const std::string braces = labels.empty() ? "" : "{" + labels + "}";
  out += name + "_sum" + braces + " " + number(sum_) + "\n";
  out += name + "_count" + braces + " " + std::to_string(count_) + "\n";
}

void Metrics::frame_sent(const std::string& quality) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++frames_[quality];
}

void Metrics::frame(const std::string& quality, double render_s, double encode_s, double queue_s) {
  std::lock_guard<std::mutex> lock(mutex_);
  render_[quality].observe(render_s);
  encode_[quality].observe(encode_s);
  queue_[quality].observe(queue_s);
}

void Metrics::frame_lod(bool bounded, double max_px, double p99_px, const std::vector<std::uint64_t>& level_pixels) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (bounded) {
    lod_max_.observe(max_px);
    lod_p99_.observe(p99_px);
  } else {
    ++lod_unbounded_;
  }
  if (lod_level_pixels_.size() < level_pixels.size()) lod_level_pixels_.resize(level_pixels.size());
  for (std::size_t l = 0; l < level_pixels.size(); ++l) lod_level_pixels_[l] += level_pixels[l];
}

void Metrics::interactive_detail(const std::string& detail, bool explore) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++interactive_by_detail_[detail];
  if (explore) ++explorations_;
}

void Metrics::error(const std::string& code) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++errors_[code];
}

void Metrics::tree_build(const std::string& dataset, bool cold, bool ok) {
  std::lock_guard<std::mutex> lock(mutex_);
  Builds& b = builds_[dataset];
  ++b.total;
  if (cold) ++b.cold;
  if (!ok) ++b.failed;
}

void Metrics::http_request(int status) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++http_[status];
}

std::string Metrics::render_text(const Gauges& g) const {
  std::string out;
  std::lock_guard<std::mutex> lock(mutex_);
  header(out, "isowave_frames_total", "counter", "Frames sent, by quality.");
  for (const char* q : {"still", "interactive"}) {
    auto it = frames_.find(q);
    out += std::string("isowave_frames_total{quality=\"") + q + "\"} " +
           std::to_string(it == frames_.end() ? 0 : it->second) + "\n";
  }
  const std::pair<const char*, const std::map<std::string, Histogram>*> hists[] = {
      {"isowave_render_seconds", &render_}, {"isowave_encode_seconds", &encode_}, {"isowave_queue_seconds", &queue_}};
  for (const auto& [name, map] : hists) {
    header(out, name, "histogram", "Per-frame time, by quality.");
    for (const auto& [q, h] : *map) h.write(out, name, "quality=\"" + q + "\"");
  }
  // The auto level's error (protocol.md "frame", lod): bounded frames' worst and 99th-percentile pixel.
  header(out, "isowave_frame_lod_max_pixels", "histogram",
         "Per-frame largest level-of-detail error against level 0, in pixels (frames with a bound).");
  lod_max_.write(out, "isowave_frame_lod_max_pixels", "");
  header(out, "isowave_frame_lod_p99_pixels", "histogram",
         "Per-frame 99th-percentile level-of-detail error against level 0, in pixels (frames with a bound).");
  lod_p99_.write(out, "isowave_frame_lod_p99_pixels", "");
  header(out, "isowave_frames_lod_unbounded_total", "counter",
         "Frames without an error bound (lod_pixels \"fastest\", or a fixed level other than 0).");
  out += "isowave_frames_lod_unbounded_total " + std::to_string(lod_unbounded_) + "\n";
  header(out, "isowave_hit_pixels_by_level_total", "counter", "Hit pixels by the level of their first hit.");
  for (std::size_t l = 0; l < lod_level_pixels_.size(); ++l)
    out += "isowave_hit_pixels_by_level_total{level=\"" + std::to_string(l) + "\"} " +
           std::to_string(lod_level_pixels_[l]) + "\n";
  // Interactive pacing (pacing.h): the detail interactive frames were rendered at, and the exploration frames.
  header(out, "isowave_interactive_frames_by_detail_total", "counter",
         "Interactive frames handed to clients, by the detail the pacing rendered them at.");
  for (const char* d : {"requested", "auto_2px", "fastest"}) {
    auto it = interactive_by_detail_.find(d);
    out += std::string("isowave_interactive_frames_by_detail_total{detail=\"") + d + "\"} " +
           std::to_string(it == interactive_by_detail_.end() ? 0 : it->second) + "\n";
  }
  header(out, "isowave_pacing_exploration_frames_total", "counter",
         "Interactive frames rendered at a detail option to measure it, not as the pacing's choice.");
  out += "isowave_pacing_exploration_frames_total " + std::to_string(explorations_) + "\n";
  header(out, "isowave_bytes_sent_total", "counter", "Frame and response bytes sent.");
  out += "isowave_bytes_sent_total " + std::to_string(bytes_sent_.load()) + "\n";
  header(out, "isowave_requests_dropped_total", "counter", "Pending render requests replaced by newer ones.");
  out += "isowave_requests_dropped_total " + std::to_string(dropped_.load()) + "\n";
  header(out, "isowave_sessions", "gauge", "Open WebSocket sessions.");
  out += "isowave_sessions " + std::to_string(sessions_.load()) + "\n";
  header(out, "isowave_queue_depth", "gauge", "Render requests waiting for the device.");
  out += "isowave_queue_depth " + std::to_string(g.queue_depth) + "\n";
  header(out, "isowave_errors_total", "counter", "Errors answered, by code.");
  for (const auto& [code, n] : errors_) out += "isowave_errors_total{code=\"" + code + "\"} " + std::to_string(n) + "\n";
  header(out, "isowave_http_requests_total", "counter", "HTTP requests answered, by status.");
  for (const auto& [status, n] : http_)
    out += "isowave_http_requests_total{status=\"" + std::to_string(status) + "\"} " + std::to_string(n) + "\n";
  // Builds by dataset: summed over a fleet, a dataset's builds beyond one per degree are duplicates (its sessions
  // landed on more than one server: a failover, a proxy's redispatch).
  struct BuildCounter {
    const char* name;
    std::uint64_t Builds::*count;
    const char* help;
  };
  constexpr BuildCounter build_counters[] = {
      {"isowave_tree_builds_total", &Builds::total, "Render tree builds ended (built or failed), by dataset."},
      {"isowave_tree_builds_cold_total", &Builds::cold,
       "Tree builds that first read the volume from disk (it was not resident), by dataset."},
      {"isowave_tree_build_failures_total", &Builds::failed, "Tree builds that failed, by dataset."}};
  for (const BuildCounter& c : build_counters) {
    header(out, c.name, "counter", c.help);
    for (const auto& [name, b] : builds_)
      out += std::string(c.name) + "{dataset=\"" + name + "\"} " + std::to_string(b.*c.count) + "\n";
  }
  header(out, "isowave_drains_total", "counter", "Drains started (SIGTERM, POST /api/admin/drain).");
  out += "isowave_drains_total " + std::to_string(drains_.load()) + "\n";
  header(out, "isowave_uploads_total", "counter", "Uploads (POST /api/datasets) ended, by result: accepted or refused.");
  out += "isowave_uploads_total{result=\"accepted\"} " + std::to_string(uploads_accepted_.load()) + "\n";
  out += "isowave_uploads_total{result=\"refused\"} " + std::to_string(uploads_refused_.load()) + "\n";
  header(out, "isowave_dataset_resident_bytes", "gauge", "Host bytes held per dataset (volume and trees).");
  for (const auto& [name, b] : g.dataset_bytes)
    out += "isowave_dataset_resident_bytes{dataset=\"" + name + "\"} " + std::to_string(b) + "\n";
  header(out, "isowave_device_resident_bytes", "gauge", "Bytes a backend holds on its device.");
  for (const auto& [name, b] : g.device_bytes)
    out += "isowave_device_resident_bytes{device=\"" + name + "\"} " + std::to_string(b) + "\n";
  return out;
}

}  // namespace iso::server
