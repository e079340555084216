/// \file volume_dicom.cpp
/// DICOM sources read through GDCM (dicom.h): finding the files of a folder, a .zip (through minizip, in
/// memory, sizes capped) or one file; reading each header up to the pixel data for the series logic
/// (dicom_series.cpp); then decoding the chosen slices' pixels. Only geometry, pixel format and the series'
/// public description are read out of a header: patient attributes never leave GDCM's own data set.
/// Built without GDCM (ISO_HAVE_GDCM undefined), every entry point says so.

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>

#include "iso/dicom_series.h"
#include "iso/dicom.h"

#ifdef ISO_HAVE_GDCM
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmJPEG2000Codec.h>
#include <gdcmJPEGCodec.h>
#include <gdcmJPEGLSCodec.h>
#include <gdcmRAWCodec.h>
#include <gdcmRLECodec.h>
#include <gdcmReader.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmTrace.h>
#include <gdcmTransferSyntax.h>
#include <unzip.h>
#endif

namespace iso {

namespace fs = std::filesystem;

bool is_dicom_source(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return true;
  std::string lower = path;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  auto ends = [&](const char* s) {
    const std::size_t n = std::strlen(s);
    return lower.size() >= n && lower.compare(lower.size() - n, n, s) == 0;
  };
  if (ends(".zip") || ends(".dcm") || ends(".dicom")) return true;
  std::ifstream in(path, std::ios::binary);
  char head[132];
  if (!in.read(head, sizeof head)) return false;
  return std::memcmp(head + 128, "DICM", 4) == 0;
}

#ifndef ISO_HAVE_GDCM

namespace {
[[noreturn]] void no_dicom(const std::string& path) {
  throw VolumeError(path + ": this build of isowave reads no DICOM (GDCM was not found when it was configured; "
                    "install libgdcm-dev and libminizip-dev and rebuild)");
}
}  // namespace

bool dicom_supported() { return false; }
std::vector<std::string> dicom_transfer_syntaxes() { return {}; }
std::vector<DicomSeriesInfo> list_dicom_series(const std::string& path) { no_dicom(path); }
Volume load_dicom(const std::string& path, const LoadOptions&, const ProgressFn&) { no_dicom(path); }

#else

namespace {

using dicom_detail::ImageHeader;
using dicom_detail::SeriesGroup;

// Bounds on what one source may make the reader do: a hostile .zip (or folder) must not exhaust memory or time.
constexpr std::size_t kMaxFiles = 100000;
constexpr std::uint64_t kMaxFileBytes = std::uint64_t{2} << 30;     // one file or archive entry
constexpr std::uint64_t kMaxArchiveBytes = std::uint64_t{8} << 30;  // all entries of an archive, inflated, per pass
constexpr std::size_t kMaxTextBytes = 4096;                          // a text attribute we read

/// GDCM reports problems on std::cerr by default; its messages could quote header contents. Silence it once.
void quiet_gdcm() {
  static const bool done = [] {
    gdcm::Trace::SetDebug(false);
    gdcm::Trace::SetWarning(false);
    gdcm::Trace::SetError(false);
    return true;
  }();
  (void)done;
}

/// The files of a source: paths of a folder's files, entry names of an archive, or the one file.
struct Source {
  enum class Kind { folder, archive, file } kind = Kind::file;
  std::string path;
  std::vector<std::string> names;
  std::string display(std::size_t i) const { return kind == Kind::archive ? path + ":" + names[i] : names[i]; }
};

bool is_zip(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[4];
  return in.read(magic, 4) && std::memcmp(magic, "PK\x03\x04", 4) == 0;
}

/// Opens an archive for minizip; throws when it is not one.
std::unique_ptr<void, int (*)(unzFile)> open_zip(const std::string& path) {
  std::unique_ptr<void, int (*)(unzFile)> zip(unzOpen64(path.c_str()), &unzClose);
  if (!zip) throw VolumeError(path + ": cannot open the archive (not a zip file, or a damaged one)");
  return zip;
}

/// The name of the archive's current entry ("" for a folder entry) and the size its directory says it has.
std::string entry_name(unzFile zip, const std::string& path, std::uint64_t* size = nullptr) {
  unz_file_info64 info{};
  char raw_name[1024];
  if (unzGetCurrentFileInfo64(zip, &info, raw_name, sizeof raw_name, nullptr, 0, nullptr, 0) != UNZ_OK)
    throw VolumeError(path + ": a damaged archive (an entry cannot be read)");
  if (size) *size = info.uncompressed_size;
  // minizip leaves the name unterminated when it fills the buffer; control characters would reach messages.
  std::string name(raw_name, strnlen(raw_name, sizeof raw_name));
  if (info.size_filename >= sizeof raw_name) throw VolumeError(path + ": an entry name longer than 1023 bytes");
  for (char& ch : name)
    if (static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f) ch = '?';
  return !name.empty() && name.back() == '/' ? std::string() : name;
}

/// The regular files of an archive, from its central directory (nothing is inflated).
std::vector<std::string> archive_names(const std::string& path) {
  auto zip = open_zip(path);
  std::vector<std::string> names;
  for (int r = unzGoToFirstFile(zip.get()); r != UNZ_END_OF_LIST_OF_FILE; r = unzGoToNextFile(zip.get())) {
    if (r != UNZ_OK) throw VolumeError(path + ": a damaged archive (its directory cannot be read)");
    std::string name = entry_name(zip.get(), path);
    if (name.empty()) continue;
    if (names.size() >= kMaxFiles) throw VolumeError(path + ": more than " + std::to_string(kMaxFiles) + " files in the archive");
    names.push_back(std::move(name));
  }
  return names;
}

/// Inflates the current entry into `bytes`: at most `limit` bytes (0: all of it). Returns whether that is all of
/// it. `total` counts what this pass inflated, against the archive's cap.
bool inflate_entry(unzFile zip, const std::string& what, std::size_t limit, std::uint64_t& total, std::string& bytes) {
  if (unzOpenCurrentFile(zip) != UNZ_OK)
    throw VolumeError(what + ": cannot be read (encrypted, or an unsupported compression method)");
  bytes.clear();
  char chunk[1 << 16];
  int n = 0;
  bool complete = true;
  while ((n = unzReadCurrentFile(zip, chunk, sizeof chunk)) > 0) {
    total += static_cast<std::uint64_t>(n);
    if (bytes.size() + static_cast<std::size_t>(n) > kMaxFileBytes || total > kMaxArchiveBytes) {
      unzCloseCurrentFile(zip);
      throw VolumeError(what + ": the archive inflates past " + std::to_string(kMaxArchiveBytes >> 30) +
                        " GiB (or one file past " + std::to_string(kMaxFileBytes >> 30) + " GiB)");
    }
    bytes.append(chunk, static_cast<std::size_t>(n));
    if (limit > 0 && bytes.size() >= limit) {
      complete = false;
      break;
    }
  }
  const int closed = unzCloseCurrentFile(zip);  // CRC is checked only when the whole entry was read
  if (n < 0 || (complete && closed != UNZ_OK))
    throw VolumeError(what + (closed == UNZ_CRCERROR ? ": fails its CRC check (a damaged archive)"
                                                     : ": cannot be inflated (a damaged archive)"));
  return complete;
}

/// One pass over the archive's regular files that `want` accepts: `fn(index, bytes, total, complete)` with the
/// first `limit` inflated bytes (0: all) of an entry of `total` bytes. When fn returns false for a partial entry,
/// it is inflated whole and fn called again. minizip (zlib's own unzip) reads stored and deflated entries and
/// zip64; a CRC mismatch is an error.
void for_each_archive_entry(const std::string& path, const std::function<bool(std::size_t)>& want, std::size_t limit,
                            const std::function<bool(std::size_t, const std::string&, std::uint64_t, bool)>& fn) {
  auto zip = open_zip(path);
  std::uint64_t total = 0;
  std::size_t index = 0;
  std::string bytes;
  for (int r = unzGoToFirstFile(zip.get()); r != UNZ_END_OF_LIST_OF_FILE; r = unzGoToNextFile(zip.get())) {
    if (r != UNZ_OK) throw VolumeError(path + ": a damaged archive (its directory cannot be read)");
    std::uint64_t declared = 0;
    const std::string name = entry_name(zip.get(), path, &declared);
    if (name.empty()) continue;
    const std::size_t i = index++;
    if (!want(i)) continue;
    const std::string what = path + ":" + name;
    const bool complete = inflate_entry(zip.get(), what, limit, total, bytes);
    // A partial entry's size is what the directory says (inflating it whole checks that, and its CRC).
    if (!fn(i, bytes, complete ? bytes.size() : std::min<std::uint64_t>(declared, kMaxFileBytes), complete) &&
        !complete) {
      inflate_entry(zip.get(), what, 0, total, bytes);
      fn(i, bytes, bytes.size(), true);
    }
  }
}

Source open_source(const std::string& path) {
  Source s;
  s.path = path;
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    s.kind = Source::Kind::folder;
    for (auto it = fs::recursive_directory_iterator(path, fs::directory_options::skip_permission_denied, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      if (!it->is_regular_file(ec)) continue;
      if (s.names.size() >= kMaxFiles) throw VolumeError(path + ": more than " + std::to_string(kMaxFiles) + " files");
      s.names.push_back(it->path().string());
    }
    if (ec) throw VolumeError(path + ": cannot list the folder (" + ec.message() + ")");
    std::sort(s.names.begin(), s.names.end());
    return s;
  }
  if (!fs::exists(path, ec)) throw VolumeError(path + ": no such file or folder");
  if (is_zip(path)) {
    s.kind = Source::Kind::archive;
    s.names = archive_names(path);
    return s;
  }
  s.names.push_back(path);
  return s;
}

/// Reads the first `limit` bytes (0: all) of a file of the folder into `bytes`; returns its size.
std::uint64_t read_prefix(const std::string& path, std::size_t limit, std::string& bytes) {
  std::error_code ec;
  const std::uint64_t size = fs::file_size(path, ec);
  if (ec) throw VolumeError(path + ": cannot read the file (" + ec.message() + ")");
  if (size > kMaxFileBytes) throw VolumeError(path + ": larger than " + std::to_string(kMaxFileBytes >> 30) + " GiB");
  const std::size_t want = limit > 0 ? static_cast<std::size_t>(std::min<std::uint64_t>(size, limit)) : size;
  std::ifstream in(path, std::ios::binary);
  bytes.resize(want);
  if (!in || !in.read(bytes.data(), static_cast<std::streamsize>(want)))
    throw VolumeError(path + ": cannot read the file");
  return size;
}

/// Visits the files of `s` whose index is in `wanted` (all when empty), in index order, as `fn(index, bytes,
/// total, complete)`: the first `prefix` bytes (0: whole) of a file of `total` bytes. When fn returns false for
/// a partial file (its header went past the prefix), fn is called again with the whole file.
void for_each_file(const Source& s, const std::vector<bool>& wanted, std::size_t prefix,
                   const std::function<bool(std::size_t, const std::string&, std::uint64_t, bool)>& fn) {
  auto want = [&](std::size_t i) { return wanted.empty() || (i < wanted.size() && wanted[i]); };
  if (s.kind == Source::Kind::archive) {
    for_each_archive_entry(s.path, want, prefix, fn);
    return;
  }
  std::string bytes;
  for (std::size_t i = 0; i < s.names.size(); ++i) {
    if (!want(i)) continue;
    const std::uint64_t total = read_prefix(s.names[i], prefix, bytes);
    const bool complete = bytes.size() == total;
    if (!fn(i, bytes, total, complete) && !complete) {
      read_prefix(s.names[i], 0, bytes);
      fn(i, bytes, total, true);
    }
  }
}

/// True when the bytes carry the DICOM preamble ("DICM" at 128).
bool has_preamble(const std::string& bytes) { return bytes.size() >= 132 && bytes.compare(128, 4, "DICM") == 0; }

// --- reading attributes ---------------------------------------------------------------------------------------

const gdcm::ByteValue* value_of(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element) {
  const gdcm::Tag tag(group, element);
  if (!ds.FindDataElement(tag)) return nullptr;
  return ds.GetDataElement(tag).GetByteValue();
}

std::string text(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element) {
  const gdcm::ByteValue* bv = value_of(ds, group, element);
  const char* p = bv ? bv->GetPointer() : nullptr;
  if (!p) return {};
  std::string s(p, std::min<std::size_t>(bv->GetLength(), kMaxTextBytes));
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  // Keep what reaches messages and listings printable.
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 && c != '\\') c = ' ';
  return s;
}

int decimals(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, double* out, int n) {
  return dicom_detail::parse_decimals(text(ds, group, element), out, n);
}

int integer(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, int fallback) {
  double v = 0;
  if (decimals(ds, group, element, &v, 1) != 1 || std::abs(v) > 1e9) return fallback;
  return static_cast<int>(v);
}

/// An unsigned short (VR US), little endian as every transfer syntax GDCM hands us keeps it in memory.
int ushort(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, int fallback) {
  const gdcm::ByteValue* bv = value_of(ds, group, element);
  const char* p = bv ? bv->GetPointer() : nullptr;
  if (!p || bv->GetLength() < 2) return fallback;
  unsigned char b[2];
  std::memcpy(b, p, 2);
  return b[0] | (b[1] << 8);
}

/// The first item's data set of a sequence attribute, or null.
const gdcm::DataSet* item(const gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, std::size_t n,
                          gdcm::SmartPointer<gdcm::SequenceOfItems>& holder) {
  const gdcm::Tag tag(group, element);
  if (!ds.FindDataElement(tag)) return nullptr;
  holder = ds.GetDataElement(tag).GetValueAsSQ();
  if (!holder || n == 0 || n > holder->GetNumberOfItems()) return nullptr;
  return &holder->GetItem(n).GetNestedDataSet();
}

/// Enhanced multi-frame files keep geometry in functional groups: shared ones for all frames, per-frame ones
/// for positions. Reads what the top level did not say.
void read_functional_groups(const gdcm::DataSet& ds, ImageHeader& h) {
  gdcm::SmartPointer<gdcm::SequenceOfItems> shared_sq, sub_sq, per_sq, pos_sq;
  if (const gdcm::DataSet* shared = item(ds, 0x5200, 0x9229, 1, shared_sq)) {
    if (const gdcm::DataSet* m = item(*shared, 0x0028, 0x9110, 1, sub_sq)) {
      if (!h.has_pixel_spacing) h.has_pixel_spacing = decimals(*m, 0x0028, 0x0030, h.pixel_spacing.data(), 2) == 2;
      decimals(*m, 0x0018, 0x0088, &h.slice_spacing, 1);
    }
    if (!h.has_orientation)
      if (const gdcm::DataSet* o = item(*shared, 0x0020, 0x9116, 1, sub_sq))
        h.has_orientation = decimals(*o, 0x0020, 0x0037, h.orientation.data(), 6) == 6;
    if (const gdcm::DataSet* t = item(*shared, 0x0028, 0x9145, 1, sub_sq)) {
      decimals(*t, 0x0028, 0x1053, &h.slope, 1);
      decimals(*t, 0x0028, 0x1052, &h.intercept, 1);
    }
  }
  const gdcm::Tag per_frame(0x5200, 0x9230);
  if (h.frames > 1 && ds.FindDataElement(per_frame)) {
    per_sq = ds.GetDataElement(per_frame).GetValueAsSQ();
    if (per_sq && per_sq->GetNumberOfItems() == static_cast<gdcm::SequenceOfItems::SizeType>(h.frames)) {
      for (int f = 1; f <= h.frames; ++f) {
        const gdcm::DataSet* p = item(per_sq->GetItem(static_cast<std::size_t>(f)).GetNestedDataSet(), 0x0020, 0x9113, 1, pos_sq);
        std::array<double, 3> pos{};
        if (!p || decimals(*p, 0x0020, 0x0032, pos.data(), 3) != 3) {
          h.frame_positions.clear();
          break;
        }
        h.frame_positions.push_back(pos);
      }
      if (!h.frame_positions.empty() && !h.has_position) {
        h.position = h.frame_positions.front();
        h.has_position = true;
      }
    }
  }
}

/// The header of one file, read up to its pixel data; false when it is not a DICOM image.
bool read_header(std::istream& in, const std::string& display, std::size_t entry, ImageHeader& h) {
  gdcm::Reader reader;
  reader.SetStream(in);
  try {
    if (!reader.ReadUpToTag(gdcm::Tag(0x7fe0, 0x0010))) return false;
  } catch (...) {
    return false;
  }
  if (in.eof()) return false;  // the stream ended before the pixel data: a partial header
  const gdcm::DataSet& ds = reader.GetFile().GetDataSet();
  h.file = display;
  h.entry = entry;
  h.rows = ushort(ds, 0x0028, 0x0010, 0);
  h.columns = ushort(ds, 0x0028, 0x0011, 0);
  if (h.rows == 0 || h.columns == 0) return false;  // not an image (a DICOMDIR, a report, ...)
  h.series_uid = text(ds, 0x0020, 0x000e);
  h.series_number = integer(ds, 0x0020, 0x0011, -1);
  h.modality = text(ds, 0x0008, 0x0060);
  h.description = text(ds, 0x0008, 0x103e);
  h.image_type = text(ds, 0x0008, 0x0008);
  h.photometric = text(ds, 0x0028, 0x0004);
  h.frames = std::max(1, integer(ds, 0x0028, 0x0008, 1));
  h.samples_per_pixel = ushort(ds, 0x0028, 0x0002, 1);
  h.bits_allocated = ushort(ds, 0x0028, 0x0100, 0);
  h.bits_stored = ushort(ds, 0x0028, 0x0101, h.bits_allocated);
  h.high_bit = ushort(ds, 0x0028, 0x0102, h.bits_stored - 1);
  h.pixel_representation = ushort(ds, 0x0028, 0x0103, 0);
  h.has_position = decimals(ds, 0x0020, 0x0032, h.position.data(), 3) == 3;
  h.has_orientation = decimals(ds, 0x0020, 0x0037, h.orientation.data(), 6) == 6;
  h.has_pixel_spacing = decimals(ds, 0x0028, 0x0030, h.pixel_spacing.data(), 2) == 2;
  decimals(ds, 0x0028, 0x1053, &h.slope, 1);
  decimals(ds, 0x0028, 0x1052, &h.intercept, 1);
  h.rescale_type = text(ds, 0x0028, 0x1054);
  decimals(ds, 0x0018, 0x1120, &h.gantry_tilt, 1);
  decimals(ds, 0x0018, 0x0088, &h.slice_spacing, 1);
  read_functional_groups(ds, h);
  if (!(h.slope != 0)) h.slope = 1;  // a zero slope would flatten the volume: it means "absent"
  if (h.frames > (1 << 24)) h.frames = 1 << 24;  // far past any volume; expand_frames refuses it by voxels
  if (!h.has_pixel_spacing) h.pixel_spacing = {1, 1};
  const char* ts = reader.GetFile().GetHeader().GetDataSetTransferSyntax().GetString();
  h.transfer_syntax = ts ? ts : "";
  return true;
}

struct Scan {
  Source source;
  std::vector<SeriesGroup> groups;
};

Scan scan(const std::string& path, const ProgressFn& progress) {
  quiet_gdcm();
  Scan s{open_source(path), {}};
  std::vector<ImageHeader> headers;
  const double n = std::max<std::size_t>(s.source.names.size(), 1);
  // Archive entries are inflated twice (headers, then the chosen slices' pixels), the first time only as far as
  // a header goes: 1 MiB holds any but an enhanced multi-frame header, and those are read again whole.
  for_each_file(s.source, {}, std::size_t{1} << 20,
                [&](std::size_t i, const std::string& bytes, std::uint64_t total, bool complete) {
    // Lengths first: GDCM would allocate whatever a hostile element claims. A file with the DICOM preamble that
    // fails is a damaged DICOM file (an error); any other is not DICOM at all (skipped, like a README).
    // A prefix is checked against its own size, not the size the zip's directory claims (a hostile archive
    // chooses that): an element running past the prefix means "read the file whole", then checked in full.
    std::string damage;
    dicom_detail::ElementWalk walk;
    try {
      walk = dicom_detail::check_element_lengths(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(),
                                                 complete ? total : bytes.size(), s.source.display(i));
    } catch (const dicom_detail::TruncatedPixelData& e) {
      // The header is whole. Cut short for real: the image joins its series, which then cannot be loaded.
      walk = e.walk;
      if (complete) damage = e.what();
    } catch (const VolumeError&) {
      if (!complete && has_preamble(bytes)) return false;
      if (has_preamble(bytes) || s.source.kind == Source::Kind::file) throw;
      return true;
    }
    // GDCM sees the header only: it sizes the pixel data element it stops at, whatever length that claims.
    std::istringstream in(dicom_detail::header_without_pixels(bytes, walk));
    ImageHeader h;
    const bool read = read_header(in, s.source.display(i), i, h);
    h.damage = damage;
    if (!read && !complete) return false;  // the prefix ended inside the header: read it whole
    if (read) headers.push_back(std::move(h));
    if (progress) progress(0.3 * double(i + 1) / n);
    return true;
  });
  if (headers.empty()) {
    if (s.source.kind == Source::Kind::file) throw VolumeError(path + ": not a DICOM image");
    throw VolumeError(path + (s.source.kind == Source::Kind::folder ? ": a folder without any DICOM image ("
                                                                   : ": an archive without any DICOM image (") +
                      std::to_string(s.source.names.size()) + " file(s) looked at)");
  }
  s.groups = dicom_detail::group_series(std::move(headers));
  return s;
}

}  // namespace

