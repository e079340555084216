// `isowave bench`: the sweep's axes (--coef-bits, --lod-pixels, the full preset), its one level-0 reference per
// scene, and what the writers make of levels and coefficient widths (bench.md, bench.json, speed_vs_error.svg).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "isowave/bench_report.h"
#include "isowave/bench_sweep.h"

namespace iso::cli {
namespace {

using ::testing::HasSubstr;

std::string validation_message(const BenchArgs& a) {
  try {
    (void)plan_groups(a);
  } catch (const CLI::ValidationError& e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(BenchPlan, CoefBitsIsAnAxisOfEveryGroup) {
  BenchArgs a;
  a.preset = "quick";
  a.coef_bits = {"32", "16", "8", "16"};
  const auto groups = plan_groups(a);
  ASSERT_FALSE(groups.empty());
  for (const auto& g : groups) EXPECT_EQ(g.coef_bits, (std::vector<int>{32, 16, 8}));
  std::map<int, int> per_width;
  for (const auto& c : expand(groups)) ++per_width[c.coef_bits];
  ASSERT_EQ(per_width.size(), 3u);
  EXPECT_EQ(per_width[32], per_width[16]);
  EXPECT_EQ(per_width[32], per_width[8]);
}

TEST(BenchPlan, CoefBitsDefaultsTo32) {
  BenchArgs a;
  a.preset = "table1";
  for (const auto& c : expand(plan_groups(a))) EXPECT_EQ(c.coef_bits, 32);
}

TEST(BenchPlan, CoefBitsRejectsOtherWidthsNamingTheFlag) {
  for (const std::string bad : {"12", "4", "64", "0", "float", "16.0", "", "32x"}) {
    BenchArgs a;
    a.coef_bits = {"32", bad};
    const std::string msg = validation_message(a);
    EXPECT_THAT(msg, HasSubstr("--coef-bits")) << bad;
    EXPECT_THAT(msg, HasSubstr("32 (float), 16 or 8")) << bad;
    EXPECT_THAT(msg, HasSubstr("'" + bad + "'")) << bad;
  }
}

TEST(BenchPlan, LodPixelsAreBudgetsOfTheAutoLevelOnly) {
  BenchArgs a;
  a.datasets = {"synth:torus:16"};
  a.degrees = {"3"};
  a.roots = {"bernstein"};
  a.levels = {"0", "auto"};
  a.lod_pixels = {"0.5", "fastest", "2"};
  const auto configs = expand(plan_groups(a));
  int fixed = 0;
  std::set<double> budgets;
  for (const auto& c : configs) {
    if (c.level == kAutoLevel) {
      budgets.insert(c.lod_pixels);
    } else {
      ++fixed;
      EXPECT_EQ(c.lod_pixels, 0.0);
    }
  }
  EXPECT_EQ(fixed, 1);
  EXPECT_EQ(budgets, (std::set<double>{0.5, 2.0, HUGE_VAL}));
  for (const std::string bad : {"0", "-1", "65", "fast", "1px"}) {
    a.lod_pixels = {bad};
    EXPECT_THAT(validation_message(a), HasSubstr("--lod-pixels")) << bad;
  }
  a.lod_pixels = {"0.5"};
  a.lod_biases = {"1", "16"};
  int autos = 0;
  for (const auto& c : expand(plan_groups(a))) {
    if (c.level == kAutoLevel) {
      ++autos;
      EXPECT_TRUE(c.lod_bias == 1 || c.lod_bias == 16);
    } else {
      EXPECT_EQ(c.lod_bias, 0.0);
    }
  }
  EXPECT_EQ(autos, 2);
  a.lod_biases = {"0"};
  EXPECT_THAT(validation_message(a), HasSubstr("--lod-bias"));
}

// The full preset's multiresolution group: the 256³ foot, degree 3, 512×384, levels 0,1,2,auto × 32,16,8 bits.
TEST(BenchPlan, FullPresetHasTheLevelsAndWidthsGroup) {
  BenchArgs a;
  a.preset = "full";
  const auto configs = expand(plan_groups(a));
  std::set<std::pair<int, int>> seen;  // (level, coef_bits)
  for (const auto& c : configs)
    if (c.dataset.downsample == 1 && c.degree == 3 && c.width == 512 && c.height == 384) seen.insert({c.level, c.coef_bits});
  for (int level : {0, 1, 2, kAutoLevel})
    for (int bits : {32, 16, 8}) EXPECT_TRUE(seen.count({level, bits})) << "level " << level << ", " << bits << " bits";
}

// ------------------------------------------------------------------------------------------ the sweep itself

// A small sweep on the Marschner-Lobb field (high frequencies, so that its coarse levels differ from level 0).
BenchReport small_sweep(const std::vector<std::string>& levels, const std::vector<std::string>& coef_bits) {
  BenchArgs a;
  a.datasets = {"synth:marschner-lobb:32"};
  a.degrees = {"3"};
  a.roots = {"bernstein"};
  a.precisions = {"double"};
  a.levels = levels;
  a.coef_bits = coef_bits;
  a.size = "64x48";
  a.frames = 1;
  a.iso = 0.5;
  BenchReport report;
  run_sweep(expand(plan_groups(a)), report, {}, false);
  return report;
}

const BenchResult& find(const BenchReport& report, const std::string& level, int coef_bits) {
  for (const auto& r : report.results)
    if (r.level == level && r.coef_bits == coef_bits) return r;
  throw std::runtime_error("no result at level " + level + ", " + std::to_string(coef_bits) + " bits");
}

TEST(BenchSweep, EveryConfigurationIsComparedWithLevelZerosFloat64Frame) {
  const BenchReport report = small_sweep({"0", "1"}, {"32"});
  ASSERT_EQ(report.results.size(), 2u);
  const BenchResult& l0 = find(report, "0", 32);
  const BenchResult& l1 = find(report, "1", 32);
  // Level 0 in double, Bernstein, culled, 32 bits: the reference itself.
  EXPECT_TRUE(l0.is_reference);
  EXPECT_EQ(l0.error.max, 0.0);
  EXPECT_EQ(l0.error.holes + l0.error.false_hits, 0u);
  EXPECT_GT(l0.error.reference_hits, 100u);
  // Level 1 at the same settings is not its own reference: against level 0 it is visibly off.
  EXPECT_FALSE(l1.is_reference);
  EXPECT_EQ(l1.error.reference_hits, l0.error.reference_hits);
  EXPECT_GT(l1.error.bad_fraction, 0.05);
  EXPECT_GT(l1.error.median, 1e-3);
  EXPECT_EQ(l1.reference_ms, l0.reference_ms);  // the one reference frame of the scene
}

TEST(BenchSweep, NarrowCoefficientsAreMeasuredAgainstTheFloatTree) {
  const BenchReport report = small_sweep({"0"}, {"8", "16"});  // no 32-bit configuration: its tree still renders the reference
  ASSERT_EQ(report.results.size(), 2u);
  const BenchResult& c8 = find(report, "0", 8);
  const BenchResult& c16 = find(report, "0", 16);
  EXPECT_FALSE(c8.is_reference);
  EXPECT_FALSE(c16.is_reference);
  EXPECT_GT(c8.error.max, 0.0);
  EXPECT_GT(c8.error.p99, c16.error.p99);  // 8-bit rounding is coarser than 16-bit
  EXPECT_LT(c8.resident_bytes, c16.resident_bytes);
}

TEST(BenchSweep, AutoLevelIsAPointWithItsBudget) {
  BenchArgs a;
  a.datasets = {"synth:marschner-lobb:32"};
  a.degrees = {"3"};
  a.roots = {"bernstein"};
  a.levels = {"auto"};
  a.lod_pixels = {"0.5", "fastest"};
  a.size = "64x48";
  a.frames = 1;
  a.iso = 0.5;
  BenchReport report;
  run_sweep(expand(plan_groups(a)), report, {}, false);
  ASSERT_EQ(report.results.size(), 2u);
  std::set<double> budgets;
  for (const auto& r : report.results) {
    EXPECT_EQ(r.level, "auto");
    EXPECT_FALSE(r.is_reference);
    EXPECT_FALSE(r.hit_pixels_by_level.empty());
    budgets.insert(r.lod_pixels);
  }
  EXPECT_EQ(budgets, (std::set<double>{0.5, HUGE_VAL}));
}

// ------------------------------------------------------------------------------------------------ the writers

BenchResult fake_result(const std::string& level, int coef_bits, double ms, double bad, int width = 512, int height = 384) {
  BenchResult r;
  r.dataset = "synth:test";
  r.dataset_name = "test";
  r.dims = {64, 64, 64};
  r.degree = 3;
  r.coef_bits = coef_bits;
  r.resident_bytes = static_cast<std::size_t>(coef_bits) * 1024 * 1024;
  r.roots = "bernstein";
  r.precision = "float";
  r.level = level;
  r.lod_pixels = level == "auto" ? 0.5 : 0.0;
  r.lod_bias = level == "auto" ? 1.0 : 0.0;
  r.width = width;
  r.height = height;
  r.frame_ms = {ms};
  r.time = {ms, ms, ms};
  r.error.reference_hits = 1000;
  r.error.compared = 1000;
  r.error.bad_fraction = bad;
  r.error.median = bad / 10;
  r.error.p99 = bad;
  r.error.max = bad * 2;
  return r;
}

BenchReport fake_report() {
  BenchReport report;
  report.machine.cpu_model = "test cpu";
  report.machine.threads = 2;
  report.preset = "test";
  double ms = 100;
  for (const std::string level : {"0", "1", "2", "auto"})
    for (int bits : {32, 16, 8}) {
      ms *= 0.9;
      report.results.push_back(fake_result(level, bits, ms, 1e-3 * ms));
    }
  report.results.push_back(fake_result("0", 32, 300, 1e-4, 800, 600));  // another image size: a row of its own
  return report;
}

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("iso_bench_test_" + std::to_string(::getpid()) + "_" + name)).string();
}

// An element's data-… attributes.
std::map<std::string, std::string> attributes(const std::string& element) {
  std::map<std::string, std::string> out;
  static const std::regex attr(R"re(data-([a-z-]+)="([^"]*)")re");
  for (auto it = std::sregex_iterator(element.begin(), element.end(), attr); it != std::sregex_iterator(); ++it)
    out[(*it)[1]] = (*it)[2];
  return out;
}

std::vector<std::map<std::string, std::string>> elements_with(const std::string& svg, const std::string& attribute) {
  std::vector<std::map<std::string, std::string>> out;
  static const std::regex element(R"(<(circle|rect|polygon)[^>]*>)");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), element); it != std::sregex_iterator(); ++it) {
    auto a = attributes(it->str());
    if (a.count(attribute)) out.push_back(a);
  }
  return out;
}

TEST(BenchSvg, APointPerConfigurationShapedByLevelFilledByWidth) {
  const BenchReport report = fake_report();
  const std::string path = temp_path("plot.svg");
  write_speed_vs_error_svg(report, path);
  const std::string svg = read_text(path);
  std::filesystem::remove(path);

  // The legend: a shape per level, a fill per width, all different.
  std::map<std::string, std::string> level_shape, width_fill;
  for (const auto& a : elements_with(svg, "legend-level")) level_shape[a.at("legend-level")] = a.at("shape");
  for (const auto& a : elements_with(svg, "legend-coef-bits")) width_fill[a.at("legend-coef-bits")] = a.at("fill");
  ASSERT_EQ(level_shape.size(), 4u);
  ASSERT_EQ(width_fill.size(), 3u);
  std::set<std::string> shapes, fills;
  for (const auto& [level, shape] : level_shape) shapes.insert(shape);
  for (const auto& [bits, fill] : width_fill) fills.insert(fill);
  EXPECT_EQ(shapes.size(), 4u);
  EXPECT_EQ(fills.size(), 3u);
  EXPECT_EQ(level_shape.at("auto"), "star");
  EXPECT_EQ(width_fill.at("32"), "solid");

  // Each configuration once per panel, with its level's shape and its width's fill.
  for (const std::string panel : {"share", "p99"}) {
    std::multiset<std::pair<std::string, std::string>> points;
    for (const auto& a : elements_with(svg, "panel")) {
      if (a.at("panel") != panel) continue;
      EXPECT_EQ(a.at("shape"), level_shape.at(a.at("level"))) << panel << " level " << a.at("level");
      EXPECT_EQ(a.at("fill"), width_fill.at(a.at("coef-bits"))) << panel << " " << a.at("coef-bits") << " bits";
      points.insert({a.at("level"), a.at("coef-bits")});
    }
    EXPECT_EQ(points.size(), report.results.size()) << panel;
    for (const auto& r : report.results)
      EXPECT_GE(points.count({r.level, std::to_string(r.coef_bits)}), 1u) << panel << " level " << r.level << ", " << r.coef_bits;
    EXPECT_EQ(points.count({"0", "32"}), 2u) << panel;  // 512x384 and 800x600
  }
  // One row per image size.
  const auto has = [&](const std::string& text) { return svg.find(text) != std::string::npos; };
  EXPECT_TRUE(has(">512x384: 12 configurations<"));
  EXPECT_TRUE(has(">800x600: 1 configuration<"));
  EXPECT_TRUE(has("level 0, 32-bit (float) coefficients"));  // the caption names the reference
}

TEST(BenchTable, CarriesCoefBitsAndResidentBytes) {
  const BenchReport report = fake_report();
  const std::string md_path = temp_path("bench.md"), json_path = temp_path("bench.json");
  write_bench_markdown(report, md_path);
  write_bench_json(report, json_path);
  const std::string md = read_text(md_path);
  const nlohmann::json j = nlohmann::json::parse(read_text(json_path));
  std::filesystem::remove(md_path);
  std::filesystem::remove(json_path);

  EXPECT_THAT(md, HasSubstr("| degree | coef bits | tree MiB |"));
  EXPECT_THAT(md, HasSubstr("| 3 | 16 | 16.0 |"));
  EXPECT_THAT(md, HasSubstr("| 3 | 8 | 8.0 |"));
  EXPECT_THAT(md, HasSubstr("Reference: one frame per scene, bernstein, double, level 0, 32-bit"));
  EXPECT_THAT(md, HasSubstr("| auto ≤0.5px (0) |"));

  ASSERT_EQ(j.at("configurations").size(), report.results.size());
  for (std::size_t i = 0; i < report.results.size(); ++i) {
    const auto& c = j.at("configurations").at(i);
    EXPECT_EQ(c.at("coef_bits").get<int>(), report.results[i].coef_bits);
    EXPECT_EQ(c.at("resident_bytes").get<std::size_t>(), report.results[i].resident_bytes);
    EXPECT_EQ(c.at("tree").at("coef_bits").get<int>(), report.results[i].coef_bits);
  }
  EXPECT_EQ(j.at("reference").at("level").get<int>(), 0);
  EXPECT_EQ(j.at("reference").at("coef_bits").get<int>(), 32);
}

}  // namespace
}  // namespace iso::cli
