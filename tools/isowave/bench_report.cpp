// The writers behind `isowave bench`: bench.json (everything), bench.md (the table readers look at) and
// speed_vs_error.svg (the trade-off plot, drawn by hand so the tool needs no plotting library).
#include "isowave/bench_report.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace iso::cli {
namespace {

// printf-style, with the format checked at each call site.
[[gnu::format(printf, 1, 2)]] std::string format(const char* fmt, ...) {
  char buf[64];
  va_list args;
  va_start(args, fmt);
  std::vsnprintf(buf, sizeof buf, fmt, args);
  va_end(args);
  return buf;
}

// Writing to NAME.tmp and renaming means a plot viewer or a script polling the results directory never reads a
// half-written file, even though the sweep rewrites all three after every configuration.
void write_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw std::runtime_error(tmp + ": cannot open for writing");
    f << text;
    f.flush();
    if (!f) throw std::runtime_error(tmp + ": write failed");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error(path + ": cannot replace (" + ec.message() + ")");
}

nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

// "auto ≤0.5px (0–2)": the budget, and the levels the hits came from (the tiles' start levels without hits).
std::string level_text(const BenchResult& r) {
  if (r.level != "auto") return r.level;
  int lo = r.level_min, hi = r.level_max;
  bool any = false;
  for (std::size_t lv = 0; lv < r.hit_pixels_by_level.size(); ++lv)
    if (r.hit_pixels_by_level[lv] > 0) {
      if (!any) lo = static_cast<int>(lv);
      hi = static_cast<int>(lv), any = true;
    }
  std::string budget = std::isfinite(r.lod_pixels) ? format("≤%gpx", r.lod_pixels) : std::string("fastest");
  if (r.lod_bias != 1.0) budget += format(" bias %g", r.lod_bias);
  if (lo == hi) return "auto " + budget + " (" + std::to_string(lo) + ")";
  return "auto " + budget + " (" + std::to_string(lo) + "–" + std::to_string(hi) + ")";
}

std::string mib_text(std::size_t bytes) { return format("%.1f", static_cast<double>(bytes) / (1024.0 * 1024.0)); }

std::string dims_text(const std::array<int, 3>& d) {
  return std::to_string(d[0]) + "×" + std::to_string(d[1]) + "×" + std::to_string(d[2]);
}

// "128³" for the cubes the presets use, "256×256×128" otherwise: legend space is short.
std::string compact_dims(const std::array<int, 3>& d) {
  if (d[0] == d[1] && d[1] == d[2]) return std::to_string(d[0]) + "³";
  return dims_text(d);
}

// Errors span many decades (1e-6 for float Bernstein, ~0.1 for a coarse march), so three significant digits.
std::string error_text(double v) {
  if (!std::isfinite(v)) return "—";
  if (v == 0) return "0";
  return format("%.3g", v);
}

std::string ms_text(double ms) { return format(ms < 10 ? "%.3f" : ms < 1000 ? "%.1f" : "%.0f", ms); }

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace

MachineInfo probe_machine() {
  MachineInfo m;
  m.threads = std::thread::hardware_concurrency();
  m.cpu_model = "unknown";
  std::ifstream cpuinfo("/proc/cpuinfo");
  for (std::string line; std::getline(cpuinfo, line);) {
    if (line.rfind("model name", 0) != 0) continue;
    auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string name = line.substr(colon + 1);
    name.erase(0, name.find_first_not_of(" \t"));
    if (!name.empty()) m.cpu_model = name;
    break;
  }
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) == 0) m.hostname = host;
  std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char date[32];
  std::strftime(date, sizeof date, "%Y-%m-%dT%H:%M:%SZ", &utc);
  m.date = date;
  return m;
}

double percentile_nearest_rank(std::vector<double>& v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size())));
  const std::size_t k = std::clamp<std::size_t>(rank, 1, v.size()) - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// ---------------------------------------------------------------------------------------------------- bench.json

