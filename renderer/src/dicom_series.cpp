/// \file dicom_series.cpp
/// Grouping, ordering and checking DICOM slices (dicom_series.h). The rules follow what radiology viewers do:
/// slices are ordered by their position along the slice normal (file names and InstanceNumber lie), spacing must
/// be uniform, and a volume that would be sheared (gantry tilt) or skewed (non-orthogonal axes) is refused
/// rather than drawn wrongly.

#include "iso/dicom_series.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>
#include <tuple>

namespace iso::dicom_detail {
namespace {

using Vec = std::array<double, 3>;

/// Slices of one series, frames of multi-frame files included: far past any scanner's, short of a header flood.
constexpr int kMaxSlices = 1 << 16;

double dot(const Vec& a, const Vec& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec sub(const Vec& a, const Vec& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double norm(const Vec& a) { return std::sqrt(dot(a, a)); }

std::string mm(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g mm", v);
  return buf;
}

bool is_localizer(const ImageHeader& h) {
  std::string t = h.image_type;
  for (char& c : t) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return t.find("LOCALIZER") != std::string::npos;
}

/// Images of one geometry share rows, columns and (to 1e-4) their orientation: the key groups them.
using GeometryKey = std::tuple<int, int, std::array<long, 6>>;
GeometryKey geometry_key(const ImageHeader& h) {
  std::array<long, 6> o{};
  for (int i = 0; i < 6; ++i) o[i] = h.has_orientation ? std::lround(h.orientation[i] * 1e4) : 0;
  return {h.rows, h.columns, o};
}

/// A multi-frame image becomes one slice per frame: at its per-frame position, else stepped along the normal by
/// SpacingBetweenSlices from the file's one position.
void expand_frames(const ImageHeader& h, std::vector<ImageHeader>& out, const std::string& what) {
  if (h.frames <= 1) {
    out.push_back(h);
    return;
  }
  // Checked before one header per frame is made: a small file may claim a billion frames.
  if (h.frames > kMaxSlices)
    throw VolumeError(h.file + ": " + std::to_string(h.frames) + " frames: more than " + std::to_string(kMaxSlices) +
                      " slices in one series");
  if (std::uint64_t(h.frames) * std::uint64_t(std::max(h.rows, 1)) * std::uint64_t(std::max(h.columns, 1)) >
      (std::uint64_t{1} << 31))
    throw VolumeError(h.file + ": " + std::to_string(h.frames) + " frames of " + std::to_string(h.columns) + "x" +
                      std::to_string(h.rows) + " exceed the limit of 2^31 voxels");
  const bool per_frame = h.frame_positions.size() == static_cast<std::size_t>(h.frames);
  if (!per_frame && !(h.slice_spacing > 0))
    throw VolumeError(h.file + ": a multi-frame image (" + std::to_string(h.frames) +
                      " frames) without per-frame positions or SpacingBetweenSlices: its slice spacing is unknown");
  (void)what;
  const Vec row{h.orientation[0], h.orientation[1], h.orientation[2]};
  const Vec col{h.orientation[3], h.orientation[4], h.orientation[5]};
  const Vec n = cross(row, col);
  for (int f = 0; f < h.frames; ++f) {
    ImageHeader s = h;
    s.frames = 1;
    s.frame = f;
    s.file = h.file + " frame " + std::to_string(f + 1);
    s.frame_positions.clear();
    if (per_frame) {
      s.position = h.frame_positions[static_cast<std::size_t>(f)];
      s.has_position = true;
    } else {
      for (int i = 0; i < 3; ++i) s.position[i] = h.position[i] + f * h.slice_spacing * n[i];
    }
    out.push_back(std::move(s));
  }
}

}  // namespace

int parse_decimals(const std::string& text, double* out, int n) {
  int count = 0;
  std::size_t at = 0;
  while (count < n && at <= text.size()) {
    const std::size_t end = std::min(text.find('\\', at), text.size());
    std::string part = text.substr(at, end - at);
    // DICOM pads with spaces (and some writers with NULs); strtod must see the whole value or it is not one.
    while (!part.empty() && (part.back() == ' ' || part.back() == '\0')) part.pop_back();
    std::size_t lead = 0;
    while (lead < part.size() && part[lead] == ' ') ++lead;
    part = part.substr(lead);
    if (part.empty()) break;
    char* stop = nullptr;
    const double v = std::strtod(part.c_str(), &stop);
    if (stop != part.c_str() + part.size() || !std::isfinite(v)) break;
    out[count++] = v;
    at = end + 1;
  }
  return count;
}

std::vector<SeriesGroup> group_series(std::vector<ImageHeader> images) {
  std::map<std::string, SeriesGroup> by_uid;
  for (auto& h : images) {
    auto& g = by_uid[h.series_uid];
    g.uid = h.series_uid;
    g.images.push_back(std::move(h));
  }
  std::vector<SeriesGroup> out;
  for (auto& [uid, g] : by_uid) out.push_back(std::move(g));
  std::sort(out.begin(), out.end(), [](const SeriesGroup& a, const SeriesGroup& b) {
    const int na = a.images.front().series_number, nb = b.images.front().series_number;
    return std::tie(na, a.uid) < std::tie(nb, b.uid);
  });
  return out;
}

SlicePlan plan_series(const SeriesGroup& series, const std::string& what) {
  SlicePlan plan;
  // Leave out localizers, then every image not of the most common geometry (rows, columns, orientation).
  int localizers = 0;
  std::map<GeometryKey, std::int64_t> geometry_count;
  for (const auto& h : series.images) {
    if (is_localizer(h)) {
      ++localizers;
      continue;
    }
    geometry_count[geometry_key(h)] += h.frames;
  }
  if (geometry_count.empty())
    throw VolumeError(what + ": the series holds only localizer images (" + std::to_string(localizers) + ")");
  const auto main_geometry =
      std::max_element(geometry_count.begin(), geometry_count.end(),
                       [](const auto& a, const auto& b) { return a.second < b.second; })->first;
  std::int64_t other_geometry = 0;
  std::vector<ImageHeader> slices;
  for (const auto& h : series.images) {
    if (is_localizer(h)) continue;
    if (geometry_key(h) != main_geometry) {
      other_geometry += h.frames;
      continue;
    }
    expand_frames(h, slices, what);
  }
  plan.left_out = static_cast<int>(std::min<std::int64_t>(localizers + other_geometry, 1 << 30));
  if (localizers > 0) plan.warnings.push_back(std::to_string(localizers) + " localizer image(s) left out");
  if (other_geometry > 0)
    plan.warnings.push_back(std::to_string(other_geometry) + " image(s) of another size or orientation left out");
  if (slices.size() > static_cast<std::size_t>(kMaxSlices))
    throw VolumeError(what + ": more than " + std::to_string(kMaxSlices) + " slices in one series");

  const ImageHeader& first = slices.front();
  if (first.samples_per_pixel != 1)
    throw VolumeError(first.file + ": colour images (SamplesPerPixel " + std::to_string(first.samples_per_pixel) +
                      ", " + first.photometric + ") are not a scalar volume");
  if (first.bits_allocated != 8 && first.bits_allocated != 16 && first.bits_allocated != 32)
    throw VolumeError(first.file + ": BitsAllocated " + std::to_string(first.bits_allocated) +
                      " is not supported (8, 16 or 32)");
  if (first.bits_stored < 1 || first.bits_stored > first.bits_allocated)
    throw VolumeError(first.file + ": BitsStored " + std::to_string(first.bits_stored) + " does not fit BitsAllocated " +
                      std::to_string(first.bits_allocated));
  if (first.rows < 1 || first.columns < 1)
    throw VolumeError(first.file + ": the image has no rows or columns");
  for (const auto& s : slices) {
    if (!s.has_position || !s.has_orientation)
      throw VolumeError(s.file + ": no ImagePositionPatient/ImageOrientationPatient: the slices cannot be ordered");
    if (s.bits_allocated != first.bits_allocated || s.bits_stored != first.bits_stored ||
        s.high_bit != first.high_bit || s.pixel_representation != first.pixel_representation ||
        s.samples_per_pixel != 1)
      throw VolumeError(s.file + ": pixel format differs from " + first.file + "'s");
    for (int i = 0; i < 2; ++i)
      if (std::abs(s.pixel_spacing[i] - first.pixel_spacing[i]) > 1e-4 * std::abs(first.pixel_spacing[i]))
        throw VolumeError(s.file + ": PixelSpacing differs from " + first.file + "'s");
  }

  Vec row{first.orientation[0], first.orientation[1], first.orientation[2]};
  Vec col{first.orientation[3], first.orientation[4], first.orientation[5]};
  const double lr = norm(row), lc = norm(col);
  if (std::abs(lr - 1) > 1e-3 || std::abs(lc - 1) > 1e-3)
    throw VolumeError(first.file + ": ImageOrientationPatient is not made of unit vectors");
  for (int i = 0; i < 3; ++i) row[i] /= lr, col[i] /= lc;
  const double skew = dot(row, col);
  if (std::abs(skew) > 1e-3) {
    char buf[160];
    std::snprintf(buf, sizeof buf, ": ImageOrientationPatient's row and column are not orthogonal (%.3f° apart): "
                  "a skewed volume is not supported", std::acos(std::clamp(skew, -1.0, 1.0)) * 180 / 3.14159265358979);
    throw VolumeError(first.file + buf);
  }
  const Vec normal = cross(row, col);

  std::vector<double> along(slices.size());
  for (std::size_t i = 0; i < slices.size(); ++i) along[i] = dot(slices[i].position, normal);
  std::vector<std::size_t> order(slices.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return along[a] < along[b]; });
  for (std::size_t i : order) plan.slices.push_back(slices[i]);
  for (const auto& sl : plan.slices)
    if (!sl.damage.empty()) throw VolumeError(sl.damage);
  std::sort(along.begin(), along.end());
  if (plan.slices.size() < 2)
    throw VolumeError(what + ": " + std::to_string(plan.slices.size()) + " usable slice: a volume needs at least 2");

  std::vector<double> gaps(along.size() - 1);
  for (std::size_t i = 0; i + 1 < along.size(); ++i) gaps[i] = along[i + 1] - along[i];
  std::vector<double> sorted_gaps = gaps;
  std::nth_element(sorted_gaps.begin(), sorted_gaps.begin() + sorted_gaps.size() / 2, sorted_gaps.end());
  const double spacing = sorted_gaps[sorted_gaps.size() / 2];
  for (std::size_t i = 0; i < gaps.size(); ++i) {
    const auto& a = plan.slices[i];
    const auto& b = plan.slices[i + 1];
    if (gaps[i] < 1e-3 * std::max(spacing, 1e-3))
      throw VolumeError(b.file + ": at the same position as " + a.file +
                        " (several acquisitions or echoes in one series are not supported)");
    if (spacing > 0 && std::abs(gaps[i] - spacing) > 0.01 * spacing) {
      const double ratio = gaps[i] / spacing;
      const long whole = std::lround(ratio);
      if (whole >= 2 && std::abs(ratio - double(whole)) < 0.01 * ratio)
        throw VolumeError(what + ": " + std::to_string(whole - 1) + " slice(s) missing between " + a.file + " (at " +
                          mm(along[i]) + ") and " + b.file + " (at " + mm(along[i + 1]) + "): a gap of " +
                          mm(gaps[i]) + " where the spacing is " + mm(spacing));
      throw VolumeError(what + ": slice spacing varies: " + mm(gaps[i]) + " between " + a.file + " and " + b.file +
                        ", " + mm(spacing) + " elsewhere (more than 1% apart)");
    }
  }
  // A tilted gantry: refused whatever the positions say. With the tilt in the positions the volume would be
  // sheared (checked below); without it, the geometry attributes contradict the acquisition, and nothing says
  // which is right.
  for (const auto& sl : plan.slices)
    if (std::abs(sl.gantry_tilt) > 0.01) {
      char buf[200];
      std::snprintf(buf, sizeof buf, ": GantryDetectorTilt is %.2f°: tilted acquisitions are refused (the volume "
                    "would be sheared); resample the series to an orthogonal grid first", sl.gantry_tilt);
      throw VolumeError(sl.file + buf);
    }
  // Positions must move along the normal: a sideways drift is a gantry tilt, and the volume would be sheared.
  // Every slice is checked against the first (two interleaved stacks would pass a first-to-last check).
  Vec drift{0, 0, 0}, span{0, 0, 0};
  double along_span = 0;
  for (const auto& sl : plan.slices) {
    const Vec d = sub(sl.position, plan.slices.front().position);
    const double a = dot(d, normal);
    const Vec side = sub(d, Vec{a * normal[0], a * normal[1], a * normal[2]});
    if (norm(side) > 0.01 * std::abs(a) + 1e-3 && norm(side) > norm(drift)) drift = side, span = d, along_span = a;
  }
  (void)span;
  if (norm(drift) > 0) {
    char buf[200];
    std::snprintf(buf, sizeof buf, ": the slices drift %.3g mm sideways over %.3g mm (a gantry tilt of %.2f°): "
                  "the volume would be sheared; resample it to an orthogonal grid first",
                  norm(drift), std::abs(along_span), std::atan2(norm(drift), std::abs(along_span)) * 180 / 3.14159265358979);
    throw VolumeError(what + buf);
  }

  if (!first.has_pixel_spacing)
    plan.warnings.push_back("no PixelSpacing: 1 mm between rows and between columns assumed");
  plan.dims = {first.columns, first.rows, static_cast<int>(plan.slices.size())};
  plan.spacing = {first.pixel_spacing[1], first.pixel_spacing[0], spacing};
  plan.orientation.axes = {row, col, normal};
  plan.orientation.origin = plan.slices.front().position;
  plan.has_orientation = true;
  check_dims(plan.dims, what);
  check_spacing(plan.spacing, what);
  return plan;
}

DicomSeriesInfo describe_series(const SeriesGroup& series, const std::string& what) {
  DicomSeriesInfo info;
  info.uid = series.uid;
  const ImageHeader& h = series.images.front();
  info.number = h.series_number;
  info.modality = h.modality;
  info.description = h.description;
  std::int64_t images = 0;
  for (const auto& img : series.images) images += img.frames;
  info.images = static_cast<int>(std::min<std::int64_t>(images, 1 << 30));
  try {
    const SlicePlan plan = plan_series(series, what);
    info.usable = static_cast<int>(plan.slices.size());
    info.left_out = plan.left_out;
    info.size = {plan.dims[0], plan.dims[1]};
  } catch (const VolumeError& e) {
    info.problem = e.what();
    info.size = {h.columns, h.rows};
  }
  return info;
}

const SeriesGroup& choose_series(const std::vector<SeriesGroup>& groups, const std::optional<std::string>& series,
                                 const std::string& what) {
  if (groups.empty()) throw VolumeError(what + ": no DICOM image found");
  if (!series) {
    if (groups.size() == 1) return groups.front();
    std::string list;
    for (std::size_t i = 0; i < groups.size(); ++i) {
      const auto& h = groups[i].images.front();
      list += (i ? "; " : "") + std::to_string(i + 1) + ": series " +
              (h.series_number >= 0 ? std::to_string(h.series_number) : std::string("?")) + " " + h.modality + ", " +
              std::to_string(groups[i].images.size()) + " image(s)";
    }
    throw VolumeError(what + ": holds " + std::to_string(groups.size()) +
                      " series; choose one with --series N or series=UID (" + list + ")");
  }
  const std::string& s = *series;
  if (!s.empty() && s.size() <= 6 && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    const long n = std::atol(s.c_str());
    if (n >= 1 && n <= static_cast<long>(groups.size())) return groups[static_cast<std::size_t>(n - 1)];
    throw VolumeError(what + ": series " + s + " does not exist (it holds " + std::to_string(groups.size()) +
                      " series, numbered from 1)");
  }
  for (const auto& g : groups)
    if (g.uid == s) return g;
  throw VolumeError(what + ": no series has the SeriesInstanceUID '" + s + "'");
}

void decode_frame(const ImageHeader& h, const unsigned char* bytes, std::size_t size, float* out) {
  const std::size_t count = static_cast<std::size_t>(h.rows) * static_cast<std::size_t>(h.columns);
  const std::size_t width = static_cast<std::size_t>(h.bits_allocated / 8);
  if (size < count * width)
    throw VolumeError(h.file + ": pixel data holds " + std::to_string(size) + " bytes, the image needs " +
                      std::to_string(count * width));
  if (h.bits_stored < 1 || h.bits_stored > h.bits_allocated)
    throw VolumeError(h.file + ": BitsStored " + std::to_string(h.bits_stored) + " does not fit BitsAllocated " +
                      std::to_string(h.bits_allocated));
  // HighBit places the stored bits; one outside the allocated bits is ignored (they start at bit 0).
  const int top = h.high_bit + 1 - h.bits_stored;
  const int shift = top >= 0 && top <= h.bits_allocated - h.bits_stored ? top : 0;
  const std::uint64_t mask = h.bits_stored >= 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << h.bits_stored) - 1;
  const bool is_signed = h.pixel_representation == 1;
  for (std::size_t i = 0; i < count; ++i) {
    std::uint64_t raw = 0;
    if (width == 1) {
      raw = bytes[i];
    } else if (width == 2) {
      std::uint16_t v;
      std::memcpy(&v, bytes + 2 * i, 2);
      raw = v;
    } else {
      std::uint32_t v;
      std::memcpy(&v, bytes + 4 * i, 4);
      raw = v;
    }
    raw = (raw >> shift) & mask;
    std::int64_t value = static_cast<std::int64_t>(raw);
    if (is_signed && (raw >> (h.bits_stored - 1)) & 1) value -= std::int64_t{1} << h.bits_stored;
    out[i] = static_cast<float>(double(value) * h.slope + h.intercept);
  }
}

namespace {

/// Reads tags and lengths in the data set's byte order.
struct ElementCursor {
  const unsigned char* data;
  std::size_t size;
  bool big = false;
  std::uint16_t u16(std::size_t at) const {
    return big ? static_cast<std::uint16_t>(data[at] << 8 | data[at + 1])
               : static_cast<std::uint16_t>(data[at] | data[at + 1] << 8);
  }
  std::uint32_t u32(std::size_t at) const {
    const std::uint32_t a = data[at], b = data[at + 1], c = data[at + 2], d = data[at + 3];
    return big ? (a << 24 | b << 16 | c << 8 | d) : (a | b << 8 | c << 16 | d << 24);
  }
};

bool long_length_vr(char a, char b) {
  static const char* kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
  for (const char* v : kLong)
    if (v[0] == a && v[1] == b) return true;
  return false;
}

/// The value representations of PS3.5 6.2: anything else is not an explicit-VR element (and GDCM might read it
/// differently from this walk).
bool is_vr(const unsigned char* p) {
  static const char* kVrs[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT", "OB", "OD", "OF",
                               "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST", "SV", "TM", "UC", "UI", "UL", "UN",
                               "UR", "US", "UT", "UV"};
  for (const char* v : kVrs)
    if (p[0] == static_cast<unsigned char>(v[0]) && p[1] == static_cast<unsigned char>(v[1])) return true;
  return false;
}

std::string hex4(unsigned v) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04X", v & 0xFFFF);
  return buf;
}

}  // namespace

