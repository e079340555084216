// `isowave bench`: speed against error. The flags; the sweep itself is bench_sweep.cpp, the writers for
// bench.json, bench.md and speed_vs_error.svg bench_report.cpp.
#include <memory>

#include "isowave/bench_sweep.h"
#include "isowave/commands.h"

namespace iso::cli {

void register_bench(CLI::App& app) {
  auto a = std::make_shared<BenchArgs>();
  CLI::App* sub = app.add_subcommand("bench", "Speed against error: time a sweep of renderer settings and compare each "
                                              "frame with the float64 level-0 reference of its scene");
  sub->footer("Reference: every configuration is compared with one frame per (dataset, degree, camera, isovalue): "
              "bernstein, double, level 0, 32-bit coefficients, culling on. Coarse levels, auto and 16/8-bit "
              "coefficients thus show their error against the finest field.");
  sub->add_option("--preset", a->preset, "table1 (the paper's Table 1), quick (the default), full (both, the 256³ foot, "
                                         "and on it levels 0,1,2,auto (0.5 px and fastest, bias 1 and 16) x coef-bits "
                                         "32,16,8 at 512x384)");
  sub->add_option("--dataset", a->datasets, "Volume file(s) or synth:NAME[:N] (replaces the preset's foot)");
  sub->add_option("--downsample", a->downsamples, "Block-average factor(s), each crossed with every dataset")->delimiter(',');
  sub->add_option("--degrees", a->degrees, "Spline degrees, e.g. 1,2,3")->delimiter(',');
  sub->add_option("--coef-bits", a->coef_bits, "Coefficient widths, e.g. 32,16,8: float32 or 16-/8-bit fixed point "
                                                "(one tree per degree and width)")
      ->delimiter(',');
  sub->add_option("--roots", a->roots, "Root finders: bernstein,sturm,march")->delimiter(',');
  sub->add_option("--precision", a->precisions, "Per-ray arithmetic: float,double")->delimiter(',');
  sub->add_option("--levels", a->levels, "Resolution levels: numbers and/or auto (see --lod-pixels, --lod-bias)")->delimiter(',');
  sub->add_option("--lod-pixels", a->lod_pixels, "Auto level's error budgets in pixels and/or fastest (auto "
                                                  "configurations only; default 0.5)")
      ->delimiter(',');
  sub->add_option("--lod-bias", a->lod_biases, "Auto level's start-level biases, e.g. 1,16 (auto configurations only; "
                                                "default 1: start where a cell is below 1 pixel)")
      ->delimiter(',');
  sub->add_option("--culling", a->cullings, "Min/max culling: on,off")->delimiter(',');
  sub->add_option("--steps", a->steps, "March steps in voxels (march configurations only), e.g. 0.5,0.25,0.1")->delimiter(',');
  sub->add_option("--iso", a->iso, "Isovalue (default: 80 for the foot presets, Otsu's threshold for --dataset)");
  sub->add_option("--size", a->size, "Image size WxH (default 800x600; full's level/coef-bits group 512x384)");
  sub->add_option("--frames", a->frames, "Timed frames per configuration after one warm-up (default 5, quick 3; "
                                         "halved with culling off)")
      ->check(CLI::Range(1, 100000));
  sub->add_option("--out", a->out, "Output directory for bench.json, bench.md, speed_vs_error.svg")->capture_default_str();
  sub->callback([a] { run_bench(*a); });
}

}  // namespace iso::cli
