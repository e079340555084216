#!/usr/bin/env python3
"""Writes the seed corpora under tests/fuzz/corpus/<target>/ (small, hand-made, deterministic).

Run from anywhere: python3 tests/fuzz/make_corpus.py. The files are committed; rerunning rewrites them byte for
byte. Nothing here reads ../shared (the seeds are synthetic). The DICOM seeds come from tests/dicom/make_series.py
(python3-pydicom) and gdcmconv (libgdcm-tools); without them the other corpora are still written."""
import gzip
import io
import json
import os
import random
import struct
import subprocess
import sys
import tempfile
import zipfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "corpus")


def gz(data: bytes) -> bytes:
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0, compresslevel=9) as f:
        f.write(data)
    return buf.getvalue()


def put(target: str, name: str, data) -> None:
    # Seeds are bytes, not data sets: ".seed" keeps volume extensions off the committed files (the fuzz targets
    # write each input to a file of their own, named as the reader needs).
    name += ".seed"
    d = os.path.join(OUT, target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def proto() -> None:
    cam = {"eye": [200, -300, 150], "target": [90, 108, 90], "up": [0, 0, 1], "fovy": 35}
    render = {"type": "render", "id": 7, "dataset": "head", "camera": cam,
              "iso": [{"value": 80, "color": [0.9, 0.8, 0.7], "opacity": 1}, {"value": 30.5, "opacity": 0.3}],
              "width": 640, "height": 480, "quality": "interactive", "jpeg_quality": 75, "level": "auto",
              "degree": 3, "roots": "bernstein"}
    put("proto_message", "hello.json", '{"type":"hello","id":1}')
    put("proto_message", "datasets.json", '{"type":"datasets","id":2}')
    put("proto_message", "render.json", json.dumps(render, separators=(",", ":")))
    ortho = dict(render, camera=dict(cam, projection="orthographic", height=120.0), level=2, quality="still",
                 output="depth")
    ortho.pop("type")
    put("proto_message", "render_body_depth.json", json.dumps(ortho, separators=(",", ":")))
    put("proto_message", "pick.json", '{"type":"pick","id":8,"x":400,"y":300}')
    pick_body = dict(render, x=10, y=20)
    pick_body.pop("type")
    put("proto_message", "pick_body.json", json.dumps(pick_body, separators=(",", ":")))
    # Looking inside: both plane forms, a crop box, the inside side and a colouring (parse_look_inside.cpp).
    look = dict(render, clip=[{"normal": [0, 1, 1], "offset": 40.5}, {"axis": "-x", "position": 90, "cap": False}],
                crop={"min": [0, 0, 0], "max": [180, 216, 180], "cap": True}, inside="above", color_by="value",
                colormap="grey", color_range=[-1000, 3000])
    put("proto_message", "render_look_inside.json", json.dumps(look, separators=(",", ":")))
    put("proto_message", "stats_cancel.json", '{"type":"stats","id":9} {"type":"cancel","id":10}')
    put("proto_message", "bad_nan.json", '{"type":"render","id":3,"camera":{"eye":[1e999,0,0],"target":[0,0,0]}}')
    header = {"id": 7, "dataset": "head", "width": 320, "height": 240, "request_width": 640, "request_height": 480,
              "ratio": 0.5, "quality": "interactive", "degree": 3, "level_min": 0, "level_max": 1,
              "render_ms": 12.5, "encode_ms": 1.5, "queue_ms": 0.1, "hit_pixels": 1234, "bytes": 4,
              "jpeg_quality": 75}
    hj = json.dumps(header, separators=(",", ":")).encode()
    put("proto_message", "frame.bin", struct.pack("<I", len(hj)) + hj + b"\xff\xd8\xff\xd9")
    legend = {"by": "mean_curvature", "colormap": "coolwarm", "range": [-0.25, 0.25], "caps": True,
              "cap_colormap": "grey", "cap_range": [0, 255]}
    lj = json.dumps(dict(header, legend=legend), separators=(",", ":")).encode()
    put("proto_message", "frame_legend.bin", struct.pack("<I", len(lj)) + lj + b"\xff\xd8\xff\xd9")


def nrrd() -> None:
    vox = bytes(range(8))
    put("nrrd", "raw_u8.nrrd", b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
        b"spacings: 1 1.5 2\n\n" + vox)
    put("nrrd", "gzip_i16_be.nrrd", b"NRRD0005\n# a comment\ntype: short\ndimension: 3\nsizes: 2 2 2\n"
        b"endian: big\nencoding: gzip\nspace directions: (1,0,0) (0,0.5,0) (0,0,2)\nkey:=value\n\n" +
        gz(struct.pack(">8h", *range(-4, 4))))
    put("nrrd", "4d_f32.nrrd", b"NRRD0004\r\ntype: float\r\ndimension: 4\r\nsizes: 1 2 2 2\r\nencoding: raw\r\n"
        b"endian: little\r\nspacings: nan 1 1 1\r\nbyte skip: -1\r\n\r\n" + b"junk" + struct.pack("<8f", *range(8)))
    put("nrrd", "detached.nhdr", b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
        b"data file: d.raw\n")
    put("nrrd", "detached_gz.nhdr", b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n"
        b"data file: d.raw.gz\nline skip: 0\n")


def nifti_header(dims, datatype, bitpix, pixdim, vox_offset=352.0, slope=0.0, inter=0.0, endian="<") -> bytes:
    h = bytearray(348)
    struct.pack_into(endian + "i", h, 0, 348)
    dim = [len(dims)] + list(dims) + [1] * (7 - len(dims))
    struct.pack_into(endian + "8h", h, 40, *dim)
    struct.pack_into(endian + "h", h, 70, datatype)
    struct.pack_into(endian + "h", h, 72, bitpix)
    struct.pack_into(endian + "8f", h, 76, 1.0, *pixdim, *([0.0] * (7 - len(pixdim))))
    struct.pack_into(endian + "f", h, 108, vox_offset)
    struct.pack_into(endian + "f", h, 112, slope)
    struct.pack_into(endian + "f", h, 116, inter)
    h[344:348] = b"n+1\0"
    return bytes(h) + b"\0\0\0\0"


def nifti() -> None:
    put("nifti", "u8_le.nii", nifti_header([2, 2, 2], 2, 8, [1.0, 1.0, 1.0]) + bytes(range(8)))
    put("nifti", "i16_be_scaled.nii", nifti_header([2, 2, 2], 4, 16, [0.5, -1.0, 2.0], slope=2.0, inter=-1.0,
                                                   endian=">") + struct.pack(">8h", *range(8)))
    put("nifti", "f32_4d.nii", nifti_header([2, 3, 2, 1], 16, 32, [1.0, 1.0, 1.0]) + struct.pack("<12f", *range(12)))
    put("nifti", "u8_gz.nii", gz(nifti_header([2, 2, 2], 2, 8, [1.0, 1.0, 1.0]) + bytes(range(8))))


def raw_name() -> None:
    put("raw_name", "foot_u8", b"foot_2x2x2_uint8.raw\n" + bytes(range(8)))
    put("raw_name", "headsq_i16le_gz", b"vtk_headsq_quarter_2x2x2_int16le.raw.gz\n" + gz(struct.pack("<8h", *range(8))))
    put("raw_name", "u16be_extra", b"a_2x2x2_b_2x2x3_uint16be_v2.RAW\n" + struct.pack(">12H", *range(12)))
    put("raw_name", "f64", b"x_2x2x2_float64.raw\n" + struct.pack("<8d", *range(8)))
    put("raw_name", "no_dims", b"foot_256x256x256_uint8.raw.gz\n")
    put("raw_name", "bad_type", b"name_2x2x2_complex.raw\n\x01")


def gunzip() -> None:
    put("gunzip", "small.gz", gz(b"isowave " * 8))
    put("gunzip", "two_members.gz", gz(b"first") + gz(b"second") + b"\0\0\0\0")
    put("gunzip", "zlib.z", zlib.compress(bytes(range(64)), 9))
    put("gunzip", "empty.gz", gz(b""))
    put("gunzip", "truncated.gz", gz(bytes(300))[:-6])


def static_path() -> None:
    for name, target in [("root", "/"), ("index", "/index.html"), ("dotdot", "/%2e%2e/x"),
                         ("query", "/app.js?v=3&token=a%20b+c#frag"), ("sub", "/sub/"),
                         ("space", "/a%20b.css"), ("link", "/link/secret.txt"), ("deep", "/sub/deeper/x.png"),
                         ("ws", "/ws?dataset=foot&token=x%2"), ("sibling", "/../web2/secret.txt")]:
        put("static_path", name, target)


DICOM_SEPARATOR = b"\n--isowave-next-file--\n"  # fuzz_dicom.cpp splits its input into the files of a folder here


def dicom() -> None:
    """Small series (8 x 8 pixels, 2 or 3 slices; gdcmconv --j2k crashes on 6 x 5) in the forms the reader takes:
    folders (files joined by DICOM_SEPARATOR), a .zip, a multi-frame file, the stored forms, the compressed
    syntaxes, two series, a localizer, a tilt."""
    sys.path.insert(0, os.path.join(HERE, "..", "dicom"))
    try:
        import numpy as np
        import make_series as ms
        from pydicom.uid import ImplicitVRLittleEndian
    except ImportError as e:
        print(f"make_corpus: no DICOM seeds ({e})", file=sys.stderr)
        return
    n = 3
    vol = np.round(np.linspace(-1000, 1000, n * 8 * 8).reshape(n, 8, 8) / 8) * 8
    vol = vol.astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        def series(name, number=3, slices=n, **kv):
            s = ms.Series("fuzz-" + name, number, "fuzz seed")
            d = os.path.join(tmp, name)
            ms.write_series(d, s, vol[:slices], rng=random.Random(1), names="ordered", sop_tag=name, **kv)
            return d

        def joined(*folders):
            files = [os.path.join(f, x) for f in folders for x in sorted(os.listdir(f))]
            out = []
            for path in files:
                with open(path, "rb") as f:
                    out.append(f.read())
            return DICOM_SEPARATOR.join(out)

        put("dicom", "series_int16", joined(series("int16")))
        put("dicom", "series_u8_implicit", joined(series("u8", form="uint8", syntax=ImplicitVRLittleEndian)))
        put("dicom", "series_u12", joined(series("u12", slices=2, form="uint12")))
        put("dicom", "two_series", joined(series("two-a", number=5, slices=2), series("two-b", number=2, slices=2)))
        d = series("localizer")
        ms.write_slice(os.path.join(d, "ZZ"), ms.Series("fuzz-localizer", 3, "fuzz seed"), vol[0],
                       (-120.5, -98.25, 40.625), *ms.AXIAL, 9, image_type=("ORIGINAL", "PRIMARY", "LOCALIZER"),
                       sop_key="localizer-scout")
        put("dicom", "series_localizer", joined(d))
        put("dicom", "series_tilt", joined(series("tilt", tilt=15.0, positions=ms.slice_positions(
            n, *ms.AXIAL, shear=0.27))))
        for name, flag in (("jpeg", "--jpeg"), ("j2k", "--j2k"), ("rle", "--rle")):
            src = series(name, slices=2)
            dst = os.path.join(tmp, name + "-enc")
            os.makedirs(dst)
            for f in sorted(os.listdir(src)):
                subprocess.run(["gdcmconv", flag, os.path.join(src, f), os.path.join(dst, f)], check=True)
            put("dicom", "series_" + name, joined(dst))
        mf = os.path.join(tmp, "multiframe.dcm")
        ms.write_multiframe(mf, ms.Series("fuzz-multiframe", 7, "fuzz seed"), vol)
        with open(mf, "rb") as f:
            put("dicom", "multiframe.dcm", f.read())
        buf = io.BytesIO()
        d = series("zip", slices=2)
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(os.listdir(d)):
                info = zipfile.ZipInfo("series/" + f, date_time=(2024, 1, 2, 10, 15, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                with open(os.path.join(d, f), "rb") as g:
                    z.writestr(info, g.read())
        put("dicom", "series.zip", buf.getvalue())


if __name__ == "__main__":
    proto()
    nrrd()
    nifti()
    raw_name()
    gunzip()
    static_path()
    dicom()
