/// \file volume.cpp
/// Sample types, whole-file reading with transparent gunzip, sample decoding and the load_volume dispatcher.
/// The format readers live in volume_raw.cpp, volume_nrrd.cpp and volume_nifti.cpp.

#include "iso/volume.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <utility>

#ifdef __linux__
#include <sys/mman.h>
#endif

#include "iso/dicom.h"
#include "iso/synthetic.h"

namespace iso {

namespace {

/// Every accepted spelling, lower case with single spaces (NRRD's type names included).
const std::pair<const char*, SampleType> kTypeNames[] = {
    {"uint8", SampleType::u8},     {"u8", SampleType::u8},          {"uchar", SampleType::u8},
    {"unsigned char", SampleType::u8}, {"uint8_t", SampleType::u8},
    {"int8", SampleType::i8},      {"i8", SampleType::i8},          {"signed char", SampleType::i8},
    {"int8_t", SampleType::i8},
    {"uint16", SampleType::u16},   {"u16", SampleType::u16},        {"ushort", SampleType::u16},
    {"unsigned short", SampleType::u16}, {"unsigned short int", SampleType::u16}, {"uint16_t", SampleType::u16},
    {"int16", SampleType::i16},    {"i16", SampleType::i16},        {"short", SampleType::i16},
    {"short int", SampleType::i16}, {"signed short", SampleType::i16}, {"signed short int", SampleType::i16},
    {"int16_t", SampleType::i16},
    {"uint32", SampleType::u32},   {"u32", SampleType::u32},        {"uint", SampleType::u32},
    {"unsigned int", SampleType::u32}, {"uint32_t", SampleType::u32},
    {"int32", SampleType::i32},    {"i32", SampleType::i32},        {"int", SampleType::i32},
    {"signed int", SampleType::i32}, {"int32_t", SampleType::i32},
    {"float32", SampleType::f32},  {"f32", SampleType::f32},        {"float", SampleType::f32},
    {"float64", SampleType::f64},  {"f64", SampleType::f64},        {"double", SampleType::f64},
};

/// Lower case, surrounding blanks removed, inner runs of blanks collapsed to one space.
std::string normalize_type_name(const std::string& name) {
  std::string out;
  bool pending_space = false;
  for (char ch : name) {
    if (std::isspace(static_cast<unsigned char>(ch))) {
      pending_space = !out.empty();
      continue;
    }
    if (pending_space) out += ' ';
    pending_space = false;
    out += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  }
  return out;
}

std::string lower(std::string s) {
  for (char& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// Reserves room for `count` elements without touching it and, on Linux, asks for transparent huge pages for
/// big buffers. Loading a 256³ volume writes 80 MB of fresh memory; with 4 KiB pages the first-touch page faults
/// (20k of them) cost more than inflating the data on virtual machines. The advice is only a hint.
template <typename T>
void reserve_untouched(std::vector<T>& v, std::size_t count) {
  v.reserve(count);
#ifdef __linux__
  constexpr std::uintptr_t kHugePage = std::uintptr_t{1} << 21;
  const std::size_t bytes = count * sizeof(T);
  if (bytes >= 4 * kHugePage) {
    const auto begin = (reinterpret_cast<std::uintptr_t>(v.data()) + kHugePage - 1) & ~(kHugePage - 1);
    const auto end = (reinterpret_cast<std::uintptr_t>(v.data()) + bytes) & ~(kHugePage - 1);
    if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
  }
#endif
}

/// Reads a whole file as it is stored (no gunzip).
std::vector<std::uint8_t> read_stored_bytes(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw VolumeError(path + ": is a directory, not a volume file");
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) throw VolumeError(path + ": cannot open file (" + std::strerror(errno) + ")");
  // Read the size the file system reports in one go, then whatever follows (the file may have grown, or report 0).
  std::vector<std::uint8_t> bytes;
  const auto size = std::filesystem::file_size(path, ec);
  const std::size_t expected = ec ? 0 : static_cast<std::size_t>(size);
  reserve_untouched(bytes, expected);
  bytes.resize(expected);
  const std::size_t got = expected > 0 ? std::fread(bytes.data(), 1, expected, file.get()) : 0;
  bytes.resize(got);
  if (got == expected) {
    std::vector<std::uint8_t> buffer(std::size_t{1} << 16);
    for (std::size_t n; (n = std::fread(buffer.data(), 1, buffer.size(), file.get())) > 0;)
      bytes.insert(bytes.end(), buffer.begin(), buffer.begin() + static_cast<std::ptrdiff_t>(n));
  }
  if (std::ferror(file.get())) throw VolumeError(path + ": read error (" + std::strerror(errno) + ")");
  return bytes;
}

template <typename T>
T load_sample(const std::uint8_t* p, bool swap) {
  using Bits = std::conditional_t<sizeof(T) == 1, std::uint8_t,
               std::conditional_t<sizeof(T) == 2, std::uint16_t,
               std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>>>;
  Bits bits;
  std::memcpy(&bits, p, sizeof(Bits));
  if constexpr (sizeof(T) == 2) {
    if (swap) bits = __builtin_bswap16(bits);
  } else if constexpr (sizeof(T) == 4) {
    if (swap) bits = __builtin_bswap32(bits);
  } else if constexpr (sizeof(T) == 8) {
    if (swap) bits = __builtin_bswap64(bits);
  }
  return std::bit_cast<T>(bits);
}

/// The tight loop: the swap test is hoisted out so each branch compiles to a plain (vectorizable) conversion.
template <typename T>
void decode_as(const std::uint8_t* src, std::size_t count, bool swap, float* dst) {
  if (swap) {
    for (std::size_t i = 0; i < count; ++i) dst[i] = static_cast<float>(load_sample<T>(src + i * sizeof(T), true));
  } else {
    for (std::size_t i = 0; i < count; ++i) dst[i] = static_cast<float>(load_sample<T>(src + i * sizeof(T), false));
  }
}

/// Parses "synth:NAME[:N]".
Volume load_synthetic_spec(const std::string& spec) {
  const std::string rest = spec.substr(6);
  const auto colon = rest.find(':');
  const std::string name = rest.substr(0, colon);
  int n = 64;
  if (colon != std::string::npos) {
    const std::string size = rest.substr(colon + 1);
    char* end = nullptr;
    errno = 0;
    const long parsed = std::strtol(size.c_str(), &end, 10);
    if (size.empty() || *end != '\0' || errno != 0 || parsed < INT_MIN || parsed > INT_MAX)
      throw VolumeError(spec + ": the size after the name must be an integer (synth:NAME[:N])");
    n = static_cast<int>(parsed);
  }
  return make_synthetic(name, n);
}

}  // namespace

std::size_t sample_size(SampleType t) {
  switch (t) {
    case SampleType::u8:
    case SampleType::i8: return 1;
    case SampleType::u16:
    case SampleType::i16: return 2;
    case SampleType::u32:
    case SampleType::i32:
    case SampleType::f32: return 4;
    case SampleType::f64: return 8;
  }
  return 0;
}

std::string to_string(SampleType t) {
  switch (t) {
    case SampleType::u8: return "uint8";
    case SampleType::i8: return "int8";
    case SampleType::u16: return "uint16";
    case SampleType::i16: return "int16";
    case SampleType::u32: return "uint32";
    case SampleType::i32: return "int32";
    case SampleType::f32: return "float32";
    case SampleType::f64: return "float64";
  }
  return "unknown";
}

SampleType parse_sample_type(const std::string& name) {
  const std::string key = normalize_type_name(name);
  for (const auto& [spelling, type] : kTypeNames)
    if (key == spelling) return type;
  std::string accepted;
  for (const auto& entry : kTypeNames) accepted += (accepted.empty() ? "" : ", ") + std::string(entry.first);
  throw VolumeError("unknown sample type \"" + name + "\" (accepted: " + accepted + ")");
}

std::array<float, 2> Volume::value_range() const {
  if (samples.empty()) return {0.0f, 0.0f};
  float lo = samples[0], hi = samples[0];
  for (float v : samples) {
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  return {lo, hi};
}

void check_dims(const std::array<int, 3>& dims, const std::string& what) {
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 2)
      throw VolumeError(what + ": dimensions " + std::to_string(dims[0]) + "×" + std::to_string(dims[1]) + "×" +
                        std::to_string(dims[2]) + " are too small (every axis needs at least 2 samples)");
  }
  // Multiply step by step in 64 bits: each factor is < 2^31, so no product below overflows.
  constexpr std::uint64_t kMaxVoxels = std::uint64_t{1} << 31;
  const std::uint64_t xy = static_cast<std::uint64_t>(dims[0]) * static_cast<std::uint64_t>(dims[1]);
  if (xy > kMaxVoxels || xy * static_cast<std::uint64_t>(dims[2]) > kMaxVoxels)
    throw VolumeError(what + ": dimensions " + std::to_string(dims[0]) + "×" + std::to_string(dims[1]) + "×" +
                      std::to_string(dims[2]) + " exceed the limit of 2^31 voxels");
}

void check_spacing(const std::array<double, 3>& spacing, const std::string& what) {
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(spacing[a]) || spacing[a] <= 0.0)
      throw VolumeError(what + ": spacing " + std::to_string(spacing[0]) + "," + std::to_string(spacing[1]) + "," +
                        std::to_string(spacing[2]) + " is invalid (each must be finite and > 0)");
  }
}

