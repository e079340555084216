#pragma once
/// \file volume.h
/// Scalar volumes on a regular grid (CONVENTIONS §1) and the loaders that read them from disk.

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace iso {

/// Sample types a file may store; every volume is kept as float32 in memory.
enum class SampleType { u8, i8, u16, i16, u32, i32, f32, f64 };
enum class Endian { little, big };

/// Bytes per sample of `t`.
std::size_t sample_size(SampleType t);
/// "uint8", "int16", ... as in the file names of ../shared/data.
std::string to_string(SampleType t);
/// Parses "uint8", "u8", "int16", "float32", "float", "double", ...; throws VolumeError on an unknown name.
SampleType parse_sample_type(const std::string& name);

/// Every loading problem: the message names the file and what is wrong with it.
class VolumeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Where a patient scan's index axes point, in DICOM's patient coordinates (LPS: +x towards the patient's left,
/// +y posterior, +z superior; millimetres). The volume itself stays in index space (world = index × spacing);
/// this only says how that space sits in the patient, for anatomical views and labels.
struct PatientOrientation {
  /// axes[n]: the unit LPS direction in which index n (i, j, k) grows. Orthonormal, right- or left-handed.
  std::array<std::array<double, 3>, 3> axes{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  std::array<double, 3> origin{0, 0, 0};  ///< LPS position of sample (0,0,0), mm
};

/// nx × ny × nz float32 samples, x fastest (v[i + nx*(j + ny*k)]), with world spacing.
struct Volume {
  std::array<int, 3> dims{0, 0, 0};
  std::array<double, 3> spacing{1.0, 1.0, 1.0};
  std::vector<float> samples;
  std::string source;  ///< where it came from (path or generator description), for reports
  /// Set for scans that say how they lie in the patient (DICOM; NIfTI with a qform or sform code).
  std::optional<PatientOrientation> orientation;
  std::string unit;         ///< of the sample values: "HU" for rescaled CT, else what the file says, or ""
  std::string modality;     ///< DICOM Modality ("CT", "MR", ...), "" for other formats
  /// DICOM SeriesDescription. Never patient-identifying attributes: those are not read out of the loader.
  std::string description;
  /// What the loader left out or doubted without failing (e.g. "2 localizer images left out"), for the caller to
  /// log or print. Like every message here, free of patient attributes.
  std::vector<std::string> warnings;

  std::size_t voxel_count() const {
    return static_cast<std::size_t>(dims[0]) * static_cast<std::size_t>(dims[1]) * static_cast<std::size_t>(dims[2]);
  }
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(dims[0]) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims[1]) * static_cast<std::size_t>(k));
  }
  float at(int i, int j, int k) const { return samples[index(i, j, k)]; }
  float& at(int i, int j, int k) { return samples[index(i, j, k)]; }
  /// {min, max} of the samples; {0,0} for an empty volume.
  std::array<float, 2> value_range() const;
};

/// Options that override or supply what a file name or header does not say.
struct LoadOptions {
  std::optional<std::array<int, 3>> dims;      ///< --dims X,Y,Z (raw files)
  std::optional<SampleType> dtype;             ///< --dtype (raw files)
  std::optional<std::array<double, 3>> spacing;///< --spacing: overrides the file's spacing
  std::optional<Endian> endian;                ///< --endian (raw files; default little)
  /// --series (DICOM folders with several series): a SeriesInstanceUID, or N for the N-th series (1-based) in
  /// the order list_dicom_series gives.
  std::optional<std::string> series;
  /// The most bytes a load may inflate (gzip data) or allocate for samples: a small hostile file must not claim
  /// gigabytes. The server sets its memory budget; unset, kMaxLoadBytes.
  std::optional<std::uint64_t> max_bytes;
  /// DICOM: parse in a child process (dicom.h, load_dicom_isolated), so that a crash in GDCM on a hostile file
  /// cannot take the caller down. The server sets it; the command line does not (it is its own process).
  bool isolate = false;
  /// NRRD: follow a "data file" field to another file. Off for volumes a client sent (an upload naming
  /// /etc/passwd, or the server's token file, would make the server read it).
  bool allow_data_file = true;
};

/// The default of LoadOptions::max_bytes: the largest volume (2^31 voxels of float64) and a header.
constexpr std::uint64_t kMaxLoadBytes = (std::uint64_t{16} << 30) + (std::uint64_t{1} << 20);

/// Called with a fraction in [0,1] during long loads (decompression); may be empty.
using ProgressFn = std::function<void(double)>;

/// Loads a volume, choosing the reader by extension:
///   .raw / .raw.gz  — dims and type from `name_XxYxZ_dtype[le|be].raw[.gz]` or from `opts`;
///   .nrrd / .nhdr   — NRRD (raw and gzip encodings);
///   .nii / .nii.gz  — NIfTI-1 (either endianness, pixdim spacing, scl_slope/scl_inter, qform/sform orientation);
///   a folder, a .zip or a .dcm/DICM file — a DICOM series (dicom.h; needs the build's GDCM support);
///   synth:NAME[:N]  — a synthetic field (see synthetic.h), e.g. "synth:sphere:64".
/// Throws VolumeError with the path and the problem; never returns a partial volume.
Volume load_volume(const std::string& path, const LoadOptions& opts = {}, const ProgressFn& progress = {});

/// Reads a whole file, transparently gunzipping when it starts with the gzip magic. Throws VolumeError
/// (naming the file) on a missing file or a truncated/corrupt gzip stream.
std::vector<std::uint8_t> read_file_bytes(const std::string& path, const ProgressFn& progress = {},
                                          std::uint64_t max_inflated = kMaxLoadBytes);

/// Inflates a gzip (or zlib) stream held in memory, concatenated gzip members included. `what` names the source
/// in errors; a truncated or corrupt stream, or one inflating past `max_out` bytes, throws VolumeError. Progress
/// reports compressed bytes consumed.
std::vector<std::uint8_t> gunzip_bytes(const std::uint8_t* data, std::size_t size, const std::string& what,
                                       const ProgressFn& progress = {}, std::uint64_t max_out = kMaxLoadBytes);

/// The format readers behind load_volume, for callers that know the format. Each applies `opts` (a given spacing
/// overrides the file's) and checks the result the same way load_volume does.
Volume load_raw(const std::string& path, const LoadOptions& opts = {}, const ProgressFn& progress = {});
Volume load_nrrd(const std::string& path, const LoadOptions& opts = {}, const ProgressFn& progress = {});
Volume load_nifti(const std::string& path, const LoadOptions& opts = {}, const ProgressFn& progress = {});

/// Throws VolumeError naming `what` unless every axis has at least 2 samples (a volume needs a cell) and the
/// voxel count is at most 2^31.
void check_dims(const std::array<int, 3>& dims, const std::string& what);
/// Throws VolumeError naming `what` unless every spacing is finite and > 0.
void check_spacing(const std::array<double, 3>& spacing, const std::string& what);

/// Converts `count` samples of type `t` (in `endian` byte order) to float32. Throws VolumeError on a short buffer.
std::vector<float> decode_samples(const std::uint8_t* data, std::size_t bytes, std::size_t count, SampleType t,
                                  Endian endian, const std::string& what);

}  // namespace iso