bool dicom_supported() { return true; }

std::vector<std::string> dicom_transfer_syntaxes() {
  const std::pair<gdcm::TransferSyntax::TSType, const char*> kSyntaxes[] = {
      {gdcm::TransferSyntax::ImplicitVRLittleEndian, "implicit VR little endian"},
      {gdcm::TransferSyntax::ExplicitVRLittleEndian, "explicit VR little endian"},
      {gdcm::TransferSyntax::ExplicitVRBigEndian, "explicit VR big endian"},
      {gdcm::TransferSyntax::JPEGBaselineProcess1, "JPEG baseline (lossy, 8 bit)"},
      {gdcm::TransferSyntax::JPEGExtendedProcess2_4, "JPEG extended (lossy, 12 bit)"},
      {gdcm::TransferSyntax::JPEGLosslessProcess14, "JPEG lossless"},
      {gdcm::TransferSyntax::JPEGLosslessProcess14_1, "JPEG lossless, first-order prediction"},
      {gdcm::TransferSyntax::JPEGLSLossless, "JPEG-LS lossless"},
      {gdcm::TransferSyntax::JPEGLSNearLossless, "JPEG-LS near-lossless"},
      {gdcm::TransferSyntax::JPEG2000Lossless, "JPEG 2000 lossless"},
      {gdcm::TransferSyntax::JPEG2000, "JPEG 2000"},
      {gdcm::TransferSyntax::RLELossless, "RLE lossless"},
  };
  gdcm::RAWCodec raw;
  gdcm::JPEGCodec jpeg;
  gdcm::JPEGLSCodec jpegls;
  gdcm::JPEG2000Codec j2k;
  gdcm::RLECodec rle;
  std::vector<std::string> out;
  for (const auto& [type, name] : kSyntaxes) {
    const gdcm::TransferSyntax ts(type);
    const bool decodes = raw.CanDecode(ts) || jpeg.CanDecode(ts) || jpegls.CanDecode(ts) || j2k.CanDecode(ts) ||
                         rle.CanDecode(ts);
    if (decodes) out.push_back(std::string(name) + " (" + gdcm::TransferSyntax::GetTSString(type) + ")");
  }
  return out;
}

