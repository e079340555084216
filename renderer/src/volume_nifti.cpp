/// \file volume_nifti.cpp
/// NIfTI-1 single-file volumes (.nii, .nii.gz): the 348-byte header, then the voxels at vox_offset. The header's
/// byte order is found from sizeof_hdr (348 read either way) and the voxels use the same order.
/// Orientation (qform/sform) is not applied to the samples: voxel i runs fastest in the file, exactly as in our
/// index space. It is carried as Volume::orientation (converted from NIfTI's RAS to DICOM's LPS), for anatomical
/// views and labels.

#include <bit>
#include <cmath>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

#include "iso/volume.h"

namespace iso {

namespace {

/// Byte offsets of the NIfTI-1 header fields that matter here.
constexpr std::size_t kHeaderSize = 348;
constexpr std::size_t kDimOffset = 40;        // short dim[8]
constexpr std::size_t kDatatypeOffset = 70;   // short datatype
constexpr std::size_t kPixdimOffset = 76;     // float pixdim[8]
constexpr std::size_t kVoxOffsetOffset = 108; // float vox_offset
constexpr std::size_t kSclSlopeOffset = 112;  // float scl_slope
constexpr std::size_t kSclInterOffset = 116;  // float scl_inter
constexpr std::size_t kQformCodeOffset = 252; // short qform_code
constexpr std::size_t kSformCodeOffset = 254; // short sform_code
constexpr std::size_t kQuaternOffset = 256;   // float quatern_b, quatern_c, quatern_d, qoffset_x, qoffset_y, qoffset_z
constexpr std::size_t kSrowOffset = 280;      // float srow_x[4], srow_y[4], srow_z[4]
constexpr std::size_t kMagicOffset = 344;     // char magic[4]

/// Reads header fields in the file's byte order.
class HeaderReader {
 public:
  HeaderReader(const std::uint8_t* data, bool swap) : data_(data), swap_(swap) {}
  std::int16_t i16(std::size_t at) const {
    std::uint16_t b;
    std::memcpy(&b, data_ + at, 2);
    return static_cast<std::int16_t>(swap_ ? __builtin_bswap16(b) : b);
  }
  std::int32_t i32(std::size_t at) const { return static_cast<std::int32_t>(u32(at)); }
  float f32(std::size_t at) const { return std::bit_cast<float>(u32(at)); }

