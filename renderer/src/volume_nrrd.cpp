/// \file volume_nrrd.cpp
/// NRRD volumes (teem.sourceforge.net/nrrd/format.html): attached (.nrrd, data after the blank line that ends the
/// header) and detached (.nhdr, `data file:` relative to the header's folder). Raw and gzip encodings; the other
/// encodings and multi-file data are rejected by name so the user knows what to convert.

#include <array>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "iso/volume.h"

namespace iso {

namespace {

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

std::string lower(std::string s) {
  for (char& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

[[noreturn]] void unsupported(const std::string& path, const std::string& field, const std::string& value,
                              const std::string& supported) {
  throw VolumeError(path + ": unsupported NRRD field \"" + field + ": " + value + "\" (supported: " + supported + ")");
}

/// The header as field → value (field names lower case), plus where the attached data start.
struct NrrdHeader {
  std::map<std::string, std::string> fields;
  std::size_t data_offset = 0;  ///< byte after the blank line; the file's end when there is none
};

NrrdHeader parse_header(const std::vector<std::uint8_t>& bytes, const std::string& path) {
  NrrdHeader h;
  std::size_t pos = 0;
  bool first = true;
  while (pos < bytes.size()) {
    std::size_t end = pos;
    while (end < bytes.size() && bytes[end] != '\n') ++end;
    std::string line(reinterpret_cast<const char*>(bytes.data()) + pos, end - pos);
    pos = end < bytes.size() ? end + 1 : end;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (first) {
      // "NRRD000N": the version digit only matters for fields we do not read.
      first = false;
      if (line.size() < 8 || line.compare(0, 7, "NRRD000") != 0 || !std::isdigit(static_cast<unsigned char>(line[7])))
        throw VolumeError(path + ": not a NRRD file (bad magic \"" + line.substr(0, 16) +
                          "\", expected NRRD0001…NRRD0005)");
      continue;
    }
    if (line.empty()) break;  // the blank line ends the header; attached data follow
    if (line[0] == '#') continue;
    const std::size_t colon = line.find(": ");
    const std::size_t keyval = line.find(":=");
    if (keyval != std::string::npos && (colon == std::string::npos || keyval < colon)) continue;  // key:=value
    if (colon == std::string::npos) throw VolumeError(path + ": malformed NRRD header line \"" + line + "\"");
    h.fields[lower(trim(line.substr(0, colon)))] = trim(line.substr(colon + 2));
  }
  if (first) throw VolumeError(path + ": not a NRRD file (empty)");
  h.data_offset = pos;
  return h;
}

const std::string& required(const NrrdHeader& h, const std::string& field, const std::string& path) {
  const auto it = h.fields.find(field);
  if (it == h.fields.end()) throw VolumeError(path + ": NRRD header lacks the required field \"" + field + "\"");
  return it->second;
}

std::optional<std::string> optional_field(const NrrdHeader& h, const std::string& field) {
  const auto it = h.fields.find(field);
  if (it == h.fields.end()) return std::nullopt;
  return it->second;
}

long long parse_integer(const std::string& text, const std::string& field, const std::string& path) {
  char* end = nullptr;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || trim(end) != "")
    throw VolumeError(path + ": NRRD field \"" + field + "\" has a bad integer \"" + text + "\"");
  return v;
}

/// Space-separated numbers ("nan" allowed, as NRRD writes it for non-spatial axes).
std::vector<double> parse_numbers(const std::string& text, const std::string& field, const std::string& path) {
  std::vector<double> out;
  std::istringstream in(text);
  std::string word;
  while (in >> word) {
    if (lower(word) == "nan") {
      out.push_back(std::nan(""));
      continue;
    }
    char* end = nullptr;
    const double v = std::strtod(word.c_str(), &end);
    if (*end != '\0') throw VolumeError(path + ": NRRD field \"" + field + "\" has a bad number \"" + word + "\"");
    out.push_back(v);
  }
  return out;
}

/// "(1,0,0) (0,1.5,0) none (0,0,2)" → the norm of each vector, NaN for "none".
std::vector<double> direction_norms(const std::string& text, const std::string& path) {
  std::vector<double> norms;
  std::size_t pos = 0;
  while (pos < text.size()) {
    while (pos < text.size() && std::isspace(static_cast<unsigned char>(text[pos]))) ++pos;
    if (pos >= text.size()) break;
    if (text.compare(pos, 4, "none") == 0) {
      norms.push_back(std::nan(""));
      pos += 4;
      continue;
    }
    const std::size_t close = text.find(')', pos);
    if (text[pos] != '(' || close == std::string::npos)
      throw VolumeError(path + ": NRRD field \"space directions\" is malformed: \"" + text + "\"");
    std::string inner = text.substr(pos + 1, close - pos - 1);
    for (char& ch : inner)
      if (ch == ',') ch = ' ';
    double sum = 0.0;
    for (double c : parse_numbers(inner, "space directions", path)) sum += c * c;
    norms.push_back(std::sqrt(sum));
    pos = close + 1;
  }
  return norms;
}

/// Type, dimension and sizes: the three spatial dims, and which axis of a 4-D file was the size-1 one.
struct NrrdLayout {
  SampleType type = SampleType::u8;
  long long dimension = 0;
  std::array<int, 3> dims{};
  std::optional<std::size_t> dropped_axis;

  /// The spatial entries of a per-axis list (all of them when no axis was dropped).
  std::vector<double> spatial(const std::vector<double>& per_axis) const {
    std::vector<double> out;
    for (std::size_t a = 0; a < per_axis.size(); ++a)
      if (!dropped_axis || a != *dropped_axis) out.push_back(per_axis[a]);
    return out;
  }
};

NrrdLayout read_layout(const NrrdHeader& h, const std::string& path) {
  NrrdLayout l;
  const std::string& type_text = required(h, "type", path);  // outside the try: its error already names the file
  try {
    l.type = parse_sample_type(type_text);
  } catch (const VolumeError& e) {
    throw VolumeError(path + ": NRRD field \"type\": " + e.what());
  }
  const std::string& dimension_text = required(h, "dimension", path);
  l.dimension = parse_integer(dimension_text, "dimension", path);
  std::vector<long long> sizes;
  {
    std::istringstream in(required(h, "sizes", path));
    std::string word;
    while (in >> word) sizes.push_back(parse_integer(word, "sizes", path));
  }
  if (static_cast<long long>(sizes.size()) != l.dimension)
    throw VolumeError(path + ": NRRD \"sizes\" has " + std::to_string(sizes.size()) + " entries but \"dimension\" is " +
                      dimension_text);
  // A 4-D file with a size-1 axis first or last (a one-component or one-frame volume) is still a 3-D volume.
  if (l.dimension == 4 && sizes[0] == 1) l.dropped_axis = 0;
  else if (l.dimension == 4 && sizes[3] == 1) l.dropped_axis = 3;
  else if (l.dimension != 3)
    throw VolumeError(path + ": NRRD dimension " + dimension_text +
                      " is not supported (a volume needs dimension 3, or 4 with a size-1 first or last axis)");
  std::vector<double> size3;
  for (long long s : sizes) size3.push_back(static_cast<double>(s));
  size3 = l.spatial(size3);
  for (int a = 0; a < 3; ++a) {
    const double s = size3[static_cast<std::size_t>(a)];
    l.dims[static_cast<std::size_t>(a)] = s > 2147483647.0 || s < 0.0 ? -1 : static_cast<int>(s);  // -1: rejected below
  }
  check_dims(l.dims, path);
  return l;
}

/// How the payload is stored: compression, byte order and the bytes to skip before the samples.
struct NrrdEncoding {
  bool gzip = false;
  Endian endian = Endian::little;
  long long byte_skip = 0;  ///< -1: the samples are the last bytes of the (raw) data
};

NrrdEncoding read_encoding(const NrrdHeader& h, const std::string& path) {
  NrrdEncoding enc;
  const std::string encoding_text = required(h, "encoding", path);
  const std::string encoding = lower(encoding_text);
  enc.gzip = encoding == "gzip" || encoding == "gz";
  if (!enc.gzip && encoding != "raw") unsupported(path, "encoding", encoding_text, "raw, gzip");
  // Required by the format for multi-byte raw data; be lenient when it is missing.
  if (const auto e = optional_field(h, "endian")) {
    if (lower(*e) == "big") enc.endian = Endian::big;
    else if (lower(*e) != "little") unsupported(path, "endian", *e, "little, big");
  }
  if (const auto b = optional_field(h, "byte skip")) enc.byte_skip = parse_integer(*b, "byte skip", path);
  if (enc.byte_skip < -1 || (enc.byte_skip == -1 && enc.gzip))
    unsupported(path, "byte skip", std::to_string(enc.byte_skip), "0 or more; -1 with raw encoding");
  if (const auto l = optional_field(h, "line skip"); l && parse_integer(*l, "line skip", path) != 0)
    unsupported(path, "line skip", *l, "0");
  return enc;
}

/// "spacings" or the norms of "space directions"; unknown (NaN) axes get 1, no field at all leaves `spacing`.
void read_spacing(const NrrdHeader& h, const NrrdLayout& layout, const std::string& path, std::array<double, 3>& spacing) {
  std::vector<double> per_axis;
  if (const auto s = optional_field(h, "spacings")) per_axis = parse_numbers(*s, "spacings", path);
  else if (const auto d = optional_field(h, "space directions")) per_axis = direction_norms(*d, path);
  // Both list every axis ("nan" or "none" for a non-spatial one): keep the three spatial ones.
  if (per_axis.size() == static_cast<std::size_t>(layout.dimension)) per_axis = layout.spatial(per_axis);
  if (per_axis.empty()) return;
  if (per_axis.size() != 3)
    throw VolumeError(path + ": NRRD spacing has " + std::to_string(per_axis.size()) + " entries for 3 axes");
  for (int a = 0; a < 3; ++a) {
    const double s = per_axis[static_cast<std::size_t>(a)];
    spacing[static_cast<std::size_t>(a)] = std::isnan(s) ? 1.0 : std::abs(s);
  }
}

/// The decoded data bytes: attached after the header, or in a detached file next to the header. `bytes` views
/// whichever buffer holds them, so raw attached data are decoded in place without a copy.
struct NrrdPayload {
  std::vector<std::uint8_t> storage;  ///< empty when `bytes` points into the header file
  const std::uint8_t* bytes = nullptr;
  std::size_t size = 0;
  std::string what;  ///< the file the data came from, for messages
};

NrrdPayload read_payload(const NrrdHeader& h, const NrrdEncoding& enc, const std::vector<std::uint8_t>& file,
                         const std::string& path, const ProgressFn& progress, std::uint64_t max_bytes,
                         bool allow_data_file) {
  NrrdPayload p;
  p.what = path;
  std::optional<std::string> df = optional_field(h, "data file");
  if (!df) df = optional_field(h, "datafile");  // the older spelling
  if (df && !allow_data_file)
    throw VolumeError(path + ": NRRD names a detached data file; only NRRD files with their data attached are taken here");
  if (df) {
    // "LIST" and "fmt%03d.raw min max step" spread the data over several files.
    if (df->rfind("LIST", 0) == 0 || df->find('%') != std::string::npos)
      unsupported(path, "data file", *df, "a single file name");
    std::filesystem::path data_path(*df);
    if (data_path.is_relative()) data_path = std::filesystem::path(path).parent_path() / data_path;
    p.what = data_path.string();
    p.storage = read_file_bytes(p.what, progress, max_bytes);  // gunzips a gzip file by its magic
  } else if (h.data_offset >= file.size()) {
    throw VolumeError(path + ": NRRD header has no \"data file\" and no data follow it");
  } else if (enc.gzip) {
    p.storage = gunzip_bytes(file.data() + h.data_offset, file.size() - h.data_offset, path, progress, max_bytes);
  } else {
    p.bytes = file.data() + h.data_offset;
    p.size = file.size() - h.data_offset;
    if (progress) progress(1.0);
    return p;
  }
  p.bytes = p.storage.data();
  p.size = p.storage.size();
  return p;
}

}  // namespace

Volume load_nrrd(const std::string& path, const LoadOptions& opts, const ProgressFn& progress) {
  // The header is text; the file may also hold attached data, so read it whole (it is not gzipped itself).
  const std::vector<std::uint8_t> file = read_file_bytes(path);
  const NrrdHeader h = parse_header(file, path);
  const NrrdLayout layout = read_layout(h, path);
  const NrrdEncoding enc = read_encoding(h, path);
  Volume v;
  v.dims = layout.dims;
  v.source = path;
  read_spacing(h, layout, path, v.spacing);
  const NrrdPayload payload =
      read_payload(h, enc, file, path, progress, opts.max_bytes.value_or(kMaxLoadBytes), opts.allow_data_file);

  const std::size_t needed = v.voxel_count() * sample_size(layout.type);
  std::size_t offset = 0;
  if (enc.byte_skip == -1) offset = payload.size >= needed ? payload.size - needed : 0;  // data at the end of the file
  else offset = static_cast<std::size_t>(enc.byte_skip);
  if (offset > payload.size || payload.size - offset < needed)
    throw VolumeError(payload.what + ": NRRD data too short: sizes " + std::to_string(v.dims[0]) + "×" +
                      std::to_string(v.dims[1]) + "×" + std::to_string(v.dims[2]) + " of " + to_string(layout.type) +
                      " need " + std::to_string(needed) + " bytes after a skip of " + std::to_string(offset) +
                      " but there are " + std::to_string(payload.size) + " bytes");
  v.samples = decode_samples(payload.bytes + offset, payload.size - offset, v.voxel_count(), layout.type, enc.endian,
                             payload.what);
  if (opts.spacing) v.spacing = *opts.spacing;
  check_spacing(v.spacing, path);
  return v;
}

}  // namespace iso