std::vector<DicomSeriesInfo> list_dicom_series(const std::string& path) {
  const Scan s = scan(path, {});
  std::vector<DicomSeriesInfo> out;
  for (const auto& g : s.groups) out.push_back(dicom_detail::describe_series(g, path));
  return out;
}

namespace {

/// Decodes one file's pixels into the slices `ks` of the plan (several for a multi-frame file) in `out`.
void decode_file(const dicom_detail::SlicePlan& plan, const std::vector<std::size_t>& ks, const std::string& file,
                 const std::string& bytes, std::vector<char>& pixels, float* out) {
  const ImageHeader& h = plan.slices[ks.front()];
  // Checked whole, pixel data included: GDCM pads a cut one with zeros, and allocates what lengths claim.
  dicom_detail::check_element_lengths(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), bytes.size(),
                                      file);
  std::istringstream in(bytes);
  gdcm::ImageReader reader;
  reader.SetStream(in);
  bool read = false;
  try {
    read = reader.Read();
  } catch (...) {
  }
  if (!read) throw VolumeError(file + ": cannot read the image (truncated or damaged)");
  const gdcm::Image& image = reader.GetImage();
  const std::size_t plane = static_cast<std::size_t>(plan.dims[0]) * static_cast<std::size_t>(plan.dims[1]);
  const std::size_t frame_bytes = plane * static_cast<std::size_t>(h.bits_allocated / 8);
  const std::size_t length = image.GetBufferLength();
  if (image.GetPixelFormat().GetBitsAllocated() != h.bits_allocated || length < frame_bytes)
    throw VolumeError(file + ": the pixel data does not match the header (" + std::to_string(length) + " bytes)");
  pixels.resize(length);
  bool decoded = false;
  try {
    decoded = image.GetBuffer(pixels.data());
  } catch (...) {
  }
  if (!decoded)
    throw VolumeError(file + ": cannot decode the pixel data (transfer syntax " + h.transfer_syntax +
                      "; see `isowave info --formats`)");
  for (std::size_t k : ks) {
    const ImageHeader& slice = plan.slices[k];
    const std::size_t offset = static_cast<std::size_t>(slice.frame) * frame_bytes;
    if (offset + frame_bytes > length)
      throw VolumeError(file + ": frame " + std::to_string(slice.frame + 1) + " is missing from the pixel data");
    dicom_detail::decode_frame(slice, reinterpret_cast<const unsigned char*>(pixels.data()) + offset, frame_bytes,
                               out + k * plane);
  }
}

}  // namespace