void write_bench_json(const BenchReport& report, const std::string& path) {
  nlohmann::json j;
  j["machine"] = {{"cpu_model", report.machine.cpu_model},
                  {"hostname", report.machine.hostname},
                  {"hardware_concurrency", report.machine.threads}};
  j["date"] = report.machine.date;
  j["preset"] = report.preset;
  j["complete"] = report.complete;
  j["elapsed_s"] = report.elapsed_s;
  j["error_definition"] =
      std::string("per pixel |s - s_ref| * |dir / spacing| (level-0 voxels), s = depth along the unit ray; reference = ") +
      kReferenceDescription + "; statistics over pixels where both hit; p99 = nearest rank";
  j["reference"] = {{"roots", "bernstein"}, {"precision", "double"}, {"level", 0}, {"coef_bits", 32}, {"culling", true}};
  auto& configs = j["configurations"] = nlohmann::json::array();
  for (const auto& r : report.results) {
    nlohmann::json c;
    c["dataset"] = {{"path", r.dataset}, {"name", r.dataset_name}, {"downsample", r.downsample},
                    {"dims", r.dims}, {"spacing", r.spacing}};
    c["tree"] = {{"load_ms", r.load_ms}, {"build_ms", r.build_ms}, {"resident_bytes", r.resident_bytes},
                 {"levels", r.tree_levels}, {"coef_bits", r.coef_bits}};
    c["degree"] = r.degree;
    c["coef_bits"] = r.coef_bits;
    c["resident_bytes"] = r.resident_bytes;
    c["roots"] = r.roots;
    c["march_step"] = r.is_march() ? nlohmann::json(r.step) : nlohmann::json(nullptr);
    c["precision"] = r.precision;
    c["level"] = r.level;
    c["lod_pixels"] = r.level != "auto"           ? nlohmann::json(nullptr)
                      : std::isfinite(r.lod_pixels) ? nlohmann::json(r.lod_pixels)
                                                    : nlohmann::json("fastest");
    c["lod_bias"] = r.level != "auto" ? nlohmann::json(nullptr) : nlohmann::json(r.lod_bias);
    c["level_used"] = {{"min", r.level_min}, {"max", r.level_max}, {"hit_pixels_by_level", r.hit_pixels_by_level},
                       {"lod_max_px", r.lod_max_px}};
    c["culling"] = r.culling;
    c["width"] = r.width;
    c["height"] = r.height;
    c["iso"] = r.iso;
    c["is_reference"] = r.is_reference;
    c["frame_ms"] = {{"median", r.time.median}, {"min", r.time.min}, {"max", r.time.max},
                     {"frames", r.frame_ms.size()}, {"all", r.frame_ms}};
    c["fps"] = r.fps();
    c["mrays_per_s"] = r.mrays_per_s;
    c["counts"] = {{"rays", r.rays}, {"hit_pixels", r.hit_pixels}, {"nodes_tested", r.nodes},
                   {"cells_tested", r.cells}, {"polynomials_solved", r.polys}, {"roots_found", r.roots_found}};
    c["depth_error_voxels"] = {{"median", number_or_null(r.error.median)}, {"p99", number_or_null(r.error.p99)},
                               {"max", number_or_null(r.error.max)}, {"compared_pixels", r.error.compared},
                               {"holes", r.error.holes}, {"false_hits", r.error.false_hits},
                               {"reference_hits", r.error.reference_hits},
                               {"over_1e-3", r.error.over_tolerance}, {"bad_fraction", r.error.bad_fraction},
                               {"float32_resolution", number_or_null(r.error.resolution)}};
    c["reference_ms"] = r.reference_ms;
    configs.push_back(std::move(c));
  }
  j["skipped"] = report.skipped;
  write_atomically(path, j.dump(2) + "\n");
}

// ------------------------------------------------------------------------------------------------------ bench.md

void write_bench_markdown(const BenchReport& report, const std::string& path) {
  std::ostringstream md;
  const auto& m = report.machine;
  md << "# isowave bench\n\n";
  md << "- Machine: " << m.cpu_model << " (" << m.threads << " hardware threads)"
     << (m.hostname.empty() ? "" : ", host " + m.hostname) << "\n";
  md << "- Date: " << m.date << "; preset: " << report.preset << "; " << report.results.size() << " configurations in "
     << format("%.0f", report.elapsed_s) << " s" << (report.complete ? "" : " (sweep still running)") << "\n";
  md << "- Times: median of the timed frames after one warm-up (counts, min and max in bench.json).\n";
  md << "- Reference: one frame per scene, " << kReferenceDescription
     << " (marked \"(ref)\"): coarse levels, auto and 16/8-bit coefficients are measured against the finest field.\n";
  md << "- Error: depth against that reference, in level-0 voxels, over pixels where both hit; holes = reference hit, "
        "configuration missed; false hits = the reverse; bad px = share of the surface off by > 1e-3 voxel, missed or "
        "invented. Tree MiB: the tree's resident bytes (all levels).\n";
  double res_lo = 1e300, res_hi = 0;
  for (const auto& r : report.results)
    if (std::isfinite(r.error.resolution)) res_lo = std::min(res_lo, r.error.resolution), res_hi = std::max(res_hi, r.error.resolution);
  if (res_hi > 0)
    md << "- The depth buffer is float32: its resolution here (median ulp(s) in voxels) is " << error_text(res_lo)
       << (res_hi > res_lo * 1.001 ? "–" + error_text(res_hi) : std::string()) << ", so errors within a few of that are "
       << "the stored depth's rounding, not the root finder.\n";
  md << "\n";
  md << "| dataset | dims | degree | coef bits | tree MiB | roots | step | precision | level | culling | size | median ms "
        "| fps | Mrays/s | err median | err p99 | err max | holes | false hits | bad px |\n";
  md << "|---|---|--:|--:|--:|---|--:|---|---|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|\n";
  for (const auto& r : report.results) {
    md << "| " << r.dataset_name << " | " << dims_text(r.dims) << " | " << r.degree << " | " << r.coef_bits << " | "
       << mib_text(r.resident_bytes) << " | " << r.roots << " | "
       << (r.is_march() ? format("%g", r.step) : std::string("—")) << " | " << r.precision
       << (r.is_reference ? " (ref)" : "") << " | " << level_text(r) << " | " << (r.culling ? "on" : "off") << " | "
       << r.width << "x" << r.height << " | " << ms_text(r.time.median) << " | " << format("%.1f", r.fps()) << " | "
       << format("%.2f", r.mrays_per_s) << " | " << error_text(r.error.median) << " | " << error_text(r.error.p99)
       << " | " << error_text(r.error.max) << " | " << r.error.holes << " | " << r.error.false_hits << " | "
       << format("%.2e", r.error.bad_fraction) << " |\n";
  }
  if (!report.skipped.empty()) {
    md << "\nSkipped:\n\n";
    for (const auto& s : report.skipped) md << "- " << s << "\n";
  }
  write_atomically(path, md.str());
}
// ------------------------------------------------------------------------------------------- speed_vs_error.svg

