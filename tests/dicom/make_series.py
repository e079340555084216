#!/usr/bin/python3
"""Writes the DICOM test series of tests/dicom into OUTDIR, from an analytic sphere whose surface is known.

    /usr/bin/python3 tests/dicom/make_series.py OUTDIR

Needs python3-pydicom (2.3) and numpy; the JPEG lossless, JPEG 2000 and RLE copies and the check that they are
lossless use GDCM's gdcmconv. Deterministic: the same OUTDIR contents on every run (UIDs from fixed seeds).

The field: HU(p) = 1000·tanh((R − |p − C|)/W), quantised to multiples of 8 HU so that every stored form below
(int16, uint8, 12-bit, signed with slope 0.5) holds exactly the same rescaled values; the 0 HU isosurface is the
sphere |p − C| = R. Points p are in the volume's own frame, world = index × spacing (CONVENTIONS §1): index i is
the DICOM column, j the row, k the slice in ascending order along the normal row × column. The spacing is
anisotropic with row spacing ≠ column spacing, so a swap of PixelSpacing's two values shows.

OUTDIR/manifest.json says what each case is and what a reader should make of it (the test reads it);
OUTDIR/sphere_40x36x30_float32.raw is the same sphere as raw float32 samples (and sphere2_... the second series
of two_series/), to be loaded with --spacing (raw files carry none). Every DICOM file carries the privacy
canaries in CANARIES, which must never appear in anything isowave prints or serves.
"""
import concurrent.futures
import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import zipfile

import numpy as np
import pydicom
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.sequence import Sequence
from pydicom.uid import ExplicitVRLittleEndian, ImplicitVRLittleEndian, generate_uid

# Patient-identifying attributes written into every file; none may reach isowave's output.
CANARIES = {
    "PatientName": "Canary^Alice",
    "PatientID": "CANARY-ID-4711",
    "PatientBirthDate": "19610704",
    "AccessionNumber": "ACC-CANARY-9",
    "InstitutionName": "Canary General Hospital",
    "ReferringPhysicianName": "Canary^Bob",
}

NX, NY, NZ = 40, 36, 30          # columns, rows, slices
SX, SY, SZ = 0.8, 1.0, 1.25      # column spacing (PixelSpacing[1]), row spacing (PixelSpacing[0]), slice spacing
CENTRE = (13.0, 19.0, 16.0)      # mm in the volume's frame: off centre on every axis, so a flip shows
RADIUS = 9.0                     # mm
WIDTH = 2.0                      # mm, the tanh profile's width
HU_STEP = 8                      # every stored form holds multiples of 8 HU exactly
# The second series of two_series/: fewer slices, another sphere.
NZ2 = 20
CENTRE2 = (17.0, 15.0, 12.0)
RADIUS2 = 7.0

CT_IMAGE = "1.2.840.10008.5.1.4.1.1.2"
ENHANCED_CT_IMAGE = "1.2.840.10008.5.1.4.1.1.2.1"
ORIGIN = (-120.5, -98.25, 40.0)  # ImagePositionPatient of the first slice (LPS mm)


def uid(*parts):
    """A deterministic UID for a name (same on every run)."""
    return generate_uid(entropy_srcs=["isowave-tests-dicom", *map(str, parts)])


def sphere_hu(nx, ny, nz, centre, radius):
    """float32 HU samples v[k, j, i] of the sphere at world (i·SX, j·SY, k·SZ), quantised to HU_STEP."""
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    r = np.sqrt((i * SX - centre[0]) ** 2 + (j * SY - centre[1]) ** 2 + (k * SZ - centre[2]) ** 2)
    hu = 1000.0 * np.tanh((radius - r) / WIDTH)
    return (np.round(hu / HU_STEP) * HU_STEP).astype(np.float32)


def ds_str(v):
    """A DS value within DICOM's 16 characters."""
    s = f"{v:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def ds_list(vs):
    return [ds_str(v) for v in vs]