Volume load_dicom(const std::string& path, const LoadOptions& opts, const ProgressFn& progress) {
  const Scan s = scan(path, progress);
  const SeriesGroup& series = dicom_detail::choose_series(s.groups, opts.series, path);
  const dicom_detail::SlicePlan plan = dicom_detail::plan_series(series, path);

  Volume v;
  v.dims = plan.dims;
  v.spacing = opts.spacing ? *opts.spacing : plan.spacing;
  check_spacing(v.spacing, path);
  v.source = path;
  v.orientation = plan.orientation;
  v.warnings = plan.warnings;
  const ImageHeader& first = plan.slices.front();
  v.modality = first.modality;
  v.description = first.description;
  v.unit = !first.rescale_type.empty() ? first.rescale_type : (first.modality == "CT" ? "HU" : "");
  if (first.photometric == "MONOCHROME1")
    v.warnings.push_back("MONOCHROME1: low values display bright; the values are used as stored");
  const std::size_t plane = static_cast<std::size_t>(v.dims[0]) * static_cast<std::size_t>(v.dims[1]);
  const std::uint64_t sample_bytes = std::uint64_t{plane} * static_cast<std::uint64_t>(v.dims[2]) * sizeof(float);
  if (sample_bytes > opts.max_bytes.value_or(kMaxLoadBytes))
    throw VolumeError(path + ": the series takes " + std::to_string(sample_bytes >> 20) + " MiB as float32, more than " +
                      std::to_string(opts.max_bytes.value_or(kMaxLoadBytes) >> 20) + " MiB allowed here");
  v.samples.resize(plane * static_cast<std::size_t>(v.dims[2]));

  // Which slices (and frames) each file supplies.
  std::vector<bool> wanted(s.source.names.size(), false);
  std::vector<std::vector<std::size_t>> slices_of(s.source.names.size());
  for (std::size_t k = 0; k < plan.slices.size(); ++k) {
    wanted[plan.slices[k].entry] = true;
    slices_of[plan.slices[k].entry].push_back(k);
  }
  std::atomic<std::size_t> done{0};
  auto report = [&] {
    if (progress) progress(0.3 + 0.7 * double(done.load()) / double(plan.slices.size()));
  };
  if (s.source.kind != Source::Kind::folder) {
    std::vector<char> pixels;
    for_each_file(s.source, wanted, 0, [&](std::size_t entry, const std::string& bytes, std::uint64_t, bool) {
      decode_file(plan, slices_of[entry], s.source.display(entry), bytes, pixels, v.samples.data());
      done += slices_of[entry].size();
      report();
      return true;
    });
  } else {
    // Files of a folder decode in parallel (JPEG lossless and JPEG 2000 cost far more than reading): a few
    // threads of the loader's own, not the render pool, so a load never holds up a frame.
    std::vector<std::size_t> entries;
    for (std::size_t i = 0; i < wanted.size(); ++i)
      if (wanted[i]) entries.push_back(i);
    const unsigned threads = std::max(1u, std::min({4u, std::thread::hardware_concurrency(),
                                                    static_cast<unsigned>(entries.size())}));
    std::atomic<std::size_t> next{0};
    std::mutex error_mutex;
    std::exception_ptr error;
    auto work = [&](bool reporter) {
      std::vector<char> pixels;
      std::string bytes;
      for (std::size_t n; (n = next++) < entries.size();) {
        const std::size_t entry = entries[n];
        try {
          read_prefix(s.source.names[entry], 0, bytes);
          decode_file(plan, slices_of[entry], s.source.display(entry), bytes, pixels, v.samples.data());
        } catch (...) {
          std::lock_guard<std::mutex> lock(error_mutex);
          if (!error) error = std::current_exception();
          next = entries.size();  // the others stop at their next file
        }
        done += slices_of[entry].size();
        if (reporter) report();
      }
    };
    std::vector<std::thread> pool;
    for (unsigned t = 1; t < threads; ++t) pool.emplace_back(work, false);
    work(true);
    for (auto& t : pool) t.join();
    if (error) std::rethrow_exception(error);
  }
  if (done != plan.slices.size())
    throw VolumeError(path + ": " + std::to_string(plan.slices.size() - done) + " slice(s) could not be read back");
  return v;
}

#endif  // ISO_HAVE_GDCM

}  // namespace iso