std::string header_without_pixels(const std::string& bytes, const ElementWalk& walk) {
  if (walk.pixel_data == static_cast<std::size_t>(-1) || walk.pixel_data > bytes.size()) return bytes;
  std::string head = bytes.substr(0, walk.pixel_data);
  if (walk.big_endian) head.append("\x7F\xE0\x00\x10OW\0\0\0\0\0\0", 12);
  else if (walk.explicit_vr) head.append("\xE0\x7F\x10\x00OW\0\0\0\0\0\0", 12);
  else head.append("\xE0\x7F\x10\x00\0\0\0\0", 8);
  return head;
}

ElementWalk check_element_lengths(const unsigned char* data, std::size_t size, std::uint64_t total,
                                  const std::string& what) {
  ElementWalk walk;
  constexpr std::uint32_t kUndefined = 0xFFFFFFFF;
  constexpr std::uint64_t kOpen = ~std::uint64_t{0};
  // Only DICOM files (PS3.10: a preamble, "DICM", the meta group naming the transfer syntax) are walked, and
  // only those are given to GDCM: without them GDCM guesses an encoding, and a guess this walk did not make
  // could read a hostile length.
  if (size < 132 || std::memcmp(data + 128, "DICM", 4) != 0)
    throw VolumeError(what + ": not a DICOM file (no \"DICM\" after the 128-byte preamble; raw ACR-NEMA files are "
                      "not read)");
  auto damaged = [&](std::size_t at, const std::string& why) {
    return VolumeError(what + ": damaged: " + why + " at byte " + std::to_string(at));
  };
  std::size_t pos = 132;
  ElementCursor c{data, size};
  bool explicit_vr = true;  // group 0002 is always explicit VR little endian
  std::string syntax;
  bool in_meta = true;
  bool in_fragments = false;  // inside encapsulated pixel data: items hold compressed bytes, not elements
  // The data sets being walked: the file's, then one per item of a sequence. Elements of one data set must come
  // in ascending tag order (PS3.5 7.1): GDCM falls back to guessing on a file that breaks it (and asserts).
  struct Level {
    std::uint64_t end;       // where a defined-length item or sequence ends; kOpen until its delimiter
    std::uint32_t last_tag;  // the last element's tag in this data set
    bool sequence;           // a sequence (holds items) rather than a data set (holds elements)
  };
  std::vector<Level> levels{{kOpen, 0, false}};
  while (pos + 8 <= size) {
    while (levels.size() > 1 && levels.back().end != kOpen && pos >= levels.back().end) levels.pop_back();
    if (levels.size() > 64) throw damaged(pos, "sequences nested more than 64 deep");
    std::uint16_t group = c.u16(pos), element = c.u16(pos + 2);
    if (in_meta && group != 0x0002) {
      // The data set begins: its encoding from the transfer syntax.
      in_meta = false;
      // Deflated data sets would be inflated by GDCM past this check: not read at all.
      if (syntax == "1.2.840.10008.1.2.1.99")
        throw VolumeError(what + ": the deflated transfer syntax is not read (inflate it first, e.g. gdcmconv --raw)");
      if (syntax == "1.2.840.10008.1.2") explicit_vr = false;
      else if (syntax == "1.2.840.10008.1.2.2") c.big = true;
      walk.explicit_vr = explicit_vr;
      walk.big_endian = c.big;
      group = c.u16(pos);
      element = c.u16(pos + 2);
    }
    const std::uint32_t tag = std::uint32_t{group} << 16 | element;
    std::size_t header = 8;
    std::uint64_t length = 0;
    if (group == 0xFFFE) {  // item or delimiter: no VR in any encoding
      length = c.u32(pos + 4);
      if (in_fragments) {
        if (element == 0xE0DD) in_fragments = false;
        else if (element != 0xE000 || length == kUndefined) throw damaged(pos, "a pixel data fragment without a length");
        else if (pos + header + length > total)
          throw TruncatedPixelData(what + ": truncated: a pixel data fragment needs " + std::to_string(length) +
                                   " bytes, the file holds " + std::to_string(total - pos - header), walk);
        pos += header + (element == 0xE000 ? static_cast<std::size_t>(length) : 0);
        continue;
      }
      if (element == 0xE000) {
        if (!levels.back().sequence) throw damaged(pos, "an item outside a sequence");
        if (length != kUndefined && pos + header + length > total)
          throw VolumeError(what + ": truncated or damaged: an item at byte " + std::to_string(pos) + " claims " +
                            std::to_string(length) + " bytes, the file holds " + std::to_string(total));
        const std::uint64_t end = length == kUndefined ? kOpen : pos + header + length;
        if (end != kOpen && levels.back().end != kOpen && end > levels.back().end)
          throw damaged(pos, "an item running past the end of its sequence");
        levels.push_back({end, 0, false});
      } else if (element == 0xE00D) {  // item delimiter: the item's data set ends
        if (levels.back().sequence || levels.size() < 2) throw damaged(pos, "an item delimiter outside an item");
        levels.pop_back();
      } else if (element == 0xE0DD) {  // sequence delimiter
        if (!levels.back().sequence) throw damaged(pos, "a sequence delimiter outside a sequence");
        levels.pop_back();
      } else {
        throw damaged(pos, "an unknown item tag (FFFE," + hex4(element) + ")");
      }
      pos += header;
      continue;
    }
    if (levels.back().sequence) throw damaged(pos, "an element where a sequence's item belongs");
    if (levels.size() == 1 && group == 0x7FE0 && element == 0x0010) walk.pixel_data = pos;
    if (tag <= levels.back().last_tag)
      throw damaged(pos, "element (" + hex4(group) + "," + hex4(element) + ") out of ascending tag order");
    levels.back().last_tag = tag;
    if (explicit_vr || in_meta) {
      if (!is_vr(data + pos + 4))
        throw damaged(pos, "no value representation for (" + hex4(group) + "," + hex4(element) + ")");
      if (long_length_vr(static_cast<char>(data[pos + 4]), static_cast<char>(data[pos + 5]))) {
        if (pos + 12 > size) break;
        header = 12;
        length = c.u32(pos + 8);
      } else {
        length = c.u16(pos + 6);
      }
    } else {
      length = c.u32(pos + 4);
    }
    if (length == kUndefined) {  // a sequence (or encapsulated pixel data): its items follow
      // An undefined-length UN holds implicit-VR elements inside an explicit data set, which GDCM reads on:
      // refused rather than left unwalked.
      if (explicit_vr && data[pos + 4] == 'U' && data[pos + 5] == 'N')
        throw damaged(pos, "a sequence stored as UN (" + hex4(group) + "," + hex4(element) + ") is not read");
      if (group == 0x7FE0 && element == 0x0010) in_fragments = true;
      else levels.push_back({kOpen, 0, true});
      pos += header;
      continue;
    }
    if (pos + header + length > total) {
      if (group == 0x7FE0 && element == 0x0010)
        throw TruncatedPixelData(what + ": truncated: its pixel data needs " + std::to_string(length) +
                                 " bytes, the file holds " + std::to_string(total - pos - header), walk);
      throw VolumeError(what + ": truncated or damaged: element (" + hex4(group) + "," + hex4(element) + ") at byte " +
                        std::to_string(pos) + " claims " + std::to_string(length) + " bytes, the file holds " +
                        std::to_string(total));
    }
    if (in_meta && group == 0x0002 && element == 0x0010 && pos + header + length <= size) {
      syntax.assign(reinterpret_cast<const char*>(data + pos + header), static_cast<std::size_t>(length));
      while (!syntax.empty() && (syntax.back() == '\0' || syntax.back() == ' ')) syntax.pop_back();
    }
    // A UN that holds items is a sequence in implicit VR inside this explicit data set: GDCM would parse it with
    // a dictionary this walk does not have, so it is refused rather than left unchecked.
    if (explicit_vr && data[pos + 4] == 'U' && data[pos + 5] == 'N' && length >= 8 && pos + header + 4 <= size &&
        c.u16(pos + header) == 0xFFFE && c.u16(pos + header + 2) == 0xE000)
      throw damaged(pos, "a sequence stored as UN (" + hex4(group) + "," + hex4(element) + ") is not read");
    // A sequence of defined length (or, in implicit VR, an element that holds items): walk into its items.
    const bool is_sequence = (explicit_vr && data[pos + 4] == 'S' && data[pos + 5] == 'Q') ||
                             (!explicit_vr && length >= 8 && pos + header + 4 <= size &&
                              c.u16(pos + header) == 0xFFFE && c.u16(pos + header + 2) == 0xE000);
    if (levels.back().end != kOpen && pos + header + length > levels.back().end)
      throw damaged(pos, "element (" + hex4(group) + "," + hex4(element) + ") running past the end of its item");
    if (is_sequence && length > 0) {
      levels.push_back({pos + header + length, 0, true});
      pos += header;
    } else {
      pos += header + static_cast<std::size_t>(length);
    }
  }
  return walk;
}

}  // namespace iso::dicom_detail