 private:
  std::uint32_t u32(std::size_t at) const {
    std::uint32_t b;
    std::memcpy(&b, data_ + at, 4);
    return swap_ ? __builtin_bswap32(b) : b;
  }
  const std::uint8_t* data_;
  bool swap_;
};

/// NIfTI datatype code → sample type; false for codes we do not read.
bool nifti_type(int code, SampleType& type) {
  switch (code) {
    case 2: type = SampleType::u8; return true;
    case 4: type = SampleType::i16; return true;
    case 8: type = SampleType::i32; return true;
    case 16: type = SampleType::f32; return true;
    case 64: type = SampleType::f64; return true;
    case 256: type = SampleType::i8; return true;
    case 512: type = SampleType::u16; return true;
    case 768: type = SampleType::u32; return true;
    default: return false;
  }
}

/// Names of the codes we reject, so the error says what the file holds.
const char* nifti_type_name(int code) {
  switch (code) {
    case 0: return "unknown";
    case 1: return "binary";
    case 32: return "complex64";
    case 128: return "rgb24";
    case 1024: return "int64";
    case 1280: return "uint64";
    case 1536: return "float128";
    case 1792: return "complex128";
    case 2048: return "complex256";
    case 2304: return "rgba32";
    default: return "not a NIfTI-1 code";
  }
}

/// RAS (NIfTI) to LPS (DICOM): the first two coordinates change sign.
std::array<double, 3> ras_to_lps(double x, double y, double z) { return {-x, -y, z}; }

/// The orientation the sform says (its 3×3 part's columns, normalised), when it names one and is orthogonal.
std::optional<PatientOrientation> sform_orientation(const HeaderReader& hdr) {
  if (hdr.i16(kSformCodeOffset) <= 0) return std::nullopt;
  double m[3][4];
  for (std::size_t r = 0; r < 3; ++r)
    for (std::size_t c = 0; c < 4; ++c) m[r][c] = hdr.f32(kSrowOffset + 16 * r + 4 * c);
  PatientOrientation o;
  for (std::size_t n = 0; n < 3; ++n) {
    const double len = std::sqrt(m[0][n] * m[0][n] + m[1][n] * m[1][n] + m[2][n] * m[2][n]);
    if (!std::isfinite(len) || len <= 0) return std::nullopt;
    o.axes[n] = ras_to_lps(m[0][n] / len, m[1][n] / len, m[2][n] / len);
  }
  for (std::size_t a = 0; a < 3; ++a)
    for (std::size_t b = a + 1; b < 3; ++b) {
      const double d = o.axes[a][0] * o.axes[b][0] + o.axes[a][1] * o.axes[b][1] + o.axes[a][2] * o.axes[b][2];
      if (std::abs(d) > 1e-3) return std::nullopt;  // sheared: not a rotation, try the qform
    }
  o.origin = ras_to_lps(m[0][3], m[1][3], m[2][3]);
  for (double x : o.origin)
    if (!std::isfinite(x)) return std::nullopt;
  return o;
}

/// The orientation of the qform's quaternion (always a rotation, with qfac = pixdim[0] flipping k).
std::optional<PatientOrientation> qform_orientation(const HeaderReader& hdr) {
  if (hdr.i16(kQformCodeOffset) <= 0) return std::nullopt;
  double b = hdr.f32(kQuaternOffset), c = hdr.f32(kQuaternOffset + 4), d = hdr.f32(kQuaternOffset + 8);
  if (!std::isfinite(b) || !std::isfinite(c) || !std::isfinite(d)) return std::nullopt;
  double a = 1.0 - (b * b + c * c + d * d);
  if (a < 1e-7) {  // as nifti1_io.c: a quaternion of length > 1 is normalised, a = 0
    const double s = 1.0 / std::sqrt(b * b + c * c + d * d);
    b *= s, c *= s, d *= s;
    a = 0;
  } else {
    a = std::sqrt(a);
  }
  const double qfac = hdr.f32(kPixdimOffset) < 0 ? -1.0 : 1.0;
  const double r[3][3] = {{a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)},
                          {2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)},
                          {2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b}};
  PatientOrientation o;
  for (std::size_t n = 0; n < 3; ++n) {
    const double f = n == 2 ? qfac : 1.0;
    o.axes[n] = ras_to_lps(r[0][n] * f, r[1][n] * f, r[2][n] * f);
  }
  o.origin = ras_to_lps(hdr.f32(kQuaternOffset + 12), hdr.f32(kQuaternOffset + 16), hdr.f32(kQuaternOffset + 20));
  for (double x : o.origin)
    if (!std::isfinite(x)) return std::nullopt;
  return o;
}

}  // namespace

