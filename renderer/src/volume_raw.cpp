/// \file volume_raw.cpp
/// Headerless raw volumes (.raw, .raw.gz). What they hold comes from the file name, as in ../shared/data:
/// `name_XxYxZ_dtype[le|be][_anything].raw[.gz]`, e.g. `vtk_headsq_quarter_64x64x93_int16le.raw.gz`.
/// LoadOptions win over the name, so a file with any name can be read with --dims and --dtype.

#include <cctype>
#include <climits>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "iso/volume.h"

namespace iso {

namespace {

/// What the file name says; each part may be missing.
struct NameInfo {
  std::optional<std::array<int, 3>> dims;
  std::optional<std::string> dtype_token;  ///< the token after the dims, e.g. "int16le"
};

/// Splits `s` at every `sep`.
std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (;;) {
    const std::size_t at = s.find(sep, start);
    parts.push_back(s.substr(start, at - start));
    if (at == std::string::npos) break;
    start = at + 1;
  }
  return parts;
}

/// Parses "64x64x93" (all three positive decimal integers); nothing otherwise.
std::optional<std::array<int, 3>> parse_dims_token(const std::string& token) {
  const std::vector<std::string> parts = split(token, 'x');
  if (parts.size() != 3) return std::nullopt;
  std::array<int, 3> dims{};
  for (int a = 0; a < 3; ++a) {
    const std::string& p = parts[static_cast<std::size_t>(a)];
    if (p.empty() || p.size() > 10) return std::nullopt;
    for (char ch : p)
      if (!std::isdigit(static_cast<unsigned char>(ch))) return std::nullopt;
    const long long value = std::strtoll(p.c_str(), nullptr, 10);
    if (value > INT_MAX) return std::nullopt;
    dims[static_cast<std::size_t>(a)] = static_cast<int>(value);
  }
  return dims;
}

/// Finds the last `_XxYxZ_` token of the stem (the name without .raw/.gz) and the dtype token after it.
NameInfo parse_file_name(const std::string& path) {
  std::string stem = std::filesystem::path(path).filename().string();
  for (const char* ext : {".gz", ".raw"}) {
    const std::string e(ext);
    if (stem.size() <= e.size()) continue;
    std::string tail = stem.substr(stem.size() - e.size());
    for (char& ch : tail) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (tail == e) stem.resize(stem.size() - e.size());
  }
  const std::vector<std::string> tokens = split(stem, '_');
  NameInfo info;
  // Token 0 is the dataset name, never the dims; search backwards so names like "a_2x2x2_b_64x64x64_uint8" work.
  for (std::size_t t = tokens.size(); t-- > 1;) {
    if (auto dims = parse_dims_token(tokens[t])) {
      info.dims = dims;
      if (t + 1 < tokens.size()) info.dtype_token = tokens[t + 1];
      break;
    }
  }
  return info;
}

/// "int16le" → {int16, little}; "uint16be" → {uint16, big}; "uint8" → {uint8, nullopt}.
std::pair<SampleType, std::optional<Endian>> parse_dtype_token(const std::string& token, const std::string& path) {
  std::string base = token;
  std::optional<Endian> endian;
  if (base.size() > 2) {
    const std::string suffix = base.substr(base.size() - 2);
    if (suffix == "le" || suffix == "be") {
      endian = suffix == "le" ? Endian::little : Endian::big;
      base.resize(base.size() - 2);
    }
  }
  try {
    return {parse_sample_type(base), endian};
  } catch (const VolumeError&) {
    throw VolumeError(path + ": unknown sample type \"" + token +
                      "\" in the file name (accepted: uint8, int8, uint16, int16, uint32, int32, float32, float64, "
                      "optionally followed by le or be, e.g. int16le; or pass --dtype)");
  }
}

}  // namespace

Volume load_raw(const std::string& path, const LoadOptions& opts, const ProgressFn& progress) {
  // What the file holds: options first, then the name, then the defaults.
  const NameInfo info = parse_file_name(path);
  const std::optional<std::array<int, 3>> dims = opts.dims ? opts.dims : info.dims;
  if (!dims)
    throw VolumeError(path + ": no dimensions in the file name (expected name_XxYxZ_dtype.raw[.gz], e.g. "
                      "head_256x256x128_uint8.raw); pass --dims X,Y,Z and --dtype TYPE");
  check_dims(*dims, path);

  SampleType type = SampleType::u8;
  Endian endian = Endian::little;
  if (opts.dtype) {
    type = *opts.dtype;
    if (info.dtype_token && !opts.endian) {
      // The name may still say the byte order even when --dtype overrides the type.
      const std::string& tok = *info.dtype_token;
      if (tok.size() > 2 && tok.compare(tok.size() - 2, 2, "be") == 0) endian = Endian::big;
    }
  } else if (info.dtype_token) {
    const auto [t, e] = parse_dtype_token(*info.dtype_token, path);
    type = t;
    if (e) endian = *e;
  } else {
    throw VolumeError(path + ": no sample type in the file name (expected name_XxYxZ_dtype.raw[.gz]); pass --dtype "
                      "TYPE (uint8, int8, uint16, int16, uint32, int32, float32, float64)");
  }
  if (opts.endian) endian = *opts.endian;

  Volume v;
  v.dims = *dims;
  v.source = path;
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, progress, opts.max_bytes.value_or(kMaxLoadBytes));
  const std::size_t bps = sample_size(type);
  const std::size_t expected = v.voxel_count() * bps;
  if (bytes.size() != expected)
    throw VolumeError(path + ": expected " + std::to_string(v.dims[0]) + "×" + std::to_string(v.dims[1]) + "×" +
                      std::to_string(v.dims[2]) + "×" + std::to_string(bps) + " bytes = " + std::to_string(expected) +
                      " bytes but the file holds " + std::to_string(bytes.size()) + " bytes" +
                      " (check the dims and the dtype " + to_string(type) + ")");
  v.samples = decode_samples(bytes.data(), bytes.size(), v.voxel_count(), type, endian, path);
  if (opts.spacing) v.spacing = *opts.spacing;
  check_spacing(v.spacing, path);
  return v;
}

}  // namespace iso
