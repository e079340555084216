// The service's Prometheus text: the per-dataset tree build counters and the drain counter that a fleet's
// operator sums over servers to see duplicate builds (README, Deploying).
#include <gtest/gtest.h>

#include <string>

#include "iso/server/metrics.h"

namespace {
using iso::server::Metrics;

bool has_line(const std::string& text, const std::string& line) { return text.find("\n" + line + "\n") != std::string::npos; }

TEST(Metrics, TreeBuildsAreCountedByDatasetAsTotalColdAndFailedAndDrainsAsTheyStart) {
  Metrics m;
  m.tree_build("head", /*cold=*/true, /*ok=*/true);
  m.tree_build("head", /*cold=*/false, /*ok=*/false);
  m.tree_build("foot", /*cold=*/true, /*ok=*/true);
  m.drain();
  const std::string text = m.render_text({});
  EXPECT_TRUE(has_line(text, "# TYPE isowave_tree_builds_total counter")) << text;
  EXPECT_TRUE(has_line(text, "isowave_tree_builds_total{dataset=\"head\"} 2")) << text;
  EXPECT_TRUE(has_line(text, "isowave_tree_builds_total{dataset=\"foot\"} 1")) << text;
  EXPECT_TRUE(has_line(text, "isowave_tree_builds_cold_total{dataset=\"head\"} 1")) << text;
  EXPECT_TRUE(has_line(text, "isowave_tree_builds_cold_total{dataset=\"foot\"} 1")) << text;
  EXPECT_TRUE(has_line(text, "isowave_tree_build_failures_total{dataset=\"head\"} 1")) << text;
  EXPECT_TRUE(has_line(text, "isowave_tree_build_failures_total{dataset=\"foot\"} 0")) << text;
  EXPECT_TRUE(has_line(text, "isowave_drains_total 1")) << text;
}

TEST(Metrics, FramesLodErrorIsAHistogramInPixelsAndHitPixelsAreCountedByLevel) {
  Metrics m;
  m.frame_lod(/*bounded=*/true, 0.0, 0.0, {100, 0, 0});    // level 0: exact
  m.frame_lod(/*bounded=*/true, 0.375, 0.25, {60, 30, 10});  // auto within 0.5 px
  m.frame_lod(/*bounded=*/false, 0.0, 0.0, {5, 5});         // fastest: no bound
  const std::string text = m.render_text({});
  EXPECT_TRUE(has_line(text, "# TYPE isowave_frame_lod_max_pixels histogram")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frame_lod_max_pixels_bucket{le=\"0\"} 1")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frame_lod_max_pixels_bucket{le=\"0.25\"} 1")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frame_lod_max_pixels_bucket{le=\"0.5\"} 2")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frame_lod_max_pixels_bucket{le=\"+Inf\"} 2")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frame_lod_max_pixels_sum 0.375")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frame_lod_max_pixels_count 2")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frame_lod_p99_pixels_bucket{le=\"0.25\"} 2")) << text;
  EXPECT_TRUE(has_line(text, "isowave_frames_lod_unbounded_total 1")) << text;
  EXPECT_TRUE(has_line(text, "# TYPE isowave_hit_pixels_by_level_total counter")) << text;
  EXPECT_TRUE(has_line(text, "isowave_hit_pixels_by_level_total{level=\"0\"} 165")) << text;
  EXPECT_TRUE(has_line(text, "isowave_hit_pixels_by_level_total{level=\"1\"} 35")) << text;
  EXPECT_TRUE(has_line(text, "isowave_hit_pixels_by_level_total{level=\"2\"} 10")) << text;
  // The seconds histograms keep their buckets.
  m.frame("still", 0.003, 0.001, 0.0);
  EXPECT_TRUE(has_line(m.render_text({}), "isowave_render_seconds_bucket{quality=\"still\",le=\"0.005\"} 1"));
}

}  // namespace