namespace {

// Zero error (the reference itself, or a finder that lands on the same float root) has no place on a log axis.
constexpr double kErrorFloor = 1e-7;

struct LogAxis {
  double lo = 0, hi = 1;  // log10 of the values at the two ends
  double pixel_lo = 0, pixel_hi = 1;
  double map(double v) const {
    const double t = (std::log10(v) - lo) / (hi - lo);
    return pixel_lo + t * (pixel_hi - pixel_lo);
  }
  bool contains(double v) const { return std::log10(v) >= lo - 1e-9 && std::log10(v) <= hi + 1e-9; }
  bool short_span() const { return hi - lo <= 2.5; }  // few decades: label 2 and 5 as well
};

// The data range padded by 6% each side (no marker sits on the frame), and at least one decade wide so that
// there is always a labelled decade tick inside.
LogAxis make_axis(double vmin, double vmax, double pixel_lo, double pixel_hi) {
  LogAxis a;
  if (!(vmin > 0) || !(vmax >= vmin)) vmin = 1, vmax = 10;
  a.lo = std::log10(vmin);
  a.hi = std::log10(vmax);
  if (a.hi - a.lo < 1) {
    const double mid = 0.5 * (a.lo + a.hi);
    a.lo = mid - 0.5, a.hi = mid + 0.5;
  }
  const double pad = 0.06 * (a.hi - a.lo);
  a.lo -= pad, a.hi += pad;
  a.pixel_lo = pixel_lo;
  a.pixel_hi = pixel_hi;
  return a;
}

std::string tick_label(double mantissa, int decade) {
  if (decade >= -3 && decade <= 4) return format("%g", mantissa * std::pow(10.0, decade));
  return format("%g", mantissa) + "e" + std::to_string(decade);
}

// A marker's shape says its level, its fill its coefficient width; its colour is its series (finder · precision).
enum class Shape { circle, square, triangle, diamond, triangle_down, hexagon, star };
enum class Fill { solid, light, hollow };

const char* shape_name(Shape s) {
  switch (s) {
    case Shape::circle: return "circle";
    case Shape::square: return "square";
    case Shape::triangle: return "triangle";
    case Shape::diamond: return "diamond";
    case Shape::triangle_down: return "triangle-down";
    case Shape::hexagon: return "hexagon";
    default: return "star";
  }
}
const char* fill_name(Fill f) { return f == Fill::solid ? "solid" : f == Fill::light ? "light" : "hollow"; }

// Level 0, 1, 2, … as circle, square, triangle, diamond, down triangle, hexagon (then again); auto a star.
Shape level_shape(const std::string& level) {
  if (level == "auto") return Shape::star;
  static const Shape fixed[] = {Shape::circle, Shape::square, Shape::triangle, Shape::diamond, Shape::triangle_down, Shape::hexagon};
  int n = 0;
  try {
    n = std::stoi(level);
  } catch (const std::exception&) {
  }
  return fixed[static_cast<std::size_t>(std::max(n, 0)) % 6];
}
// 32-bit float coefficients filled, 16-bit fixed point lightly, 8-bit hollow: the fewer bits, the emptier.
Fill coef_fill(int bits) { return bits >= 32 ? Fill::solid : bits >= 16 ? Fill::light : Fill::hollow; }
std::string coef_text(int bits) { return std::to_string(bits) + "-bit " + (bits >= 32 ? "float" : "fixed point"); }

std::string level_legend(const std::string& level) { return level == "auto" ? "auto (error-bounded)" : "level " + level; }

// The auto level's label: "≤0.5px", "fastest", with " b16" where the start-level bias is not 1.
std::string budget_text(double px, double bias) {
  return (std::isfinite(px) ? format("≤%gpx", px) : std::string("fastest")) + (bias != 1.0 ? format(" b%g", bias) : "");
}

// `attrs` (data-… attributes) go on the element, so that a reader or a test can tell what each marker stands for.
std::string marker(Shape shape, Fill fill, double x, double y, const std::string& colour, const std::string& attrs) {
  std::ostringstream s;
  s.precision(5);
  const double r = 4.5;
  const auto polygon = [&](const std::vector<std::array<double, 2>>& pts) {
    s << "<polygon points=\"";
    for (const auto& p : pts) s << x + p[0] * r << "," << y + p[1] * r << " ";
    s << "\"";
  };
  switch (shape) {
    case Shape::circle: s << "<circle cx=\"" << x << "\" cy=\"" << y << "\" r=\"" << r << "\""; break;
    case Shape::square:
      s << "<rect x=\"" << x - 0.9 * r << "\" y=\"" << y - 0.9 * r << "\" width=\"" << 1.8 * r << "\" height=\"" << 1.8 * r << "\"";
      break;
    case Shape::triangle: polygon({{0, -1.25}, {-1.15, 0.85}, {1.15, 0.85}}); break;
    case Shape::triangle_down: polygon({{0, 1.25}, {-1.15, -0.85}, {1.15, -0.85}}); break;
    case Shape::diamond: polygon({{0, -1.3}, {1.3, 0}, {0, 1.3}, {-1.3, 0}}); break;
    case Shape::hexagon: {
      std::vector<std::array<double, 2>> pts;
      for (int k = 0; k < 6; ++k) pts.push_back({1.1 * std::cos(k * std::numbers::pi / 3), 1.1 * std::sin(k * std::numbers::pi / 3)});
      polygon(pts);
      break;
    }
    case Shape::star: {
      std::vector<std::array<double, 2>> pts;
      for (int k = 0; k < 10; ++k) {
        const double a = -std::numbers::pi / 2 + k * std::numbers::pi / 5, rr = k % 2 ? 0.62 : 1.55;
        pts.push_back({rr * std::cos(a), rr * std::sin(a)});
      }
      polygon(pts);
      break;
    }
  }
  switch (fill) {
    case Fill::solid: s << " fill=\"" << colour << "\" stroke=\"white\" stroke-width=\"0.8\""; break;
    case Fill::light: s << " fill=\"" << colour << "\" fill-opacity=\"0.3\" stroke=\"" << colour << "\" stroke-width=\"1.4\""; break;
    case Fill::hollow: s << " fill=\"white\" stroke=\"" << colour << "\" stroke-width=\"1.4\""; break;
  }
  s << " data-shape=\"" << shape_name(shape) << "\" data-fill=\"" << fill_name(fill) << "\"" << attrs << "/>\n";
  return s.str();
}

struct Point {
  std::size_t section;  // which image size's row
  double x;             // median ms
  double y[2];          // the two panels' errors: wrong-pixel share, p99 in voxels (NaN: nothing compared)
  int degree;
  double step;          // march only
  bool march;
  std::string level;    // "0", "1", … or "auto"
  double lod_pixels;    // auto only
  double lod_bias;      // auto only
  int coef_bits;
  std::string label;    // filled once the series is known (collect_series)
  std::string line;     // points joined by a line share this key
  double order;         // position along that line
};

struct Box {
  double x0, y0, x1, y1;
};
double overlap(const Box& a, const Box& b) {
  const double w = std::min(a.x1, b.x1) - std::max(a.x0, b.x0), h = std::min(a.y1, b.y1) - std::max(a.y0, b.y0);
  return w > 0 && h > 0 ? w * h : 0.0;
}

struct Series {
  std::string name;    // roots · precision: the legend's first line
  std::string detail;  // what else sets it apart (dataset, culling, its one degree): the legend's second line
  std::vector<Point> points;
};

const char* const kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2"};
constexpr std::size_t kColourCount = 8;
// Series beyond the eighth reuse the colours with a dashed line.
std::string colour_of(std::size_t i) { return kColours[i % kColourCount]; }
std::string dash_of(std::size_t i) { return i / kColourCount % 2 ? " stroke-dasharray=\"5,3\"" : ""; }

// The two panels of a row: what their y axis shows.
constexpr int kPanels = 2;
const char* const kPanelNames[kPanels] = {"share", "p99"};
const char* const kPanelTitles[kPanels] = {"wrong pixels: > 1e-3 voxel, holes, false hits (share, log)",
                                           "p99 depth error where both hit, voxels (log)"};

// One row per image size, most configurations first: times at 512x384 and 800x600 are not comparable.
struct Section {
  std::pair<int, int> size;
  std::size_t count = 0;
};

// The points to plot, grouped into series, with what was left out or clamped (for the caption).
struct PlotData {
  std::vector<Section> sections;
  std::vector<Series> series;
  std::vector<std::string> levels;  // in legend order: 0, 1, 2, …, auto
  std::vector<int> coef_bits;       // 32, 16, 8
  std::size_t no_overlap = 0, clamped = 0;
};

PlotData collect_series(const BenchReport& report) {
  PlotData d;
  std::map<std::string, int> datasets;  // name + dims → count, to know whether series must name their dataset
  for (const auto& r : report.results) ++datasets[r.dataset_name + " " + dims_text(r.dims)];
  for (const auto& r : report.results) {
    auto sec = std::find_if(d.sections.begin(), d.sections.end(), [&](const Section& s) { return s.size == std::pair{r.width, r.height}; });
    if (sec == d.sections.end()) sec = d.sections.insert(d.sections.end(), Section{{r.width, r.height}, 0});
    ++sec->count;
  }
  std::stable_sort(d.sections.begin(), d.sections.end(), [](const Section& a, const Section& b) { return a.count > b.count; });

  for (const auto& r : report.results) {
    if (r.error.reference_hits + r.error.false_hits == 0 || !(r.time.median > 0)) { ++d.no_overlap; continue; }
    const std::string name = r.roots + " · " + r.precision;
    std::string detail;
    const auto add = [&](const std::string& part) { detail += (detail.empty() ? "" : ", ") + part; };
    if (datasets.size() > 1) add(r.dataset_name + " " + compact_dims(r.dims));
    if (!r.culling) add("no culling");
    auto it = std::find_if(d.series.begin(), d.series.end(), [&](const Series& x) { return x.name == name && x.detail == detail; });
    if (it == d.series.end()) it = d.series.insert(d.series.end(), Series{name, detail, {}});
    Point p{};
    p.section = static_cast<std::size_t>(
        std::find_if(d.sections.begin(), d.sections.end(), [&](const Section& s) { return s.size == std::pair{r.width, r.height}; }) -
        d.sections.begin());
    p.x = r.time.median;
    // The share of wrong pixels: unlike p99, which sits at the float32 depth resolution for every exact finder
    // at level 0, it sees holes, false hits and the tail; p99 tells the coarse levels and narrow widths apart.
    p.y[0] = std::max(r.error.bad_fraction, kErrorFloor);
    p.y[1] = std::isfinite(r.error.p99) ? std::max(r.error.p99, kErrorFloor) : NAN;
    d.clamped += (r.error.bad_fraction < kErrorFloor) + (std::isfinite(r.error.p99) && r.error.p99 < kErrorFloor);
    p.degree = r.degree;
    p.step = r.step;
    p.march = r.is_march();
    p.level = r.level;
    p.lod_pixels = r.lod_pixels;
    p.lod_bias = r.lod_bias;
    p.coef_bits = r.coef_bits;
    // March: one line per degree through its steps (coarse to fine); the exact finders: one line through degrees;
    // each per section, level (and budget) and coefficient width.
    p.line = std::to_string(p.section) + "/" + (p.march ? std::to_string(r.degree) : "") + "/" + r.level + "/" +
             format("%g/%g", r.lod_pixels, r.lod_bias) + "/" + std::to_string(r.coef_bits);
    p.order = p.march ? -r.step : static_cast<double>(r.degree);
    it->points.push_back(p);
    if (std::find(d.levels.begin(), d.levels.end(), r.level) == d.levels.end()) d.levels.push_back(r.level);
    if (std::find(d.coef_bits.begin(), d.coef_bits.end(), r.coef_bits) == d.coef_bits.end()) d.coef_bits.push_back(r.coef_bits);
  }
  std::sort(d.levels.begin(), d.levels.end(), [](const std::string& a, const std::string& b) {
    if (a == "auto" || b == "auto") return b == "auto" && a != "auto";
    return std::stoi(a) < std::stoi(b);
  });
  std::sort(d.coef_bits.begin(), d.coef_bits.end(), std::greater<>());

  // A series of one degree says it once in the legend instead of at every marker.
  for (auto& se : d.series) {
    bool one_degree = true;
    for (const auto& p : se.points) one_degree = one_degree && p.degree == se.points.front().degree;
    if (one_degree) se.detail += (se.detail.empty() ? "" : ", ") + std::string("d") + std::to_string(se.points.front().degree);
    for (auto& p : se.points) {
      std::string label;
      const auto add = [&](const std::string& part) { label += (label.empty() ? "" : " ") + part; };
      if (!one_degree) add("d" + std::to_string(p.degree));
      if (p.march) add("s" + format("%g", p.step));
      if (p.level == "auto") add(budget_text(p.lod_pixels, p.lod_bias));
      p.label = label;
    }
  }
  return d;
}

// The page: a row of two panels per section, the legend to the right, the caption below.
constexpr double kLeft = 80, kPanelW = 400, kGap = 95, kPanelH = 290, kTop = 70, kRowH = 390, kLegendW = 270;
constexpr double kWidth = kLeft + 2 * kPanelW + kGap + 40 + kLegendW;
constexpr double kCaptionH = 125;

// The rows, or the legend where it is longer.
double page_height(const PlotData& d) {
  double legend = 40 + 36 + 36;
  for (const auto& se : d.series) legend += se.detail.empty() ? 20 : 34;
  legend += 19 * static_cast<double>(d.levels.size() + d.coef_bits.size());
  const double rows = kRowH * static_cast<double>(std::max<std::size_t>(d.sections.size(), 1));
  return kTop + std::max(rows, legend) + kCaptionH;
}

void svg_title(std::ostringstream& s, const BenchReport& report, double height) {
  const double W = kWidth, H = height;
  s << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W
    << " " << H << "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << W / 2 << "\" y=\"28\" text-anchor=\"middle\" font-size=\"17\" font-weight=\"bold\">"
    << xml_escape("Speed against error — " + report.machine.cpu_model + " (" + std::to_string(report.machine.threads) +
                  " threads)")
    << "</text>\n";
  s << "<text x=\"" << W / 2 << "\" y=\"48\" text-anchor=\"middle\" font-size=\"12\" fill=\"#555\">"
    << xml_escape("isowave bench, preset " + report.preset + ", " + report.machine.date +
                  (report.complete ? "" : " (sweep still running)"))
    << "</text>\n";
}

// Grid and ticks: a labelled line per decade, unlabelled minor ticks at 2..9; a short axis also labels 2 and 5.
void svg_axes(std::ostringstream& s, const LogAxis& ax, const LogAxis& ay, const char* y_title) {
  const double x0 = ax.pixel_lo, x1 = ax.pixel_hi, y0 = ay.pixel_lo, y1 = ay.pixel_hi;
  s << "<g font-size=\"11\" fill=\"#333\">\n";
  for (int d = static_cast<int>(std::floor(ax.lo)); d <= static_cast<int>(std::ceil(ax.hi)); ++d) {
    for (int m = 1; m <= 9; ++m) {
      if (!ax.contains(m * std::pow(10.0, d))) continue;
      const double px = ax.map(m * std::pow(10.0, d));
      const bool major = m == 1, labelled = major || (ax.short_span() && (m == 2 || m == 5));
      s << "<line x1=\"" << px << "\" y1=\"" << y0 << "\" x2=\"" << px << "\" y2=\"" << (major ? y1 : y0 - 4)
        << "\" stroke=\"" << (major ? "#ddd" : "#888") << "\"/>\n";
      if (labelled) s << "<text x=\"" << px << "\" y=\"" << y0 + 17 << "\" text-anchor=\"middle\">" << tick_label(m, d) << "</text>\n";
    }
  }
  for (int d = static_cast<int>(std::floor(ay.lo)); d <= static_cast<int>(std::ceil(ay.hi)); ++d) {
    for (int m = 1; m <= 9; ++m) {
      if (!ay.contains(m * std::pow(10.0, d))) continue;
      const double py = ay.map(m * std::pow(10.0, d));
      const bool major = m == 1, labelled = major || (ay.short_span() && (m == 2 || m == 5));
      s << "<line x1=\"" << x0 << "\" y1=\"" << py << "\" x2=\"" << (major ? x1 : x0 + 4) << "\" y2=\"" << py
        << "\" stroke=\"" << (major ? "#ddd" : "#888") << "\"/>\n";
      if (labelled) s << "<text x=\"" << x0 - 7 << "\" y=\"" << py + 4 << "\" text-anchor=\"end\">" << tick_label(m, d) << "</text>\n";
    }
  }
  s << "</g>\n";
  s << "<rect x=\"" << x0 << "\" y=\"" << y1 << "\" width=\"" << x1 - x0 << "\" height=\"" << y0 - y1
    << "\" fill=\"none\" stroke=\"#333\"/>\n";
  s << "<text x=\"" << (x0 + x1) / 2 << "\" y=\"" << y0 + 38 << "\" text-anchor=\"middle\" font-size=\"12\">"
    << "median time per frame, ms (log)</text>\n";
  s << "<text transform=\"translate(" << x0 - 55 << " " << (y0 + y1) / 2 << ") rotate(-90)\" text-anchor=\"middle\" "
    << "font-size=\"12\">" << xml_escape(y_title) << "</text>\n";
}

// One panel: lines first, then markers and labels on top of them. Labels go greedily to the first of a few spots
// around their point that overlaps no marker or earlier label: configurations of similar speed and error cluster,
// and stacked labels are unreadable.
void svg_panel(std::ostringstream& s, const PlotData& d, std::size_t section, int panel, const LogAxis& ax, const LogAxis& ay) {
  const auto visible = [&](const Point& p) { return p.section == section && std::isfinite(p.y[panel]); };
  for (std::size_t i = 0; i < d.series.size(); ++i) {
    std::vector<Point> pts;
    for (const auto& p : d.series[i].points)
      if (visible(p)) pts.push_back(p);
    std::stable_sort(pts.begin(), pts.end(), [](const Point& a, const Point& b) {
      return a.line != b.line ? a.line < b.line : a.order < b.order;
    });
    for (std::size_t k = 0; k < pts.size();) {
      std::size_t e = k;
      std::ostringstream line;
      line.precision(5);
      while (e < pts.size() && pts[e].line == pts[k].line) line << ax.map(pts[e].x) << "," << ay.map(pts[e].y[panel]) << " ", ++e;
      if (e - k > 1)
        s << "<polyline points=\"" << line.str() << "\" fill=\"none\" stroke=\"" << colour_of(i) << "\"" << dash_of(i)
          << " stroke-width=\"1.5\" stroke-opacity=\"0.7\"/>\n";
      k = e;
    }
  }
  std::vector<Box> taken;
  for (const auto& se : d.series)
    for (const auto& p : se.points)
      if (visible(p))
        taken.push_back(Box{ax.map(p.x) - 6, ay.map(p.y[panel]) - 6, ax.map(p.x) + 6, ay.map(p.y[panel]) + 6});
  s << "<g font-size=\"10\">\n";
  for (std::size_t i = 0; i < d.series.size(); ++i) {
    for (const auto& p : d.series[i].points) {
      if (!visible(p)) continue;
      const double px = ax.map(p.x), py = ay.map(p.y[panel]);
      s << marker(level_shape(p.level), coef_fill(p.coef_bits), px, py, colour_of(i),
                  " data-panel=\"" + std::string(kPanelNames[panel]) + "\" data-level=\"" + p.level + "\" data-coef-bits=\"" +
                      std::to_string(p.coef_bits) + "\"");
      if (p.label.empty()) continue;
      const double w = 6.0 * static_cast<double>(p.label.size());
      const double spots[][2] = {{7, -6}, {7, 13}, {-7 - w, -6}, {-7 - w, 13}, {7, -17}, {7, 24}, {-7 - w, -17}, {-7 - w, 24}};
      Box spot{};
      double best_overlap = 1e300;
      for (const auto& o : spots) {
        const Box b{px + o[0], py + o[1] - 9, px + o[0] + w, py + o[1] + 2};
        double sum = 0;
        for (const auto& t : taken) sum += overlap(b, t);
        if (sum < best_overlap) best_overlap = sum, spot = b;
        if (sum == 0) break;
      }
      // A label that would cover another marker or label is left out (bench.md has every configuration).
      if (best_overlap > 0) continue;
      taken.push_back(spot);
      s << "<text x=\"" << spot.x0 << "\" y=\"" << spot.y1 - 2 << "\" fill=\"" << colour_of(i) << "\">" << xml_escape(p.label)
        << "</text>\n";
    }
  }
  s << "</g>\n";
}

// The rows: per section its title and two panels, each with axes of its own points' range.
void svg_sections(std::ostringstream& s, const PlotData& d) {
  for (std::size_t k = 0; k < d.sections.size(); ++k) {
    const double top = kTop + kRowH * static_cast<double>(k) + 30;
    const auto& sec = d.sections[k];
    double xmin = 1e300, xmax = 0, ymin[kPanels] = {1e300, 1e300}, ymax[kPanels] = {0, 0};
    std::size_t shown = 0;
    for (const auto& se : d.series)
      for (const auto& p : se.points) {
        if (p.section != k) continue;
        ++shown;
        xmin = std::min(xmin, p.x), xmax = std::max(xmax, p.x);
        for (int panel = 0; panel < kPanels; ++panel)
          if (std::isfinite(p.y[panel])) ymin[panel] = std::min(ymin[panel], p.y[panel]), ymax[panel] = std::max(ymax[panel], p.y[panel]);
      }
    s << "<text x=\"" << kLeft << "\" y=\"" << top - 12 << "\" font-size=\"14\" font-weight=\"bold\">"
      << xml_escape(std::to_string(sec.size.first) + "x" + std::to_string(sec.size.second) + ": " + std::to_string(shown) +
                    " configuration" + (shown == 1 ? "" : "s"))
      << "</text>\n";
    for (int panel = 0; panel < kPanels; ++panel) {
      const double x0 = kLeft + panel * (kPanelW + kGap);
      const LogAxis ax = make_axis(xmin, xmax, x0, x0 + kPanelW);
      const LogAxis ay = make_axis(ymin[panel], ymax[panel], top + kPanelH, top);
      svg_axes(s, ax, ay, kPanelTitles[panel]);
      svg_panel(s, d, k, panel, ax, ay);
    }
  }
}

// Legend to the right of the rows: the series' colours, the levels' shapes, the coefficient widths' fills.
void svg_legend(std::ostringstream& s, const PlotData& d) {
  const double lx = kLeft + 2 * kPanelW + kGap + 40;
  double ly = kTop + 30 + 4;
  s << "<g font-size=\"12\">\n<text x=\"" << lx << "\" y=\"" << ly << "\" font-weight=\"bold\">colour: root finder · precision</text>\n";
  ly += 2;
  for (std::size_t i = 0; i < d.series.size(); ++i) {
    ly += 20;
    s << "<line x1=\"" << lx << "\" y1=\"" << ly << "\" x2=\"" << lx + 24 << "\" y2=\"" << ly << "\" stroke=\"" << colour_of(i)
      << "\"" << dash_of(i) << " stroke-width=\"1.5\"/>\n";
    s << marker(Shape::circle, Fill::solid, lx + 12, ly, colour_of(i), "");
    s << "<text x=\"" << lx + 32 << "\" y=\"" << ly + 4 << "\">" << xml_escape(d.series[i].name) << "</text>\n";
    if (!d.series[i].detail.empty()) {
      ly += 14;
      s << "<text x=\"" << lx + 32 << "\" y=\"" << ly + 4 << "\" font-size=\"11\" fill=\"#555\">" << xml_escape(d.series[i].detail)
        << "</text>\n";
    }
  }
  if (d.series.empty()) {
    s << "<text x=\"" << lx << "\" y=\"" << ly + 20 << "\">no configurations to plot</text>\n</g>\n";
    return;
  }
  ly += 36;
  s << "<text x=\"" << lx << "\" y=\"" << ly << "\" font-weight=\"bold\">shape: level</text>\n";
  ly += 2;
  for (const auto& level : d.levels) {
    ly += 19;
    s << marker(level_shape(level), Fill::solid, lx + 12, ly, "#555", " data-legend-level=\"" + level + "\"");
    s << "<text x=\"" << lx + 32 << "\" y=\"" << ly + 4 << "\">" << xml_escape(level_legend(level)) << "</text>\n";
  }
  ly += 36;
  s << "<text x=\"" << lx << "\" y=\"" << ly << "\" font-weight=\"bold\">fill: coefficients</text>\n";
  ly += 2;
  for (int bits : d.coef_bits) {
    ly += 19;
    s << marker(Shape::circle, coef_fill(bits), lx + 12, ly, "#555", " data-legend-coef-bits=\"" + std::to_string(bits) + "\"");
    s << "<text x=\"" << lx + 32 << "\" y=\"" << ly + 4 << "\">" << xml_escape(coef_text(bits)) << "</text>\n";
  }
  s << "</g>\n";
}

// The caption says how to read the plot, what it is measured against and what was bent to fit it.
void svg_caption(std::ostringstream& s, const PlotData& d, double height) {
  std::vector<std::string> caption = {
      "One row per image size (times at different sizes are not comparable). Lower left is better.",
      "Labels: d = spline degree, s = march step (voxels), ≤Npx / fastest = the auto level's error budget, bN its "
      "start-level bias (where not 1); labels that would overlap are left out.",
      "Left: the share of surface pixels off by more than 1e-3 level-0 voxel, missed or invented; right: the p99 depth "
      "error over the pixels where both hit, in level-0 voxels.",
      std::string("Both against one reference per scene: ") + kReferenceDescription + ".",
      "Values below " + tick_label(1, -7) + " (0 for the reference itself) are drawn at " + tick_label(1, -7) + " (" +
          std::to_string(d.clamped) + " here)." +
          (d.no_overlap ? " Not shown: " + std::to_string(d.no_overlap) + " configuration(s) with no pixel hit by both." : "")};
  for (std::size_t i = 0; i < caption.size(); ++i)
    s << "<text x=\"" << kLeft << "\" y=\"" << height - kCaptionH + 30 + 16 * static_cast<double>(i)
      << "\" font-size=\"11\" fill=\"#444\">" << xml_escape(caption[i]) << "</text>\n";
}

}  // namespace

void write_speed_vs_error_svg(const BenchReport& report, const std::string& path) {
  const PlotData d = collect_series(report);
  const double height = page_height(d);
  std::ostringstream s;
  s.precision(5);
  svg_title(s, report, height);
  svg_sections(s, d);
  svg_legend(s, d);
  svg_caption(s, d, height);
  s << "</svg>\n";
  write_atomically(path, s.str());
}

}  // namespace iso::cli