std::vector<std::uint8_t> gunzip_bytes(const std::uint8_t* data, std::size_t size, const std::string& what,
                                       const ProgressFn& progress, std::uint64_t max_out) {
  z_stream zs{};
  // 15 + 32: the largest window, with automatic gzip/zlib header detection.
  if (inflateInit2(&zs, 15 + 32) != Z_OK) throw VolumeError(what + ": cannot initialise zlib");
  struct InflateEnd {
    z_stream* zs;
    ~InflateEnd() { inflateEnd(zs); }
  } guard{&zs};

  // Size the output once from the gzip trailer (ISIZE, the last member's length mod 2^32). A corrupt trailer must
  // not make us allocate gigabytes, so cap it at deflate's best ratio (about 1032:1). The extra bytes leave room
  // for inflate to read the trailer without a full output buffer forcing a regrowth.
  std::size_t hint = size * 4;
  if (size >= 18) {
    const std::uint8_t* t = data + size - 4;
    const std::size_t isize = t[0] | (t[1] << 8) | (t[2] << 16) | (static_cast<std::size_t>(t[3]) << 24);
    if (isize <= size * 1040 + 4096) hint = isize;
  }
  hint = static_cast<std::size_t>(std::min<std::uint64_t>(hint, max_out));
  std::vector<std::uint8_t> out;
  reserve_untouched(out, hint + 64);
  out.resize(hint + 64);

  // Feed bounded input chunks so progress advances smoothly and avail_in fits zlib's uInt.
  constexpr std::size_t kInChunk = std::size_t{1} << 20;
  constexpr std::size_t kMaxOut = std::numeric_limits<uInt>::max();
  std::size_t in_pos = 0, out_pos = 0;
  for (;;) {
    if (out_pos == out.size()) {
      // A gzip bomb (deflate reaches 1032:1) stops at the limit instead of taking the machine's memory.
      if (out_pos >= max_out)
        throw VolumeError(what + ": inflates past " + std::to_string(max_out >> 20) + " MiB, the most one volume may "
                          "take here");
      out.resize(static_cast<std::size_t>(std::min<std::uint64_t>(out.size() + std::max<std::size_t>(out.size() / 2, 1 << 16),
                                                                  max_out + 1)));
    }
    const std::size_t in_chunk = std::min(size - in_pos, kInChunk);
    const std::size_t out_room = std::min(out.size() - out_pos, kMaxOut);
    zs.next_in = const_cast<Bytef*>(data + in_pos);  // zlib's API is not const-correct; it never writes here
    zs.avail_in = static_cast<uInt>(in_chunk);
    zs.next_out = out.data() + out_pos;
    zs.avail_out = static_cast<uInt>(out_room);
    const int ret = inflate(&zs, Z_NO_FLUSH);
    in_pos += in_chunk - zs.avail_in;
    out_pos += out_room - zs.avail_out;
    if (progress && size > 0) progress(static_cast<double>(in_pos) / static_cast<double>(size));

    if (ret == Z_STREAM_END) {
      // One gzip member done: `gzip a b > c` style files hold more members; trailing zero padding is harmless.
      if (in_pos == size) break;
      const bool zeros = std::all_of(data + in_pos, data + size, [](std::uint8_t b) { return b == 0; });
      if (zeros) break;
      if (size - in_pos >= 2 && data[in_pos] == 0x1f && data[in_pos + 1] == 0x8b) {
        inflateReset(&zs);
        continue;
      }
      throw VolumeError(what + ": corrupt gzip stream (" + std::to_string(size - in_pos) +
                        " bytes of trailing garbage after byte " + std::to_string(in_pos) + ")");
    }
    if (ret == Z_OK) continue;
    if (ret == Z_BUF_ERROR && in_pos == size)
      throw VolumeError(what + ": truncated gzip stream (unexpected end after " + std::to_string(size) +
                        " compressed bytes, " + std::to_string(out_pos) + " bytes decompressed)");
    if (ret == Z_BUF_ERROR) continue;  // output buffer full: grow and go on
    if (ret == Z_MEM_ERROR) throw VolumeError(what + ": out of memory while decompressing");
    throw VolumeError(what + ": corrupt gzip stream at compressed byte " + std::to_string(in_pos) + " (" +
                      (zs.msg ? zs.msg : "invalid data") + ")");
  }
  out.resize(out_pos);
  return out;
}

