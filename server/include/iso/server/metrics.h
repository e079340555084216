#pragma once
/// \file metrics.h
/// The service's counters and histograms, written in the Prometheus text exposition format (`# HELP`,
/// `# TYPE`, `_bucket{le=…}`, `_sum`, `_count`; counters end in `_total`, times in `_seconds`).

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace iso::server {

/// A fixed-bucket histogram: of seconds (kBounds) unless given other upper bounds.
class Histogram {
 public:
  static constexpr std::array<double, 12> kBounds{0.001, 0.0025, 0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32, 0.64, 1.28, 5.0};
  /// A frame's level-of-detail error in pixels: le="0" counts the exact frames; 0.5 is the default budget.
  static constexpr std::array<double, 12> kPixelBounds{0, 0.0625, 0.125, 0.25, 0.5, 1, 2, 4, 8, 16, 32, 64};
  Histogram() : Histogram(kBounds) {}
  explicit Histogram(const std::array<double, 12>& bounds) : bounds_(bounds) {}
  void observe(double value);
  void write(std::string& out, const std::string& name, const std::string& labels) const;

 private:
  mutable std::mutex mutex_;
  std::array<double, 12> bounds_;
  std::array<std::uint64_t, kBounds.size() + 1> counts_{};
  double sum_ = 0;
  std::uint64_t count_ = 0;
};

class Metrics {
 public:
  /// A frame handed to its client: its render, encode and queue times.
  void frame(const std::string& quality, double render_s, double encode_s, double queue_s);
  /// A frame written to its client (isowave_frames_total): one dropped unsent, replaced or stale, is not counted.
  void frame_sent(const std::string& quality);
  /// A frame's level-of-detail report (proto::LodReport): its max and p99 error in pixels when bounded, else one
  /// more unbounded frame; its hit pixels by level.
  void frame_lod(bool bounded, double max_px, double p99_px, const std::vector<std::uint64_t>& level_pixels);
  /// An interactive frame handed to its client, by the detail the pacer rendered it at (pacing.h); `explore`: an
  /// exploration frame (a detail option measured, not the pacer's choice).
  void interactive_detail(const std::string& detail, bool explore);
  void dropped_request() { dropped_.fetch_add(1, std::memory_order_relaxed); }
  void error(const std::string& code);
  void http_request(int status);
  void bytes_sent(std::size_t n) { bytes_sent_.fetch_add(n, std::memory_order_relaxed); }
  void sessions_delta(int d) { sessions_.fetch_add(d, std::memory_order_relaxed); }
  int sessions() const { return sessions_.load(); }
  /// A render tree build that ended (dataset_registry.h, RegistryOptions::on_build).
  void tree_build(const std::string& dataset, bool cold, bool ok);
  void drain() { drains_.fetch_add(1, std::memory_order_relaxed); }
  /// An upload (POST /api/datasets) that ended: accepted (a dataset now), or refused (any error, the client gone).
  void upload(bool accepted) { (accepted ? uploads_accepted_ : uploads_refused_).fetch_add(1, std::memory_order_relaxed); }

  /// Values read when /metrics is asked for: queue depth, resident bytes per dataset and per device.
  struct Gauges {
    std::size_t queue_depth = 0;
    std::map<std::string, std::size_t> dataset_bytes;
    std::map<std::string, std::size_t> device_bytes;
  };
  std::string render_text(const Gauges& gauges) const;

 private:
  mutable std::mutex mutex_;
  std::map<std::string, std::uint64_t> frames_;  ///< by quality
  std::map<std::string, std::uint64_t> errors_;  ///< by code
  std::map<int, std::uint64_t> http_;            ///< by status
  std::map<std::string, Histogram> render_, encode_, queue_;
  Histogram lod_max_{Histogram::kPixelBounds}, lod_p99_{Histogram::kPixelBounds};
  std::uint64_t lod_unbounded_ = 0;
  std::map<std::string, std::uint64_t> interactive_by_detail_;
  std::uint64_t explorations_ = 0;
  std::vector<std::uint64_t> lod_level_pixels_;  ///< by level
  struct Builds {
    std::uint64_t total = 0, cold = 0, failed = 0;
  };
  std::map<std::string, Builds> builds_;  ///< by dataset
  std::atomic<std::uint64_t> bytes_sent_{0}, dropped_{0}, drains_{0};
  std::atomic<std::uint64_t> uploads_accepted_{0}, uploads_refused_{0};
  std::atomic<int> sessions_{0};
};

}  // namespace iso::server
