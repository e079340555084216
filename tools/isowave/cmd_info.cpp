// `isowave info`: what a volume becomes as a render tree — dims, levels, memory, build time, compression error.
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>

#include "iso/cuda/cuda_backend.h"
#include "iso/dicom.h"
#include "iso/thread_pool.h"
#include "isowave/cli_common.h"
#include "isowave/commands.h"

namespace iso::cli {
namespace {

struct InfoArgs {
  VolumeArgs volume;
  BuildArgs build;
  bool json = false;
  bool backends = false;
  bool formats = false;
};

/// "L", "P", "S", ... : the patient direction an axis points to most, with its sign ("R" = -L).
std::string direction_letters(const std::array<double, 3>& v) {
  static const char* kPos[3] = {"L", "P", "S"};
  static const char* kNeg[3] = {"R", "A", "I"};
  std::string out;
  // Every component above 0.1: an oblique axis reads like "LPs" would in other viewers, strongest first.
  std::array<int, 3> order{0, 1, 2};
  std::sort(order.begin(), order.end(), [&](int a, int b) { return std::abs(v[a]) > std::abs(v[b]); });
  for (int c : order)
    if (std::abs(v[c]) > 0.1) out += v[c] > 0 ? kPos[c] : kNeg[c];
  return out;
}

nlohmann::json vec3_json(const std::array<double, 3>& v) {
  nlohmann::json j = nlohmann::json::array();
  for (double x : v) j.push_back(x);
  return j;
}

nlohmann::json orientation_json(const Volume& v) {
  if (!v.orientation) return nullptr;
  nlohmann::json axes = nlohmann::json::array();
  for (const auto& a : v.orientation->axes) axes.push_back(vec3_json(a));
  return {{"space", "LPS"}, {"axes", axes}, {"origin", vec3_json(v.orientation->origin)}};
}

/// `info --formats`: what this build reads.
void print_formats(bool json) {
  const std::vector<std::string> syntaxes = dicom_transfer_syntaxes();
  const char* kFormats[] = {"raw (name_XxYxZ_dtype[le|be].raw[.gz], or --dims/--dtype)", "NRRD (.nrrd, .nhdr; raw, gzip)",
                            "NIfTI-1 (.nii, .nii.gz; qform/sform orientation)",
                            "DICOM series (a folder, a .zip of one, or a multi-frame file)", "synth:NAME[:N]"};
  if (json) {
    nlohmann::json j;
    j["formats"] = kFormats;
    j["dicom"] = {{"supported", dicom_supported()}, {"transfer_syntaxes", syntaxes}};
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::printf("volume formats\n");
  for (const char* f : kFormats) std::printf("  %s\n", f);
  if (!dicom_supported()) {
    std::printf("DICOM         not in this build (configure with libgdcm-dev and libminizip-dev installed)\n");
    return;
  }
  std::printf("DICOM transfer syntaxes decoded (GDCM)\n");
  for (const auto& t : syntaxes) std::printf("  %s\n", t.c_str());
}

/// The series of a DICOM source, one line each; true when the source holds several and none was chosen (then
/// that list is the whole answer: there is no one volume to describe).
bool print_series(const InfoArgs& a) {
  const auto series = list_dicom_series(a.volume.path);
  const bool choose = series.size() > 1 && a.volume.series.empty();
  if (a.json) {
    if (!choose) return false;
    nlohmann::json j = nlohmann::json::array();
    for (std::size_t i = 0; i < series.size(); ++i) {
      const auto& s = series[i];
      j.push_back({{"index", i + 1}, {"uid", s.uid}, {"number", s.number}, {"modality", s.modality},
                   {"description", s.description}, {"images", s.images}, {"usable", s.usable},
                   {"left_out", s.left_out}, {"size", s.size}, {"problem", s.problem}});
    }
    std::cout << nlohmann::json{{"source", a.volume.path}, {"series", j}}.dump(2) << "\n";
    return true;
  }
  std::printf("DICOM series in %s\n", a.volume.path.c_str());
  for (std::size_t i = 0; i < series.size(); ++i) {
    const auto& s = series[i];
    std::printf("  [%zu] series %s  %-3s  %d slices of %dx%d%s  \"%s\"  %s\n", i + 1,
                s.number >= 0 ? std::to_string(s.number).c_str() : "?", s.modality.c_str(), s.usable, s.size[0],
                s.size[1], s.left_out ? (" (" + std::to_string(s.left_out) + " left out)").c_str() : "",
                s.description.c_str(), s.uid.c_str());
    if (!s.problem.empty()) std::printf("      cannot be loaded: %s\n", s.problem.c_str());
  }
  if (choose) std::printf("choose one with --series N (or its UID)\n");
  return choose;
}

/// `info --backends`: every backend this build has, its device and memory, or why it cannot be used here.
void print_backends(bool json) {
  const unsigned threads = ThreadPool::global().size();
  const cuda::DeviceInfo gpu = cuda::probe_device();
  if (json) {
    nlohmann::json j = nlohmann::json::array();
    j.push_back({{"name", "cpu"}, {"available", true}, {"device", "cpu: " + std::to_string(threads) + " threads"}});
    nlohmann::json g = {{"name", "cuda"}, {"compiled_in", cuda::compiled_in()}, {"available", gpu.available}};
    if (gpu.available) {
      g["device"] = gpu.name;
      g["sm"] = gpu.sm;
      g["memory_bytes"] = gpu.total_bytes;
      g["free_bytes"] = gpu.free_bytes;
      g["kernel_local_bytes_per_thread"] = gpu.kernel_local_bytes_per_thread;
      g["kernel_local_bytes"] = gpu.kernel_local_bytes;
    } else {
      g["why"] = gpu.why;
    }
    j.push_back(g);
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::printf("cpu    available: %u threads\n", threads);
  if (gpu.available)
    std::printf("cuda   available: %s (sm_%d), %.1f GiB, %.1f GiB free; the kernels' stack takes %zu B per thread, "
                "%.2f GiB for the whole device\n",
                gpu.name.c_str(), gpu.sm, double(gpu.total_bytes) / double(1ull << 30),
                double(gpu.free_bytes) / double(1ull << 30), gpu.kernel_local_bytes_per_thread,
                double(gpu.kernel_local_bytes) / double(1ull << 30));
  else
    std::printf("cuda   unavailable: %s\n", gpu.why.c_str());
  std::printf("serve --backend auto uses %s\n", gpu.available ? "cuda" : "cpu");
}

nlohmann::json info_json(const Loaded& l) {
  const RenderTree& t = *l.tree;
  const auto& st = t.stats();
  nlohmann::json j;
  j["source"] = t.source();
  j["modality"] = l.volume.modality;
  j["unit"] = l.volume.unit;
  j["description"] = l.volume.description;
  j["orientation"] = orientation_json(l.volume);
  j["warnings"] = l.volume.warnings;
  j["dims"] = t.dims();
  j["spacing"] = t.spacing();
  j["value_range"] = t.value_range();
  j["degree"] = t.degree();
  j["mode"] = to_string(t.mode());
  j["wavelet"] = t.wavelet().name();
  nlohmann::json levels = nlohmann::json::array();
  for (int k = 0; k < t.level_count(); ++k) {
    const Level& lv = t.level(k);
    levels.push_back({{"level", k}, {"cell_size", lv.h}, {"coef_dims", lv.dims}, {"cells", lv.ncells},
                      {"coef_bytes", lv.coef_bytes()}, {"bounds_bytes", lv.bounds_bytes()},
                      {"pyramid_levels", lv.mip_dims.size()}, {"compact_bounds", lv.layout.compact_bounds}, {"max_error_vs_level0", lv.max_error},
                      {"coef_bits", lv.coef_bits}, {"quantize_step", lv.q_step}});
  }
  j["levels"] = levels;
  const double volume_bytes = static_cast<double>(t.dims()[0]) * t.dims()[1] * t.dims()[2] * 4.0;
  j["resident_bytes"] = t.resident_bytes();
  j["resident_ratio"] = static_cast<double>(t.resident_bytes()) / volume_bytes;
  j["load_ms"] = l.load_ms;
  j["build_ms"] = {{"total", st.total_ms}, {"prefilter", st.prefilter_ms}, {"wavelet", st.dwt_ms},
                   {"compress", st.compress_ms}, {"bounds", st.bounds_ms}, {"lod_error_bounds", st.lod_error_ms},
                   {"compact_pack", st.pack_ms}};
  j["compression"] = {{"compressed", st.compressed}, {"ratio", st.compression_ratio},
                      {"detail_coefficients", st.detail_coefficients}, {"kept_details", st.kept_details}};
  j["error"] = {{"rmse", st.error.rmse}, {"max_abs", st.error.max_abs},
                {"psnr_db", std::isfinite(st.error.psnr_db) ? nlohmann::json(st.error.psnr_db) : nlohmann::json("inf")}};
  return j;
}

std::string bytes_text(double b) {
  char buf[64];
  if (b >= 1 << 20) std::snprintf(buf, sizeof buf, "%.2f MiB", b / (1 << 20));
  else std::snprintf(buf, sizeof buf, "%.1f KiB", b / 1024);
  return buf;
}

void print_text(const Loaded& l) {
  const RenderTree& t = *l.tree;
  const auto& st = t.stats();
  const auto d = t.dims();
  const auto sp = t.spacing();
  const auto r = t.value_range();
  std::printf("source        %s\n", t.source().c_str());
  std::printf("dims          %d x %d x %d\n", d[0], d[1], d[2]);
  std::printf("spacing       %g, %g, %g\n", sp[0], sp[1], sp[2]);
  std::printf("value range   %g .. %g%s\n", static_cast<double>(r[0]), static_cast<double>(r[1]),
              l.volume.unit.empty() ? "" : (" " + l.volume.unit).c_str());
  if (!l.volume.modality.empty())
    std::printf("modality      %s%s\n", l.volume.modality.c_str(),
                l.volume.description.empty() ? "" : ("  \"" + l.volume.description + "\"").c_str());
  if (const auto& o = l.volume.orientation)
    std::printf("orientation   i→%s j→%s k→%s (LPS), origin %g, %g, %g mm\n", direction_letters(o->axes[0]).c_str(),
                direction_letters(o->axes[1]).c_str(), direction_letters(o->axes[2]).c_str(), o->origin[0],
                o->origin[1], o->origin[2]);
  else
    std::printf("orientation   none (index space)\n");
  std::printf("field         degree %d, %s, wavelet %s\n", t.degree(), to_string(t.mode()).c_str(), t.wavelet().name().c_str());
  if (t.level(0).coef_bits < 32)
    std::printf("coefficients  %d-bit fixed point (level 0 step %.4g: values within half a step); bounds as 16-bit codes, "
                "8-bit for the leaf blocks, rounded outwards\n", t.level(0).coef_bits, static_cast<double>(t.level(0).q_step));
  else
    std::printf("coefficients  float32\n");
  std::printf("levels        %d\n", t.level_count());
  std::printf("  %-5s %-6s %-18s %-18s %-12s %-12s %s\n", "level", "cell", "coefficients", "cells", "coef bytes",
              "bounds bytes", "|F_j - F_0| <=");
  for (int k = 0; k < t.level_count(); ++k) {
    const Level& lv = t.level(k);
    char cd[40], cc[40];
    std::snprintf(cd, sizeof cd, "%dx%dx%d", lv.dims[0], lv.dims[1], lv.dims[2]);
    std::snprintf(cc, sizeof cc, "%dx%dx%d", lv.ncells[0], lv.ncells[1], lv.ncells[2]);
    std::printf("  %-5d %-6g %-18s %-18s %-12s %-12s %.4g\n", k, lv.h, cd, cc,
                bytes_text(static_cast<double>(lv.coef_bytes())).c_str(),
                bytes_text(static_cast<double>(lv.bounds_bytes())).c_str(), lv.max_error);
  }
  const double volume_bytes = static_cast<double>(d[0]) * d[1] * d[2] * 4.0;
  std::printf("resident      %s (%.3f x the float32 volume)\n", bytes_text(static_cast<double>(t.resident_bytes())).c_str(),
              static_cast<double>(t.resident_bytes()) / volume_bytes);
  std::printf("load          %.1f ms\n", l.load_ms);
  std::printf("build         %.1f ms (prefilter %.1f, wavelet %.1f, compress %.1f, bounds %.1f, error bounds %.1f",
              st.total_ms, st.prefilter_ms, st.dwt_ms, st.compress_ms, st.bounds_ms, st.lod_error_ms);
  if (t.level(0).coef_bits < 32) std::printf(", compact codes %.1f", st.pack_ms);
  std::printf(")\n");
  if (st.compressed)
    // The ratio counts coefficients: the kept details are synthesized back into dense levels, so the resident
    // bytes above are those of an uncompressed tree (--coef-bits is what saves memory).
    std::printf("compression   %.2fx fewer coefficients (%zu of %zu details kept); no memory saved, the levels stay "
                "dense (--coef-bits 16 saves memory)\n",
                st.compression_ratio, st.kept_details, st.detail_coefficients);
  else
    std::printf("compression   none\n");
  std::printf("error         RMSE %.4g, max abs %.4g, PSNR %.2f dB (level 0 at the samples)\n", st.error.rmse,
              st.error.max_abs, st.error.psnr_db);
}

}  // namespace

void register_info(CLI::App& app) {
  auto args = std::make_shared<InfoArgs>();
  CLI::App* sub = app.add_subcommand("info", "Build a volume's render tree and report its levels, memory, time and error");
  args->volume.add_to(*sub);
  sub->get_option("VOLUME")->required(false);  // not with --backends; checked below otherwise
  args->build.add_to(*sub);
  sub->add_flag("--json", args->json, "Print JSON instead of text");
  sub->add_flag("--backends", args->backends, "List the render backends, their devices and memory, or why each is unavailable");
  sub->add_flag("--formats", args->formats, "List the volume formats and DICOM transfer syntaxes this build reads");
  sub->callback([args] {
    if (args->backends) return print_backends(args->json);
    if (args->formats) return print_formats(args->json);
    if (args->volume.path.empty()) throw CLI::RequiredError("VOLUME");
    if (is_dicom_source(args->volume.path) && print_series(*args)) return;
    Loaded l = load_and_build(args->volume, args->build, false);
    if (args->json) std::cout << info_json(l).dump(2) << "\n";
    else print_text(l);
  });
}

}  // namespace iso::cli