std::vector<std::uint8_t> read_file_bytes(const std::string& path, const ProgressFn& progress,
                                          std::uint64_t max_inflated) {
  std::vector<std::uint8_t> stored = read_stored_bytes(path);
  if (stored.size() >= 2 && stored[0] == 0x1f && stored[1] == 0x8b)
    return gunzip_bytes(stored.data(), stored.size(), path, progress, max_inflated);
  if (progress) progress(1.0);
  return stored;
}

std::vector<float> decode_samples(const std::uint8_t* data, std::size_t bytes, std::size_t count, SampleType t,
                                  Endian endian, const std::string& what) {
  const std::size_t bps = sample_size(t);
  if (count > bytes / bps)
    throw VolumeError(what + ": expected " + std::to_string(count) + " " + to_string(t) + " samples (" +
                      std::to_string(count) + "×" + std::to_string(bps) + " bytes) but only " + std::to_string(bytes) +
                      " bytes are there");
  const bool swap = (endian == Endian::big) != (std::endian::native == std::endian::big);
  std::vector<float> out;
  reserve_untouched(out, count);
  out.resize(count);
  float* dst = out.data();
  switch (t) {
    case SampleType::u8: decode_as<std::uint8_t>(data, count, false, dst); break;
    case SampleType::i8: decode_as<std::int8_t>(data, count, false, dst); break;
    case SampleType::u16: decode_as<std::uint16_t>(data, count, swap, dst); break;
    case SampleType::i16: decode_as<std::int16_t>(data, count, swap, dst); break;
    case SampleType::u32: decode_as<std::uint32_t>(data, count, swap, dst); break;
    case SampleType::i32: decode_as<std::int32_t>(data, count, swap, dst); break;
    case SampleType::f32: decode_as<float>(data, count, swap, dst); break;
    case SampleType::f64: decode_as<double>(data, count, swap, dst); break;
  }
  return out;
}

