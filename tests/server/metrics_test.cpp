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

}  // namespace