def normalize(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


# Stored forms: (BitsAllocated, BitsStored, PixelRepresentation, slope, intercept). stored·slope + intercept = HU.
FORMS = {
    "int16": (16, 16, 1, 1.0, -1024.0),      # the usual CT form: stored = HU + 1024
    "int16_scaled": (16, 16, 1, 0.5, 24.0),  # signed, negative stored values, a fractional slope
    "uint8": (8, 8, 0, 8.0, -1000.0),
    "uint12": (16, 12, 0, 1.0, -2000.0),     # BitsStored 12: stored 1000..3000 (bit 11 set), junk in bits 13, 15
}


def stored_pixels(hu_slice, form):
    bits, stored, signed, slope, intercept = FORMS[form]
    s = np.round((hu_slice.astype(np.float64) - intercept) / slope)
    dtype = {(8, 0): np.uint8, (16, 0): np.uint16, (16, 1): np.int16}[(bits, signed)]
    info = np.iinfo(dtype)
    assert s.min() >= info.min and s.max() <= info.max, (form, s.min(), s.max())
    out = s.astype(dtype)
    # Every form holds the same values exactly.
    assert np.array_equal(out.astype(np.float64) * slope + intercept, hu_slice.astype(np.float64)), form
    if stored < bits:
        # Bits above HighBit are not part of the value (old scanners kept overlays there): set some, so that a
        # reader that does not mask them reads wrong values.
        out = out | np.where(np.indices(out.shape).sum(axis=0) % 3 == 0, 0xA000, 0).astype(out.dtype)
    return out


def entry(series, images, usable, left_out, **kv):
    """What `isowave info` should list for a series: its UID, number, description and counts."""
    return dict(uid=series.uid, number=series.number, description=series.description, images=images, usable=usable,
                left_out=left_out, **kv)


class Series:
    """What the slices of one series share."""

    def __init__(self, name, number, description, study="study", modality="CT"):
        self.uid = uid("series", name)
        self.study_uid = uid(study)
        self.frame_uid = uid("frame", study)
        self.number = number
        self.description = description
        self.modality = modality


def base_dataset(series, sop_class, sop_uid, syntax=ExplicitVRLittleEndian):
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = sop_class
    meta.MediaStorageSOPInstanceUID = sop_uid
    meta.TransferSyntaxUID = syntax
    meta.ImplementationClassUID = uid("implementation")
    ds = Dataset()
    ds.file_meta = meta
    ds.preamble = b"\0" * 128
    ds.is_little_endian = True
    ds.is_implicit_VR = syntax == ImplicitVRLittleEndian
    ds.SpecificCharacterSet = "ISO_IR 100"
    ds.SOPClassUID = sop_class
    ds.SOPInstanceUID = sop_uid
    ds.StudyInstanceUID = series.study_uid
    ds.SeriesInstanceUID = series.uid
    ds.FrameOfReferenceUID = series.frame_uid
    ds.StudyDate = "20240102"
    ds.StudyTime = "101500"
    ds.StudyID = "1"
    ds.Modality = series.modality
    ds.Manufacturer = "isowave tests"
    ds.SeriesNumber = series.number
    ds.SeriesDescription = series.description
    ds.BodyPartExamined = "PHANTOM"
    ds.PatientSex = "F"
    for k, v in CANARIES.items():
        setattr(ds, k, v)
    return ds


def write_slice(path, series, hu_slice, position, row_dir, col_dir, instance, *, form="int16",
                image_type=("ORIGINAL", "PRIMARY", "AXIAL"), syntax=ExplicitVRLittleEndian, tilt=None, rgb=False,
                sop_key=None):
    """One CT slice: hu_slice[row, column] (HU) at ImagePositionPatient `position`."""
    sop_uid = uid("sop", path if sop_key is None else sop_key)
    ds = base_dataset(series, CT_IMAGE, sop_uid, syntax)
    ds.ImageType = list(image_type)
    ds.InstanceNumber = instance
    ds.ImagePositionPatient = ds_list(position)
    ds.ImageOrientationPatient = [f"{v:.10f}" for v in (*row_dir, *col_dir)]
    normal = np.cross(row_dir, col_dir)
    ds.SliceLocation = ds_str(float(np.dot(position, normal)))
    ds.PixelSpacing = [ds_str(SY), ds_str(SX)]  # [row spacing, column spacing]
    ds.SliceThickness = ds_str(SZ)
    ds.KVP = "120"
    if tilt is not None:
        ds.GantryDetectorTilt = ds_str(tilt)
    rows, cols = hu_slice.shape
    ds.Rows, ds.Columns = rows, cols
    if rgb:
        ds.SamplesPerPixel = 3
        ds.PhotometricInterpretation = "RGB"
        ds.PlanarConfiguration = 0
        ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 8, 8, 7, 0
        grey = np.clip((hu_slice + 1000.0) / 2000.0 * 255.0, 0, 255).astype(np.uint8)
        ds.PixelData = np.stack([grey, grey // 2, 255 - grey], axis=-1).tobytes()
    else:
        bits, stored, signed, slope, intercept = FORMS[form]
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = bits, stored, stored - 1, signed
        ds.RescaleIntercept = ds_str(intercept)
        ds.RescaleSlope = ds_str(slope)
        ds.RescaleType = "HU"
        ds.WindowCenter, ds.WindowWidth = "40", "400"
        ds.PixelData = stored_pixels(hu_slice, form).tobytes()
    ds.save_as(path, write_like_original=False)
    return sop_uid


def rotation(axis, degrees):
    a = normalize(axis)
    t = math.radians(degrees)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * (k @ k)


AXIAL = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))


def slice_positions(nz, row_dir, col_dir, spacing=SZ, shear=0.0, origin=ORIGIN, gaps=()):
    """ImagePositionPatient of slices 0..nz-1 along row × col; `shear` mm per mm of z along the column direction
    (a gantry tilt); `gaps`: (k, extra mm) added to the positions from slice k on."""
    normal = np.cross(row_dir, col_dir)
    out = []
    for k in range(nz):
        z = k * spacing + sum(extra for start, extra in gaps if k >= start)
        out.append(np.asarray(origin) + z * normal + shear * z * col_dir)
    return out


def write_series(folder, series, vol, *, rng, orientation=AXIAL, positions=None, form="int16", names="shuffled",
                 syntax=ExplicitVRLittleEndian, skip=(), tilt=None, rgb=False, prefix="IM", sop_tag=None):
    """Writes vol[k, j, i] as one file per slice; returns {k: file name}. File names and InstanceNumbers are
    both shuffled (neither follows the slice order)."""
    os.makedirs(folder, exist_ok=True)
    nz = vol.shape[0]
    row_dir, col_dir = orientation
    if positions is None:
        positions = slice_positions(nz, row_dir, col_dir)
    name_numbers = list(range(1, nz + 1))
    instances = list(range(1, nz + 1))
    if names == "shuffled":
        rng.shuffle(name_numbers)
    rng.shuffle(instances)
    files = {}
    for k in range(nz):
        if k in skip:
            continue
        name = f"{prefix}{name_numbers[k]:04d}"
        write_slice(os.path.join(folder, name), series, vol[k], positions[k], row_dir, col_dir, instances[k],
                    form=form, syntax=syntax, tilt=tilt, rgb=rgb,
                    sop_key=None if sop_tag is None else (sop_tag, k))
        files[k] = name
    return files


def write_multiframe(path, series, vol, form="int16"):
    """An Enhanced CT Image (one file, one frame per slice) with its geometry in the functional groups."""
    bits, stored, signed, slope, intercept = FORMS[form]
    ds = base_dataset(series, ENHANCED_CT_IMAGE, uid("sop", "multiframe"))
    ds.ImageType = ["ORIGINAL", "PRIMARY", "AXIAL", "NONE"]
    ds.InstanceNumber = 1
    ds.ContentDate, ds.ContentTime = "20240102", "101500"
    ds.AcquisitionDateTime = "20240102101500"
    nz, rows, cols = vol.shape
    ds.NumberOfFrames = nz
    ds.Rows, ds.Columns = rows, cols
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = bits, stored, stored - 1, signed
    row_dir, col_dir = AXIAL
    shared = Dataset()
    measures = Dataset()
    measures.PixelSpacing = [ds_str(SY), ds_str(SX)]
    measures.SliceThickness = ds_str(SZ)
    measures.SpacingBetweenSlices = ds_str(SZ)
    shared.PixelMeasuresSequence = Sequence([measures])
    plane = Dataset()
    plane.ImageOrientationPatient = [f"{v:.10f}" for v in (*row_dir, *col_dir)]
    shared.PlaneOrientationSequence = Sequence([plane])
    transform = Dataset()
    transform.RescaleIntercept = ds_str(intercept)
    transform.RescaleSlope = ds_str(slope)
    transform.RescaleType = "HU"
    shared.PixelValueTransformationSequence = Sequence([transform])
    ds.SharedFunctionalGroupsSequence = Sequence([shared])
    frames = []
    for k, pos in enumerate(slice_positions(nz, row_dir, col_dir)):
        f = Dataset()
        p = Dataset()
        p.ImagePositionPatient = ds_list(pos)
        f.PlanePositionSequence = Sequence([p])
        c = Dataset()
        c.InStackPositionNumber = k + 1
        c.StackID = "1"
        f.FrameContentSequence = Sequence([c])
        frames.append(f)
    ds.PerFrameFunctionalGroupsSequence = Sequence(frames)
    ds.PixelData = b"".join(stored_pixels(vol[k], form).tobytes() for k in range(nz))
    ds.save_as(path, write_like_original=False)


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()}")
    return r.stdout


