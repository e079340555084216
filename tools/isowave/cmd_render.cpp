// `isowave render`: one (or N timed) frames of a volume's isosurfaces to PNG/JPEG, with depth, normals and stats.
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "iso/volume_stats.h"
#include "isowave/cli_common.h"
#include "isowave/commands.h"
#include "isowave/image_io.h"
#include "isowave/look_flags.h"
#include "isowave/render_setup.h"

namespace iso::cli {
namespace {

struct RenderArgs {
  VolumeArgs volume;
  BuildArgs build;
  std::vector<std::string> isos;
  std::string eye, target, up;  // up empty: 0,0,1, or superior for a patient scan framed by default;
  double fovy = 40;
  double ortho = 0;
  std::string size = "800x600";
  std::string level = "0";
  double lod_bias = 1.0;
  std::string lod_pixels = "0.5";
  std::string roots = "bernstein";
  double step = 0.25;
  std::string precision = "float";
  bool no_cull = false;
  std::string packets = "on";
  std::string out, depth, normals, stats;
  int repeat = 0;
  int jpeg_quality = 92;
  LookArgs look;  // --clip, --crop, --inside, --color-by, ...
  std::string second;  // --second: a second dataset on the same grid
};

// A directory that exists and that we may write into, so a long render cannot fail at the very end.
void check_writable(const std::string& path, const std::string& flag) {
  if (path.empty()) return;
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    throw CLI::ValidationError(flag, "the folder '" + dir.string() + "' for '" + path + "' does not exist");
  if (access(dir.c_str(), W_OK) != 0) throw CLI::ValidationError(flag, "cannot write into '" + dir.string() + "'");
}

// Everything about the outputs that can be checked before the (possibly long) load and build.
void check_outputs(const RenderArgs& a) {
  if (!a.eye.empty() != !a.target.empty())
    throw CLI::ValidationError("--eye/--target", "give both --eye and --target, or neither for the default framing");
  if (!is_image_path(a.out))
    throw CLI::ValidationError("--out", "the image must end in .png, .jpg or .jpeg, not '" + a.out + "'");
  for (const std::string* npy : {&a.depth, &a.normals})
    if (!npy->empty() && !has_suffix(*npy, ".npy"))
      throw CLI::ValidationError("--depth/--normals", "'" + *npy + "' must end in .npy");
  check_writable(a.out, "--out");
  check_writable(a.depth, "--depth");
  check_writable(a.normals, "--normals");
  check_writable(a.stats, "--stats");
}

/// --lod-pixels: a budget in (0, 64] pixels, or "fastest" (+inf: no error bound).
double parse_lod_pixels(const std::string& text) {
  if (text == "fastest") return HUGE_VAL;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || !(v > 0 && v <= kMaxLodPixels))
    throw CLI::ValidationError("--lod-pixels", "expected a pixel budget in (0, 64] or 'fastest', got '" + text + "'");
  return v;
}

int parse_level(const std::string& text) {
  if (text == "auto") return kAutoLevel;
  // Digits only: "1.5", "-1" or "0x1" are mistakes, not levels.
  const bool digits = !text.empty() && text.size() <= 2 &&
                      std::all_of(text.begin(), text.end(), [](char ch) { return ch >= '0' && ch <= '9'; });
  if (!digits) throw CLI::ValidationError("--level", "expected a level number (0, 1, ...) or 'auto', got '" + text + "'");
  return std::stoi(text);
}

// The camera flags, parsed before the load; the camera itself needs the tree for its default framing.
struct ViewArgs {
  std::array<int, 2> size{};
  std::array<double, 3> eye{}, target{}, up{};
  bool has_eye = false, has_up = false;
};

// The request without its camera (and without isosurfaces when none were given): the flags' text checked
// before any work.
FrameRequest parse_request(const RenderArgs& a, ViewArgs& view) {
  FrameRequest req;
  if (a.isos.size() > static_cast<std::size_t>(kMaxIsosurfaces))
    throw CLI::ValidationError("--iso", "at most 4 isosurfaces per frame, got " + std::to_string(a.isos.size()));
  for (const auto& text : a.isos) req.isos.push_back(parse_iso(text));
  view.size = parse_size(a.size);
  view.has_eye = !a.eye.empty();
  if (view.has_eye) {
    view.eye = parse_vec3(a.eye, "--eye");
    view.target = parse_vec3(a.target, "--target");
  }
  view.has_up = !a.up.empty();
  if (view.has_up) view.up = parse_vec3(a.up, "--up");
  req.level = parse_level(a.level);
  req.lod_bias = a.lod_bias;
  req.lod_pixels = parse_lod_pixels(a.lod_pixels);
  req.roots = parse_root_method(a.roots);
  req.march_step_voxels = a.step;
  req.precision = parse_precision(a.precision);
  req.culling = !a.no_cull;
  req.packets = a.packets == "on";
  req.want_depth = true;
  req.want_normals = !a.normals.empty();
  a.look.apply(req, a.build.degree);
  if (req.roots == RootMethod::sturm && req.precision == Precision::f32)
    std::fprintf(stderr, "isowave: note: Sturm sequences in float are the seed paper's baseline and lose close or "
                         "double roots (speckle); use --precision double with --roots sturm for clean images\n");
  return req;
}

// Otsu's threshold when no --iso was given; a warning for each isovalue the volume never reaches.
void settle_isovalues(FrameRequest& req, const Loaded& l) {
  if (req.isos.empty()) {
    IsoSurface s;
    s.value = suggest_isovalue(l.volume);
    std::fprintf(stderr, "isowave: no --iso given; using Otsu's threshold %g\n", s.value);
    req.isos.push_back(s);
  }
  const auto range = l.tree->value_range();
  for (const auto& s : req.isos)
    if (s.value < range[0] || s.value > range[1])
      std::fprintf(stderr, "isowave: warning: isovalue %g is outside the volume's values [%g, %g]: no surface\n", s.value,
                   static_cast<double>(range[0]), static_cast<double>(range[1]));
}

Camera make_camera(const RenderArgs& a, const ViewArgs& view, const RenderTree& tree,
                   const std::optional<PatientOrientation>& orientation) {
  Camera camera = default_camera(tree, view.size[0], view.size[1], a.fovy, orientation);
  if (view.has_eye) {
    camera.eye = {view.eye[0], view.eye[1], view.eye[2]};
    camera.target = {view.target[0], view.target[1], view.target[2]};
    if (!view.has_up) camera.up = {0, 0, 1};  // the documented default for a given eye
  }
  if (view.has_up) camera.up = {view.up[0], view.up[1], view.up[2]};
  if (a.ortho > 0) {
    camera.orthographic = true;
    camera.ortho_height = a.ortho;
  }
  return camera;
}

struct TimedFrames {
  Frame frame;
  FrameStats last;
  std::vector<double> times;  ///< the --repeat frames, or the single frame's time
};

TimedFrames render_frames(const RenderArgs& a, const FrameRequest& req, const std::shared_ptr<const RenderTree>& tree) {
  CpuRenderer renderer(tree);
  TimedFrames t;
  const FrameStats first = renderer.render(req, t.frame);  // the warm-up (and the only frame without --repeat)
  t.last = first;
  for (int i = 0; i < a.repeat; ++i) {
    t.last = renderer.render(req, t.frame);
    t.times.push_back(t.last.render_ms);
  }
  if (t.times.empty()) t.times.push_back(first.render_ms);
  return t;
}

void write_frame_files(const RenderArgs& a, const Frame& frame) {
  write_image(a.out, frame.width, frame.height, frame.rgb, a.jpeg_quality);
  if (!a.depth.empty())
    write_npy(a.depth, {static_cast<std::size_t>(frame.height), static_cast<std::size_t>(frame.width)}, frame.depth);
  if (!a.normals.empty())
    write_npy(a.normals, {static_cast<std::size_t>(frame.height), static_cast<std::size_t>(frame.width), 3}, frame.normals);
}

void write_stats_json(const RenderArgs& a, const FrameRequest& req, const Loaded& l, const TimedFrames& t,
                      const TimeSummary& ts, double mrays) {
  const FrameStats& last = t.last;
  nlohmann::json j;
  j["frame_ms"] = {{"median", ts.median}, {"min", ts.min}, {"max", ts.max}, {"frames", t.times.size()}};
  j["mrays_per_s"] = mrays;
  j["width"] = t.frame.width;
  j["height"] = t.frame.height;
  j["hit_pixels"] = last.hit_pixels;
  j["nodes_tested"] = last.nodes;
  j["cells_tested"] = last.cells;
  j["polynomials_solved"] = last.polys;
  j["roots_found"] = last.roots;
  j["level"] = {{"min", last.level_min}, {"max", last.level_max}};
  // The auto level's error against level 0 (hit pixels; 0 where a hit is level 0's) and the levels used.
  nlohmann::json levels = nlohmann::json::array();
  for (int lv = 0; lv < l.tree->level_count() && lv < LodErrorStats::kLevels; ++lv)
    levels.push_back(last.lod.level_pixels[static_cast<std::size_t>(lv)]);
  const bool bounded = req.level == 0 || (req.level == kAutoLevel && std::isfinite(req.lod_pixels));
  j["lod_error"] = {{"bounded", bounded},
                    {"max_px", bounded ? nlohmann::json(last.lod.max_px) : nlohmann::json(nullptr)},
                    {"p99_px", bounded ? nlohmann::json(last.lod.quantile_px(0.99)) : nlohmann::json(nullptr)},
                    {"hit_pixels_by_level", levels}};
  j["build_ms"] = l.tree->stats().total_ms;
  j["load_ms"] = l.load_ms;
  j["resident_bytes"] = l.tree->resident_bytes();
  j["settings"] = {{"degree", l.tree->degree()}, {"mode", to_string(l.tree->mode())}, {"roots", to_string(req.roots)},
                   {"precision", to_string(req.precision)}, {"culling", req.culling}, {"packets", req.packets},
                   {"level", a.level}, {"lod_pixels", a.lod_pixels},
                   {"isos", nlohmann::json::array()}};
  for (const auto& s : req.isos) j["settings"]["isos"].push_back({{"value", s.value}, {"color", s.color}, {"opacity", s.opacity}});
  // What the frame looked inside with, so that a stats file says which cut and colouring its figures are for.
  nlohmann::json clip = nlohmann::json::array();
  for (const auto& p : req.clip) clip.push_back({{"normal", p.normal}, {"offset", p.offset}, {"cap", p.cap}});
  j["settings"]["clip"] = clip;
  if (req.crop.enabled) j["settings"]["crop"] = {{"min", req.crop.lo}, {"max", req.crop.hi}, {"cap", req.crop.cap}};
  j["settings"]["inside"] = to_string(req.inside);
  j["settings"]["color_by"] = to_string(req.color.by);
  j["settings"]["colormap"] = to_string(req.color.map);
  if (!req.color.auto_range) j["settings"]["color_range"] = {req.color.lo, req.color.hi};
  if (!a.second.empty()) j["settings"]["second"] = a.second;
  j["camera"] = {{"eye", {req.camera.eye.x, req.camera.eye.y, req.camera.eye.z}},
                 {"target", {req.camera.target.x, req.camera.target.y, req.camera.target.z}},
                 {"up", {req.camera.up.x, req.camera.up.y, req.camera.up.z}}, {"fovy", req.camera.fovy_deg},
                 {"orthographic", req.camera.orthographic}, {"ortho_height", req.camera.ortho_height}};
  std::ofstream f(a.stats);
  if (!f) throw std::runtime_error(a.stats + ": cannot open for writing");
  f << j.dump(2) << "\n";
}

void run_render(const RenderArgs& a) {
  check_outputs(a);
  ViewArgs view;
  FrameRequest req = parse_request(a, view);
  Loaded l = load_and_build(a.volume, a.build, a.isos.empty());
  settle_isovalues(req, l);
  req.camera = make_camera(a, view, *l.tree, l.volume.orientation);
  if (!a.second.empty()) {
    // Loaded and built like the first (the same flags); the renderer checks that the grids agree.
    VolumeArgs second = a.volume;
    second.path = a.second;
    req.second_tree = load_and_build(second, a.build, false).tree;
  } else if (req.color.by == ColorBy::second_dataset) {
    throw CLI::ValidationError("--color-by", "second_dataset needs --second VOLUME");
  }

  const TimedFrames t = render_frames(a, req, l.tree);
  write_frame_files(a, t.frame);
  const TimeSummary ts = summarize(t.times);
  const double mrays = static_cast<double>(t.last.rays) / (ts.median * 1e3);
  std::fprintf(stderr, "isowave: %dx%d, %zu hit pixels, %.2f ms/frame (median of %zu), %.2f Mrays/s -> %s\n", t.frame.width,
               t.frame.height, t.last.hit_pixels, ts.median, t.times.size(), mrays, a.out.c_str());
  if (!a.stats.empty()) write_stats_json(a, req, l, t, ts, mrays);
}

}  // namespace