Volume load_nifti(const std::string& path, const LoadOptions& opts, const ProgressFn& progress) {
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, progress, opts.max_bytes.value_or(kMaxLoadBytes));
  if (bytes.size() < kHeaderSize)
    throw VolumeError(path + ": not a NIfTI-1 file (" + std::to_string(bytes.size()) +
                      " bytes, shorter than the 348-byte header)");

  // Byte order from sizeof_hdr
  std::uint32_t sizeof_hdr = 0;
  std::memcpy(&sizeof_hdr, bytes.data(), 4);
  const std::uint32_t swapped = __builtin_bswap32(sizeof_hdr);
  const bool native_ok = sizeof_hdr == 348;
  const bool swapped_ok = swapped == 348;
  if (!native_ok && !swapped_ok) {
    const bool nifti2 = sizeof_hdr == 540 || swapped == 540;
    throw VolumeError(path + (nifti2 ? ": NIfTI-2 files are not supported (convert to NIfTI-1)"
                                     : ": not a NIfTI-1 file (sizeof_hdr is not 348 in either byte order)"));
  }
  const bool swap = !native_ok;
  const Endian endian = (std::endian::native == std::endian::little) != swap ? Endian::little : Endian::big;
  const HeaderReader hdr(bytes.data(), swap);

  // Magic: "n+1\0" is a single file; "ni1\0" keeps the voxels in a separate .img
  const char* magic = reinterpret_cast<const char*>(bytes.data() + kMagicOffset);
  if (std::memcmp(magic, "ni1\0", 4) == 0)
    throw VolumeError(path + ": a two-file NIfTI header (magic ni1, voxels in a .img file) is not supported; "
                      "use a single-file .nii");
  if (std::memcmp(magic, "n+1\0", 4) != 0)
    throw VolumeError(path + ": not a NIfTI-1 file (bad magic, expected \"n+1\")");

  // Dimensions: 3, or more with every extra axis of size 1 (a one-frame time series)
  const int ndim = hdr.i16(kDimOffset);
  if (ndim < 3 || ndim > 7)
    throw VolumeError(path + ": NIfTI dim[0] = " + std::to_string(ndim) + " is not supported (a volume needs 3)");
  for (int a = 4; a <= ndim; ++a) {
    const int extent = hdr.i16(kDimOffset + 2 * static_cast<std::size_t>(a));
    if (extent != 1)
      throw VolumeError(path + ": NIfTI dim[" + std::to_string(a) + "] = " + std::to_string(extent) +
                        ": only single 3-D volumes are supported (4-D series need dim[4] = 1)");
  }
  Volume v;
  v.source = path;
  for (std::size_t a = 0; a < 3; ++a) v.dims[a] = hdr.i16(kDimOffset + 2 * (a + 1));
  check_dims(v.dims, path);

  // Sample type
  const int code = hdr.i16(kDatatypeOffset);
  SampleType type = SampleType::u8;
  if (!nifti_type(code, type))
    throw VolumeError(path + ": unsupported NIfTI datatype " + std::to_string(code) + " (" + nifti_type_name(code) +
                      "); supported: 2 uint8, 4 int16, 8 int32, 16 float32, 64 float64, 256 int8, 512 uint16, "
                      "768 uint32");

  // Spacing from pixdim[1..3]: the sign belongs to qfac/orientation, zero or junk means unknown.
  for (int a = 0; a < 3; ++a) {
    const double p = std::abs(static_cast<double>(hdr.f32(kPixdimOffset + 4 * static_cast<std::size_t>(a + 1))));
    v.spacing[static_cast<std::size_t>(a)] = std::isfinite(p) && p > 0.0 ? p : 1.0;
  }

  // Voxels
  const double vox_offset = static_cast<double>(hdr.f32(kVoxOffsetOffset));
  if (!std::isfinite(vox_offset) || vox_offset < static_cast<double>(kHeaderSize) || vox_offset > 1e15)
    throw VolumeError(path + ": NIfTI vox_offset " + std::to_string(vox_offset) + " is invalid (must be ≥ 348)");
  const auto offset = static_cast<std::size_t>(vox_offset);
  const std::size_t needed = v.voxel_count() * sample_size(type);
  if (offset > bytes.size() || bytes.size() - offset < needed)
    throw VolumeError(path + ": truncated NIfTI data: " + std::to_string(v.dims[0]) + "×" + std::to_string(v.dims[1]) +
                      "×" + std::to_string(v.dims[2]) + " " + to_string(type) + " voxels need " +
                      std::to_string(needed) + " bytes from offset " + std::to_string(offset) + " but the file holds " +
                      std::to_string(bytes.size()) + " bytes");
  v.samples = decode_samples(bytes.data() + offset, bytes.size() - offset, v.voxel_count(), type, endian, path);

  // Intensity scaling: value = slope·x + inter, applied only for a usable (non-zero, finite) slope
  const float slope = hdr.f32(kSclSlopeOffset);
  float inter = hdr.f32(kSclInterOffset);
  if (!std::isfinite(inter)) inter = 0.0f;
  if (std::isfinite(slope) && slope != 0.0f && (slope != 1.0f || inter != 0.0f)) {
    // In double: a large int32 x times a fractional slope would lose more in float arithmetic.
    const double a = slope, b = inter;
    for (float& s : v.samples) s = static_cast<float>(a * static_cast<double>(s) + b);
  }

  // Orientation: the sform when it is a rotation, else the qform, else none (an unoriented volume).
  v.orientation = sform_orientation(hdr);
  if (!v.orientation) v.orientation = qform_orientation(hdr);

  if (opts.spacing) v.spacing = *opts.spacing;
  check_spacing(v.spacing, path);
  return v;
}

}  // namespace iso
