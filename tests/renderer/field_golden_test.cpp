// The continuous field against scipy's float64 values (../shared/golden/field_*.json, CONVENTIONS §2):
// max abs error ≤ 1e-4 × the value range with float32 coefficients, in both modes and all three degrees.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <ostream>
#include <nlohmann/json.hpp>

#include "iso/render_tree.h"
#include "iso/volume.h"
#include "support/test_support.h"

namespace iso {
namespace {

struct FieldCase {
  std::string dataset;
  int degree;
};

// Printed as "neghip_d3" so test names and ctest entries stay short and stable.
void PrintTo(const FieldCase& c, std::ostream* os) { *os << c.dataset << "_d" << c.degree; }

class GoldenField : public ::testing::TestWithParam<FieldCase> {};

TEST_P(GoldenField, MatchesScipyInBothModes) {
  ISO_REQUIRE_SHARED();
  const FieldCase fc = GetParam();
  std::ifstream in(test::shared_path("golden/field_" + fc.dataset + "_d" + std::to_string(fc.degree) + ".json"));
  ASSERT_TRUE(in) << "missing golden file";
  const nlohmann::json g = nlohmann::json::parse(in);
  const Volume v = load_volume(test::shared_path(g["volume"].get<std::string>()));
  ASSERT_EQ(v.dims[0], g["dims"][0].get<int>());
  const auto range = v.value_range();
  const double tol = 1e-4 * (static_cast<double>(range[1]) - range[0]);
  for (SplineMode mode : {SplineMode::interpolate, SplineMode::approximate}) {
    BuildOptions opt;
    opt.degree = fc.degree;
    opt.mode = mode;
    opt.levels = 0;
    auto tree = RenderTree::build(v, opt);
    const auto& pts = g["points_index_space"];
    const auto& ref = g[mode == SplineMode::interpolate ? "values_interpolate" : "values_approximate"];
    double worst = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const double f = tree->evaluate(0, pts[i][0].get<double>(), pts[i][1].get<double>(), pts[i][2].get<double>());
      worst = std::max(worst, std::fabs(f - ref[i].get<double>()));
    }
    EXPECT_LE(worst, tol) << fc.dataset << " d" << fc.degree << " " << to_string(mode) << ": max abs error " << worst;
  }
}

INSTANTIATE_TEST_SUITE_P(AllDatasets, GoldenField,
                         ::testing::Values(FieldCase{"bucky", 1}, FieldCase{"bucky", 2}, FieldCase{"bucky", 3},
                                           FieldCase{"carotid", 1}, FieldCase{"carotid", 2}, FieldCase{"carotid", 3},
                                           FieldCase{"headsq_quarter", 1}, FieldCase{"headsq_quarter", 2},
                                           FieldCase{"headsq_quarter", 3}, FieldCase{"hydrogen_atom", 1},
                                           FieldCase{"hydrogen_atom", 2}, FieldCase{"hydrogen_atom", 3},
                                           FieldCase{"neghip", 1}, FieldCase{"neghip", 2}, FieldCase{"neghip", 3}),
                         [](const auto& param_info) {
                           return param_info.param.dataset + "_d" + std::to_string(param_info.param.degree);
                         });

}  // namespace
}  // namespace iso
