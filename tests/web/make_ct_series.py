#!/usr/bin/python3
"""Writes a small axial CT DICOM series (pydicom) for the browser tests into OUTDIR, one file per slice.

    /usr/bin/python3 tests/web/make_ct_series.py OUTDIR

A "head" of soft tissue (+40 HU, radius 10 mm) in air (-1000 HU) holding a "bone" ball (+1000 HU, radius 4 mm)
towards the patient's left, with 1.5 mm tanh edges: the -500 HU isosurface is the outer ball, the +300 HU one the
bone. ImageOrientationPatient 1\\0\\0\\0\\1\\0 and slice positions rising in z: index i grows to the patient's
left, j posterior, k superior. Stored as signed 16 bit with RescaleIntercept -1024, slope 1. Prints the geometry
as JSON. Needs python3-pydicom and numpy.
"""
import json
import os
import sys

import numpy as np
import pydicom
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import ExplicitVRLittleEndian, generate_uid

N = 32                    # columns, rows, slices
SPACING = 1.0             # mm, all three
HEAD = ((15.5, 15.5, 15.5), 10.0, 40.0)  # centre (i, j, k), radius (mm), HU
BONE = ((21.5, 15.5, 15.5), 4.0, 1000.0)  # 6 mm towards the patient's left (+i)
AIR = -1000.0
EDGE = 1.5
ORIGIN = (-16.0, -20.0, 30.0)  # LPS of sample (0, 0, 0)
CT_IMAGE = "1.2.840.10008.5.1.4.1.1.2"


def uid(*parts):
    return generate_uid(entropy_srcs=["isowave-tests-web", *map(str, parts)])


def field():
    k, j, i = np.meshgrid(np.arange(N), np.arange(N), np.arange(N), indexing="ij")

    def inside(ball):
        (ci, cj, ck), r, _ = ball
        d = np.sqrt((i - ci) ** 2 + (j - cj) ** 2 + (k - ck) ** 2) * SPACING
        return 0.5 * (1 + np.tanh((r - d) / EDGE))

    hu = AIR + (HEAD[2] - AIR) * inside(HEAD)
    hu = hu + (BONE[2] - hu) * inside(BONE)
    return np.round(hu).astype(np.int16)  # v[k, j, i]


def main(out):
    os.makedirs(out, exist_ok=True)
    hu = field()
    series = uid("series")
    study = uid("study")
    for k in range(N):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = CT_IMAGE
        meta.MediaStorageSOPInstanceUID = uid("slice", k)
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = Dataset()
        ds.file_meta = meta
        ds.is_little_endian = True
        ds.is_implicit_VR = False
        ds.SOPClassUID = CT_IMAGE
        ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
        ds.Modality = "CT"
        ds.PatientName = "Webtest^Page"
        ds.PatientID = "WEB-0001"
        ds.StudyInstanceUID = study
        ds.SeriesInstanceUID = series
        ds.SeriesNumber = 1
        ds.InstanceNumber = k + 1
        ds.SeriesDescription = "web test head phantom"
        ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
        ds.ImagePositionPatient = [ORIGIN[0], ORIGIN[1], ORIGIN[2] + k * SPACING]
        ds.PixelSpacing = [SPACING, SPACING]
        ds.SliceThickness = SPACING
        ds.Rows = N
        ds.Columns = N
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated = 16
        ds.BitsStored = 16
        ds.HighBit = 15
        ds.PixelRepresentation = 1
        ds.RescaleIntercept = -1024
        ds.RescaleSlope = 1
        ds.PixelData = (hu[k].astype(np.int32) + 1024).astype(np.int16).tobytes()
        ds.save_as(os.path.join(out, f"IM{k:04d}.dcm"), write_like_original=False)
    print(json.dumps({"dims": [N, N, N], "spacing": [SPACING] * 3, "head": HEAD, "bone": BONE, "origin": ORIGIN}))


if __name__ == "__main__":
    main(sys.argv[1])