Volume load_volume(const std::string& path, const LoadOptions& opts, const ProgressFn& progress) {
  if (path.rfind("synth:", 0) == 0) {
    Volume v = load_synthetic_spec(path);
    if (opts.spacing) v.spacing = *opts.spacing;
    check_spacing(v.spacing, path);
    return v;
  }
  std::error_code ec;
  // Say that the file is missing before anything about its name or format.
  if (!std::filesystem::exists(path, ec)) throw VolumeError(path + ": cannot open file (No such file or directory)");
  const std::string name = lower(std::filesystem::path(path).filename().string());
  // A folder, a .zip, a .dcm or a file with the DICM preamble: a DICOM series (dicom.h).
  if (is_dicom_source(path)) return opts.isolate ? load_dicom_isolated(path, opts) : load_dicom(path, opts, progress);
  if (opts.series) throw VolumeError(path + ": --series applies to DICOM sources only");
  if (ends_with(name, ".nrrd") || ends_with(name, ".nhdr")) return load_nrrd(path, opts, progress);
  if (ends_with(name, ".nii") || ends_with(name, ".nii.gz")) return load_nifti(path, opts, progress);
  // Any other name is a raw file when the options say what it holds (e.g. "scan.bin --dims … --dtype …").
  if (ends_with(name, ".raw") || ends_with(name, ".raw.gz") || (opts.dims && opts.dtype))
    return load_raw(path, opts, progress);
  throw VolumeError(path + ": unknown volume format (expected .raw, .raw.gz, .nrrd, .nhdr, .nii, .nii.gz, a DICOM "
                    "folder, .zip or .dcm, or synth:NAME[:N]; for other raw files pass --dims and --dtype)");
}

}  // namespace iso
