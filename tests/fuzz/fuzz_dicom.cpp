/// \file fuzz_dicom.cpp
/// The DICOM entry point: GDCM's reader under iso::list_dicom_series and iso::load_dicom, with the series logic
/// (grouping, slice order, spacing, orientation and tilt checks, rescale, decoders of the compressed syntaxes).
/// The loaders take a path, so each input becomes files in a tmpfs scratch folder:
///   - an input that starts like a zip ("PK\3\4") is written as input.zip (the archive path);
///   - otherwise it is split at every kSeparator into at most kMaxFiles parts: one part is written as input.dcm
///     and loaded as a file (single or multi-frame images), several are written as the files f0, f1, ... of a
///     folder and loaded as a series (no extensions: the reader must find the DICOM files by their contents).
/// VolumeError is the documented error; anything else is a finding, and so is a returned volume that is not
/// whole: samples for every voxel, all finite; spacing finite and > 0; an orientation of finite unit axes.
/// The loads run as the server runs them, in a child process (load_dicom_isolated): GDCM as Debian builds it
/// asserts on some damaged files, which the child process contains (not a finding here); a sanitizer report in the
/// child (our code: GDCM itself is not instrumented) is one. The length check that guards GDCM runs here in
/// process, with coverage. ISO_FUZZ_DICOM_IN_PROCESS=1 calls GDCM in process instead, to hunt its own failures
/// by hand (every such abort is a case the isolation must contain).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "fuzz_common.h"
#include "iso/dicom.h"
#include "iso/dicom_series.h"
#include "iso/volume.h"

namespace {

/// Between the files of a folder input (also in dict/dicom.dict, so mutations can add and drop files).
constexpr std::string_view kSeparator = "\n--isowave-next-file--\n";
constexpr std::size_t kMaxFiles = 8;

void check(const iso::Volume& v) {
  if (v.dims[0] < 1 || v.dims[1] < 1 || v.dims[2] < 1 || v.samples.size() != v.voxel_count()) __builtin_trap();
  for (double s : v.spacing)
    if (!std::isfinite(s) || s <= 0.0) __builtin_trap();
  for (float x : v.samples)
    if (!std::isfinite(x)) __builtin_trap();
  if (v.orientation) {
    for (const auto& a : v.orientation->axes) {
      const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
      if (!std::isfinite(n) || std::fabs(n - 1.0) > 1e-3) __builtin_trap();
    }
    for (double o : v.orientation->origin)
      if (!std::isfinite(o)) __builtin_trap();
  }
}

void check(const std::vector<iso::DicomSeriesInfo>& list) {
  for (const auto& s : list)
    if (s.images < 1 || s.usable < 0 || s.left_out < 0 || s.usable > s.images || s.left_out > s.images)
      __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace fs = std::filesystem;
  static const std::string scratch = iso::fuzz::scratch_dir();
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);

  std::vector<std::string_view> parts;
  std::string path;
  if (bytes.substr(0, 4) == std::string_view("PK\x03\x04", 4)) {
    path = scratch + "/input.zip";
    parts.push_back(bytes);
  } else {
    std::size_t start = 0;
    while (parts.size() + 1 < kMaxFiles) {
      const std::size_t at = bytes.find(kSeparator, start);
      if (at == std::string_view::npos) break;
      parts.push_back(bytes.substr(start, at - start));
      start = at + kSeparator.size();
    }
    parts.push_back(bytes.substr(start));
    path = parts.size() == 1 ? scratch + "/input.dcm" : scratch + "/series";
  }

  std::error_code ec;
  fs::remove_all(scratch + "/series", ec);
  if (parts.size() == 1) {
    if (!iso::fuzz::write_file(path, reinterpret_cast<const std::uint8_t*>(parts[0].data()), parts[0].size()))
      __builtin_trap();
  } else {
    fs::create_directories(path, ec);
    if (ec) __builtin_trap();
    for (std::size_t i = 0; i < parts.size(); ++i)
      if (!iso::fuzz::write_file(path + "/f" + std::to_string(i),
                                 reinterpret_cast<const std::uint8_t*>(parts[i].data()), parts[i].size()))
        __builtin_trap();
  }

  if (!iso::is_dicom_source(path)) __builtin_trap();  // a folder, .zip and .dcm always are
  if (path.size() < 4 || path.compare(path.size() - 4, 4, ".zip") != 0)
    for (const auto& part : parts) {
      try {
        iso::dicom_detail::check_element_lengths(reinterpret_cast<const unsigned char*>(part.data()), part.size(),
                                                 part.size(), "f");
      } catch (const iso::VolumeError&) {
      }
    }
  static const bool in_process = std::getenv("ISO_FUZZ_DICOM_IN_PROCESS") != nullptr;
  // A sanitizer report in the child process is a finding of ours.
  auto child_failed = [](const iso::VolumeError& e) {
    return std::string_view(e.what()).find("the DICOM reader exited with status") != std::string_view::npos;
  };
  std::size_t series = 0;
  try {
    const auto list = in_process ? iso::list_dicom_series(path) : iso::list_dicom_series_isolated(path, 20);
    check(list);
    series = list.size();
  } catch (const iso::VolumeError& e) {
    if (child_failed(e)) __builtin_trap();
  }
  // Without a choice (right for one series, a VolumeError listing them for several), then each of the first
  // three series the listing found by its position.
  for (std::size_t n = 0; n <= std::min<std::size_t>(series, 3); ++n) {
    if (n == 1 && series == 1) break;  // the same load as n = 0
    iso::LoadOptions opts;
    // The budget the server would give a load: a header claiming 46340² pixels must be refused before the
    // decoders allocate for it (under -malloc_limit_mb, an allocation past it is a finding in the child).
    opts.max_bytes = std::uint64_t{256} << 20;
    if (n > 0) opts.series = std::to_string(n);
    try {
      check(in_process ? iso::load_dicom(path, opts) : iso::load_dicom_isolated(path, opts, 20));
    } catch (const iso::VolumeError& e) {
      if (child_failed(e)) __builtin_trap();
    }
  }
  return 0;
}
