#pragma once
/// \file dicom.h
/// DICOM series as volumes, read through GDCM (an optional dependency: without it every call below throws
/// VolumeError saying so). A DICOM source is a folder of files (searched recursively), a .zip of one, or one
/// multi-frame file. Files are grouped into series by SeriesInstanceUID; a series' slices are ordered by
/// ImagePositionPatient projected on the slice normal, their spacing checked to be uniform, localizers and
/// images of another orientation or size left out (counted), gantry tilt and non-orthogonal orientations
/// refused. Stored values are rescaled (RescaleSlope/Intercept: CT in HU).
///
/// Privacy: patient-identifying attributes (name, ID, birth date, accession number, institution, ...) are never
/// read into anything these functions return or throw; messages name files and the problem only.

#include <string>
#include <vector>

#include "iso/volume.h"

namespace iso {

/// Whether this build reads DICOM (GDCM was found at configure time).
bool dicom_supported();

/// The transfer syntaxes the DICOM reader decodes, as "name (UID)" lines; empty without DICOM support.
std::vector<std::string> dicom_transfer_syntaxes();

/// True when `path` is to be read as DICOM: a folder, a file ending in .zip or .dcm, or a file whose bytes
/// 128..131 are "DICM". Looks at the path and at most 132 bytes; never throws.
bool is_dicom_source(const std::string& path);

/// One series of a DICOM source, as `isowave info` and `--data-dir` present it.
struct DicomSeriesInfo {
  std::string uid;              ///< SeriesInstanceUID (not shown to service clients)
  int number = -1;              ///< SeriesNumber, -1 when absent
  std::string modality;         ///< "CT", "MR", ...
  std::string description;      ///< SeriesDescription (may be empty)
  int images = 0;               ///< files (or frames of a multi-frame file) that belong to it
  int usable = 0;               ///< of those, slices a volume would be built from
  int left_out = 0;             ///< localizers and images of another orientation or size
  std::array<int, 2> size{0, 0};  ///< columns × rows of its slices
  std::string problem;          ///< why it cannot be loaded (as load_dicom would throw it), "" when it can
};

/// The series in `path`, sorted by SeriesNumber then UID (this order is the N of LoadOptions::series).
/// Files that are not DICOM are skipped; a source without any DICOM image throws VolumeError.
std::vector<DicomSeriesInfo> list_dicom_series(const std::string& path);

/// Loads one series as a volume (LoadOptions::series chooses; required when there are several). Throws
/// VolumeError naming the file and the problem: a missing slice (with the gap), varying spacing, a gantry tilt,
/// a non-orthogonal orientation, an undecodable transfer syntax, colour images, a truncated file.
Volume load_dicom(const std::string& path, const LoadOptions& opts = {}, const ProgressFn& progress = {});

/// The same two, run in a forked child process: GDCM (as Debian builds it) asserts on some damaged files, and an
/// abort there must end the child, not the caller. A child that dies, or runs past `timeout_s`, is a VolumeError;
/// no progress is reported. The server reads every DICOM source this way (LoadOptions::isolate).
Volume load_dicom_isolated(const std::string& path, const LoadOptions& opts, double timeout_s = 120);
std::vector<DicomSeriesInfo> list_dicom_series_isolated(const std::string& path, double timeout_s = 120);

}  // namespace iso
