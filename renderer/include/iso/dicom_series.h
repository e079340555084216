#pragma once
/// \file dicom_series.h (detail of dicom.h; public for its unit tests and the fuzzer)
/// The DICOM series logic, apart from any file reading (so it is unit-tested on made-up headers and fuzzed with
/// the reader): what one image's header says about its place in space, grouping images into series, and turning
/// one series into an ordered, uniformly spaced stack of slices — or a VolumeError saying why it is not one.
/// Only geometry, pixel format and the series' public description live here: no patient attribute is ever read.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "iso/dicom.h"
#include "iso/volume.h"

namespace iso::dicom_detail {

/// What one image (one file, or one multi-frame file) says of itself.
struct ImageHeader {
  std::string file;            ///< as shown in messages: the path, or "archive.zip:entry"
  std::size_t entry = 0;       ///< index of its file in the source (see volume_dicom.cpp)
  std::string series_uid, modality, description, image_type, photometric, transfer_syntax;
  int series_number = -1;
  int rows = 0, columns = 0, frames = 1;
  int bits_allocated = 0, bits_stored = 0, high_bit = 0, pixel_representation = 0, samples_per_pixel = 1;
  bool has_position = false, has_orientation = false, has_pixel_spacing = false;
  std::array<double, 3> position{};     ///< ImagePositionPatient, mm (LPS)
  std::array<double, 6> orientation{};  ///< ImageOrientationPatient: row direction, then column direction
  std::array<double, 2> pixel_spacing{1, 1};  ///< PixelSpacing: between rows (along j), between columns (along i)
  double slope = 1, intercept = 0;
  std::string rescale_type;   ///< RescaleType, when given ("HU", "US", ...)
  double gantry_tilt = 0;     ///< GantryDetectorTilt, degrees
  double slice_spacing = 0;   ///< SpacingBetweenSlices (multi-frame files), 0 when absent
  /// Multi-frame files: each frame's ImagePositionPatient (enhanced files' per-frame groups), when given.
  std::vector<std::array<double, 3>> frame_positions;
  int frame = 0;              ///< which frame of the file a planned slice is
  /// Why its pixels cannot be read (a truncated pixel data element), found before any pixel was decoded: a
  /// series planned with this image fails with it, while listings still show the series.
  std::string damage;
};

/// Images of one SeriesInstanceUID, in no particular order.
struct SeriesGroup {
  std::string uid;
  std::vector<ImageHeader> images;
};

/// Groups by SeriesInstanceUID (images without one form a series of their own, uid ""), sorted by SeriesNumber,
/// then UID: the order whose 1-based position LoadOptions::series may name.
std::vector<SeriesGroup> group_series(std::vector<ImageHeader> images);

/// A series made into a volume's geometry: its slices in order (one entry, frames > 1, for a multi-frame file).
struct SlicePlan {
  std::vector<ImageHeader> slices;  ///< ordered along the slice normal (ascending)
  std::array<int, 3> dims{};
  std::array<double, 3> spacing{};
  PatientOrientation orientation;
  bool has_orientation = false;
  int left_out = 0;                 ///< localizers and images of another orientation or size
  std::vector<std::string> warnings;
};

/// Orders and checks one series (`what` names the source in messages). Throws VolumeError for a series with
/// fewer than 2 usable slices, a missing slice, varying spacing, a gantry tilt, a non-orthogonal orientation,
/// colour or unsupported pixel formats, duplicated positions.
SlicePlan plan_series(const SeriesGroup& series, const std::string& what);

/// The series' summary for list_dicom_series (never throws: problems show up as usable = 0).
DicomSeriesInfo describe_series(const SeriesGroup& series, const std::string& what);

/// Picks the series LoadOptions::series names (a UID or a 1-based position), or the only one. Throws VolumeError
/// listing the choices when there are several and none is named, or when the name matches none.
const SeriesGroup& choose_series(const std::vector<SeriesGroup>& groups, const std::optional<std::string>& series,
                                 const std::string& what);

/// Parses a DICOM multi-valued decimal string ("1.5\\-2\\3e1", blanks and NULs padded): at most `n` values into
/// `out`; returns how many were read (stops at the first value that is not a finite number).
int parse_decimals(const std::string& text, double* out, int n);

/// Decodes one frame of stored pixel values (`bytes` of rows × columns samples, bits_allocated 8 or 16) into
/// floats with the image's rescale applied, keeping only bits_stored bits (sign-extended when signed).
/// Throws VolumeError on a short buffer.
void decode_frame(const ImageHeader& h, const unsigned char* bytes, std::size_t size, float* out);

/// Walks the element structure of a DICOM file's first `size` bytes (of `total` in the whole file) and throws
/// VolumeError naming `what` when an element claims more bytes than the file holds: a file cut short, or a
/// hostile length. GDCM allocates whatever an element claims before it reads (a 2 KB file can make it take
/// 1.7 GB), and pads a cut pixel data element with zeros; this check runs before GDCM sees the bytes. It reads
/// only tags and lengths (the group 0002 transfer syntax included): no value leaves it. A file without the PS3.10
/// preamble and meta group, or with a deflated data set, is refused: GDCM would read those in ways not walked.
/// What the walk found: where the file's pixel data element starts (npos when not reached) and the data set's
/// encoding, so that a header can be handed to GDCM without its pixel data.
struct ElementWalk {
  std::size_t pixel_data = static_cast<std::size_t>(-1);
  bool explicit_vr = true, big_endian = false;
};
ElementWalk check_element_lengths(const unsigned char* data, std::size_t size, std::uint64_t total,
                                  const std::string& what);

/// What check_element_lengths throws when only the pixel data (7FE0,0010) is cut short: the header before it
/// is whole, and safe to read (up to `walk.pixel_data`).
class TruncatedPixelData : public VolumeError {
 public:
  TruncatedPixelData(const std::string& message, ElementWalk w) : VolumeError(message), walk(w) {}
  ElementWalk walk;
};

/// The bytes before the pixel data element, then a pixel data element of length 0 in the same encoding: all of
/// a header GDCM needs, none of the lengths it would allocate (it sizes the element it stops at, too).
std::string header_without_pixels(const std::string& bytes, const ElementWalk& walk);

}  // namespace iso::dicom_detail