void register_render(CLI::App& app) {
  auto a = std::make_shared<RenderArgs>();
  CLI::App* sub = app.add_subcommand("render", "Ray cast isosurfaces of a volume to an image");
  a->volume.add_to(*sub);
  a->build.add_to(*sub);
  sub->add_option("--iso", a->isos, "Isosurface V[:r,g,b[:opacity]]; repeat for up to 4 (default: Otsu's threshold)");
  sub->add_option("--eye", a->eye, "Camera position x,y,z (world units)");
  sub->add_option("--target", a->target, "Point looked at x,y,z");
  sub->add_option("--up", a->up, "Up vector x,y,z (default: 0,0,1; superior for patient scans without --eye)");
  sub->add_option("--fovy", a->fovy, "Vertical field of view, degrees")->check(CLI::Range(1.0, 170.0))->capture_default_str();
  sub->add_option("--ortho", a->ortho, "Orthographic camera with this image height in world units (default: perspective)")
      ->check(CLI::PositiveNumber);
  sub->add_option("--size", a->size, "Image size WxH")->capture_default_str();
  sub->add_option("--level", a->level, "Resolution level, or 'auto' (error-bounded: --lod-pixels)")->capture_default_str();
  sub->add_option("--lod-pixels", a->lod_pixels,
                  "Auto level: keep a coarse hit while its error against level 0 is within this many pixels; 'fastest': "
                  "each tile's start level, no error bound")
      ->capture_default_str();
  sub->add_option("--lod-bias", a->lod_bias, "Auto level: start at the level whose cell is below bias x the pixel footprint")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--roots", a->roots, "Root finder")->check(CLI::IsMember({"bernstein", "sturm", "march"}))->capture_default_str();
  sub->add_option("--step", a->step, "March step in voxels (--roots march)")->check(CLI::Range(1e-4, 16.0))->capture_default_str();
  sub->add_option("--precision", a->precision, "Per-ray arithmetic")->check(CLI::IsMember({"float", "double"}))->capture_default_str();
  sub->add_flag("--no-cull", a->no_cull, "Disable min/max culling (the 'no optimisation' baseline)");
  sub->add_option("--packets", a->packets, "CPU: trace 4x4 pixel blocks as packets (off: one ray at a time; same image)")
      ->check(CLI::IsMember({"on", "off"}))
      ->capture_default_str();
  sub->add_option("--out", a->out, "Output image (.png, .jpg)")->required();
  sub->add_option("--depth", a->depth, "Depth as .npy: distance along each ray, float32 H x W, +inf = no hit");
  sub->add_option("--normals", a->normals, "Normals as .npy: -grad F/|grad F| of the first hit, float32 H x W x 3 (0 = no hit)");
  sub->add_option("--stats", a->stats, "Frame statistics as JSON");
  sub->add_option("--repeat", a->repeat, "Render N timed frames after one warm-up (0: a single, timed frame)")
      ->check(CLI::Range(0, 100000));
  sub->add_option("--jpeg-quality", a->jpeg_quality, "JPEG quality")->check(CLI::Range(1, 100))->capture_default_str();
  a->look.add_to(*sub);
  sub->add_option("--second", a->second,
                  "A second volume on the same grid (dims, spacing), sampled at each hit: --color-by second_dataset "
                  "shows it (a dose or PET over a CT surface); loaded with the same flags");
  sub->callback([a] { run_render(*a); });
}

}  // namespace iso::cli