def transfer_syntax(path):
    return str(pydicom.dcmread(path, stop_before_pixels=True).file_meta.TransferSyntaxUID)


def encode_copy(src, dst, flag, want_syntax):
    """gdcmconv FLAG on every file of src into dst; checks the syntax, and that `gdcmconv --raw` gives back the
    very same pixel bytes (lossless). The files are converted in parallel (one gdcmconv is ~50 ms, mostly start)."""
    os.makedirs(dst, exist_ok=True)
    names = [n for n in sorted(os.listdir(src)) if is_dicom_file(os.path.join(src, n))]
    with tempfile.TemporaryDirectory() as back:
        def one(name):
            s, d, b = os.path.join(src, name), os.path.join(dst, name), os.path.join(back, name)
            run(["gdcmconv", flag, s, d])
            got = transfer_syntax(d)
            if got != want_syntax:
                raise RuntimeError(f"gdcmconv {flag} {name}: transfer syntax {got}, expected {want_syntax}")
            run(["gdcmconv", "--raw", d, b])
            if pydicom.dcmread(b).PixelData != pydicom.dcmread(s).PixelData:
                raise RuntimeError(f"gdcmconv {flag} is not lossless on {name}")
        with concurrent.futures.ThreadPoolExecutor(max_workers=4) as pool:
            list(pool.map(one, names))


def is_dicom_file(path):
    with open(path, "rb") as f:
        head = f.read(132)
    return len(head) == 132 and head[128:] == b"DICM"


def main(out):
    rng = random.Random(20)
    if os.path.exists(out) and os.listdir(out):
        shutil.rmtree(out)
    os.makedirs(out, exist_ok=True)
    vol = sphere_hu(NX, NY, NZ, CENTRE, RADIUS)
    vol2 = sphere_hu(NX, NY, NZ2, CENTRE2, RADIUS2)
    raw = f"sphere_{NX}x{NY}x{NZ}_float32.raw"
    raw2 = f"sphere2_{NX}x{NY}x{NZ2}_float32.raw"
    vol.astype("<f4").tofile(os.path.join(out, raw))
    vol2.astype("<f4").tofile(os.path.join(out, raw2))
    cases = {}

    def case(name, **kv):
        cases[name] = kv
        return os.path.join(out, name)

    sphere_series = {"dims": [NX, NY, NZ], "raw": raw}

    # good: shuffled file names, InstanceNumbers shuffled independently, a non-DICOM file beside the slices.
    good = Series("good", 3, "Sphere axial")
    d = case("good", kind="sphere", series=[entry(good, NZ, NZ, 0)], **sphere_series)
    files = write_series(d, good, vol, rng=rng)
    with open(os.path.join(d, "notes.txt"), "w") as f:
        f.write("not a DICOM file: a reader must skip it\n")
    cases["good"]["files_by_slice"] = [files[k] for k in range(NZ)]

    # two series in one folder: the sphere (SeriesNumber 5) and a second sphere with fewer slices (SeriesNumber
    # 2, so it is N=1 in list order), their files interleaved by name.
    a = Series("two-a", 5, "Sphere axial A")
    b = Series("two-b", 2, "Second sphere B")
    d = case("two_series", kind="two_series",
             series=[entry(b, NZ2, NZ2, 0, dims=[NX, NY, NZ2], raw=raw2),
                     entry(a, NZ, NZ, 0, dims=[NX, NY, NZ], raw=raw)])
    write_series(d, a, vol, rng=rng, prefix="A")
    write_series(d, b, vol2, rng=rng, prefix="B", syntax=ImplicitVRLittleEndian,
                 positions=slice_positions(NZ2, *AXIAL, origin=(-120.5, -98.25, -30.0)))
    for name in sorted(os.listdir(d)):  # interleave: IMxxxx names with A/B in the middle
        os.rename(os.path.join(d, name), os.path.join(d, f"IM{name[1:]}{name[0]}"))

    # a localizer in the series: same size and orientation, half-way between two slices; only its ImageType
    # (LOCALIZER) tells it apart.
    s = Series("localizer", 3, "Sphere with scout")
    d = case("localizer", kind="sphere", left_out=1, warning="localizer",
             series=[entry(s, NZ + 1, NZ, 1)], **sphere_series)
    write_series(d, s, vol, rng=rng)
    pos = slice_positions(NZ, *AXIAL)
    write_slice(os.path.join(d, "SCOUT"), s, vol[10], (pos[10] + pos[11]) / 2, *AXIAL, NZ + 1,
                image_type=("ORIGINAL", "PRIMARY", "LOCALIZER"))

    # an image of another size in the series (24 × 20), half-way between two slices.
    s = Series("other-size", 3, "Sphere with a small image")
    d = case("other_size", kind="sphere", left_out=1,
             series=[entry(s, NZ + 1, NZ, 1)], **sphere_series)
    write_series(d, s, vol, rng=rng)
    write_slice(os.path.join(d, "SMALL"), s, vol[7, :20, :24], (pos[7] + pos[8]) / 2, *AXIAL, NZ + 1)

    # an image of another orientation (coronal, same size) in the series.
    s = Series("other-orientation", 3, "Sphere with a coronal image")
    d = case("other_orientation", kind="sphere", left_out=1,
             series=[entry(s, NZ + 1, NZ, 1)], **sphere_series)
    write_series(d, s, vol, rng=rng)
    write_slice(os.path.join(d, "CORONAL"), s, vol[5], pos[5], np.array([1.0, 0, 0]), np.array([0, 0, -1.0]),
                NZ + 1)

    # a missing slice: k = 12 is not there (a gap of two spacings between slices 11 and 13).
    s = Series("missing", 3, "Sphere missing a slice")
    d = case("missing_slice", kind="error", problem="missing",
             series=[entry(s, NZ - 1, 0, 0)])
    files = write_series(d, s, vol, rng=rng, skip={12})
    cases["missing_slice"]["gap_between"] = [files[11], files[13]]

    # varying spacing: 1.25 mm up to slice 15, 1.5 mm after.
    s = Series("varying", 3, "Sphere with varying spacing")
    d = case("varying_spacing", kind="error", problem="spacing",
             series=[entry(s, NZ, 0, 0)])
    write_series(d, s, vol, rng=rng,
                 positions=slice_positions(NZ, *AXIAL, gaps=[(k, 0.25) for k in range(16, NZ)]))

    # the stored forms: all hold the same HU exactly. int16_scaled is also implicit VR little endian.
    for form, syntax in (("int16_scaled", ImplicitVRLittleEndian), ("uint8", ExplicitVRLittleEndian),
                         ("uint12", ExplicitVRLittleEndian)):
        s = Series(form, 3, f"Sphere {form}")
        d = case(form, kind="sphere", series=[entry(s, NZ, NZ, 0)],
                 **sphere_series)
        write_series(d, s, vol, rng=rng, form=form, syntax=syntax)

    # oblique but orthonormal: the same pixels and index space, only the patient orientation differs.
    rot = rotation((1.0, 2.0, 3.0), 25.0)
    oblique = (rot[:, 0], rot[:, 1])
    s = Series("oblique", 3, "Sphere oblique")
    d = case("oblique", kind="sphere", axes=[list(rot[:, 0]), list(rot[:, 1]), list(np.cross(*oblique))],
             series=[entry(s, NZ, NZ, 0)], **sphere_series)
    write_series(d, s, vol, rng=rng, orientation=oblique, positions=slice_positions(NZ, *oblique))

    # gantry tilt: positions sheared along the column direction (15°), with GantryDetectorTilt saying so; and the
    # same shear without the attribute (only the geometry tells).
    shear = math.tan(math.radians(15.0))
    for name, tilt in (("gantry_tilt", 15.0), ("gantry_shear", None)):
        s = Series(name, 3, "Sphere tilted")
        d = case(name, kind="error", problem="tilt",
                 series=[entry(s, NZ, 0, 0)])
        write_series(d, s, vol, rng=rng, positions=slice_positions(NZ, *AXIAL, shear=shear), tilt=tilt)

    # GantryDetectorTilt 15° on slices whose positions do follow the normal: refused too (the attribute alone).
    s = Series("tilt-tag", 3, "Sphere tilt attribute")
    d = case("gantry_tilt_tag", kind="error", problem="tilt", series=[entry(s, NZ, None, 0)])
    write_series(d, s, vol, rng=rng, tilt=15.0)

    # non-orthogonal orientation: the column direction 80° from the row direction (both unit vectors).
    col = np.array([math.cos(math.radians(80.0)), math.sin(math.radians(80.0)), 0.0])
    skew = (np.array([1.0, 0.0, 0.0]), col)
    s = Series("skew", 3, "Sphere skewed")
    d = case("non_orthogonal", kind="error", problem="orthogonal",
             series=[entry(s, NZ, 0, 0)])
    write_series(d, s, vol, rng=rng, orientation=skew, positions=slice_positions(NZ, *skew))

    # a truncated file: one slice cut in the middle of its pixel data.
    s = Series("truncated", 3, "Sphere with a truncated file")
    d = case("truncated", kind="error", problem="truncated",
             series=[entry(s, NZ, None, 0)])
    files = write_series(d, s, vol, rng=rng)
    victim = os.path.join(d, files[17])
    size = os.path.getsize(victim)
    with open(victim, "r+b") as f:
        f.truncate(size - NX * NY)  # half of the int16 pixel data
    cases["truncated"]["file"] = files[17]

    # an RGB series: colour images are refused.
    s = Series("rgb", 3, "Sphere in colour", modality="OT")
    d = case("rgb", kind="error", problem="colour",
             series=[entry(s, NZ, 0, 0)])
    write_series(d, s, vol, rng=rng, rgb=True)

    # the good series re-encoded by GDCM: JPEG lossless, JPEG 2000 (lossless), RLE. Same SOP and series UIDs.
    for name, flag, syntax in (("jpeg_lossless", "--jpeg", "1.2.840.10008.1.2.4.70"),
                               ("jpeg2000", "--j2k", "1.2.840.10008.1.2.4.90"),
                               ("rle", "--rle", "1.2.840.10008.1.2.5")):
        d = case(name, kind="sphere", transfer_syntax=syntax, series=cases["good"]["series"], **sphere_series)
        encode_copy(os.path.join(out, "good"), d, flag, syntax)

    # the good series as a .zip (in a subfolder of the archive, with the non-DICOM file).
    zpath = os.path.join(out, "good.zip")
    with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(os.listdir(os.path.join(out, "good"))):
            info = zipfile.ZipInfo(f"series/{name}", date_time=(2024, 1, 2, 10, 15, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with open(os.path.join(out, "good", name), "rb") as f:
                z.writestr(info, f.read())
    cases["good.zip"] = dict(cases["good"], kind="sphere")

    # a folder without any DICOM file.
    d = case("no_dicom", kind="error", problem="dicom", series=[])
    os.makedirs(d)
    with open(os.path.join(d, "readme.txt"), "w") as f:
        f.write("no images here\n")
    with open(os.path.join(d, "picture.png"), "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + bytes(64))

    # one multi-frame file (Enhanced CT): the sphere's 30 frames with per-frame positions.
    mf = Series("multiframe", 7, "Sphere multi-frame")
    mpath = os.path.join(out, "multiframe.dcm")
    write_multiframe(mpath, mf, vol)
    info = run(["gdcminfo", mpath])
    geometry_ok = "Origin" in info and "Spacing" in info
    cases["multiframe.dcm"] = dict(kind="sphere" if geometry_ok else "unknown", gdcminfo=info.splitlines(),
                                   series=[entry(mf, NZ, NZ, 0)],
                                   **sphere_series)

    manifest = {"dims": [NX, NY, NZ], "spacing": [SX, SY, SZ], "centre": list(CENTRE), "radius": RADIUS,
                "centre2": list(CENTRE2), "radius2": RADIUS2, "origin": list(ORIGIN), "raw": raw, "raw2": raw2,
                "canaries": CANARIES, "cases": cases}
    with open(os.path.join(out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1, default=float)
    return manifest


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: make_series.py OUTDIR")
    main(sys.argv[1])
