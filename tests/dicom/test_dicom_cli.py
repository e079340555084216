#!/usr/bin/python3
"""DICOM series end to end through the real `isowave` ($ISOWAVE_BIN, default build/isowave).

make_series.py writes the cases into a temp folder from an analytic sphere (centre C, radius R, mm); the same
samples as a raw float32 file are the reference. Every readable form (the plain series, the stored forms, the
oblique orientation, the JPEG lossless / JPEG 2000 / RLE copies, the .zip, the multi-frame file, a series with a
localizer or an odd image left out, the chosen series of a two-series folder) is rendered with one fixed camera and
its depth compared with the raw sphere's to the golden tolerance (tests/renderer/raycast_golden_test.cpp: median
≤ 1e-3 voxel, p99 ≤ 1e-2 voxel, same hit pixels); the hits must lie on the analytic sphere. Every malformed case
must end with exit code 1 and one stderr line naming the file or folder and the problem. No privacy canary may
appear in anything any command prints or writes."""
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BIN = os.environ.get("ISOWAVE_BIN", os.path.join(ROOT, "build", "isowave"))
sys.path.insert(0, HERE)
import make_series  # noqa: E402

# The camera of every depth comparison: world = index × spacing (the sphere's frame), looking at its centre.
CENTRE = np.array(make_series.CENTRE)
EYE = CENTRE + np.array([38.0, -46.0, 30.0])
UP = np.array([0.0, 0.0, 1.0])
FOVY = 30.0
W, H = 80, 64
SPACING = ",".join(str(s) for s in (make_series.SX, make_series.SY, make_series.SZ))
# Privacy: the canaries' distinctive parts, matched without regard to case ("canary" is in all but the birth date;
# the ID's digits alone would match timings).
CANARY_WORDS = ["canary", "alice", "19610704", "1961-07-04"]


def vec(v):
    return ",".join(repr(float(x)) for x in v)


def ray_dirs():
    """Unit ray directions (H, W, 3) of CONVENTIONS §4 for the fixed camera."""
    f = (CENTRE - EYE) / np.linalg.norm(CENTRE - EYE)
    r = np.cross(f, UP)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    t = np.tan(np.radians(FOVY) / 2)
    px, py = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    a = (2 * px / W - 1) * t * (W / H)
    b = (1 - 2 * py / H) * t
    d = f + a[..., None] * r + b[..., None] * u
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def canaries_in(text):
    low = text.lower()
    return [w for w in CANARY_WORDS if w in low]


class DicomCliTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory(prefix="iso-dicom-")
        cls.dir = os.path.join(cls.tmp.name, "series")
        t0 = time.monotonic()
        cls.m = make_series.main(cls.dir)
        cls.generate_s = time.monotonic() - t0
        cls.cases = cls.m["cases"]
        cls.work = os.path.join(cls.tmp.name, "out")
        os.makedirs(cls.work)
        cls.counter = 0
        cls.ref = cls.render_depth_cls(cls.path(cls.m["raw"]), "--spacing", SPACING)
        cls.ref2 = cls.render_depth_cls(cls.path(cls.m["raw2"]), "--spacing", SPACING)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    # ---- running isowave ----
    @classmethod
    def path(cls, name):
        return os.path.join(cls.dir, name)

    @classmethod
    def run_cls(cls, *args, check_privacy=True):
        r = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True, timeout=120)
        if check_privacy:
            found = canaries_in(r.stdout + r.stderr)
            if found:
                raise AssertionError(f"patient attributes {found} in the output of isowave {' '.join(args)}:\n"
                                     f"{r.stdout}\n{r.stderr}")
        return r

    def isowave(self, *args):
        return self.run_cls(*args)

    @classmethod
    def render_depth_cls(cls, volume, *extra):
        cls.counter += 1
        depth = os.path.join(cls.work, f"d{cls.counter}.npy")
        stats = os.path.join(cls.work, f"s{cls.counter}.json")
        r = cls.run_cls("render", volume, *extra, "--eye", vec(EYE), "--target", vec(CENTRE), "--up", vec(UP),
                        "--fovy", FOVY, "--size", f"{W}x{H}", "--iso", "0", "--out",
                        os.path.join(cls.work, f"i{cls.counter}.png"), "--depth", depth, "--stats", stats)
        if r.returncode != 0:
            raise AssertionError(f"render {volume} {' '.join(extra)} failed ({r.returncode}): {r.stderr}")
        with open(stats) as f:
            found = canaries_in(f.read())
        if found:
            raise AssertionError(f"patient attributes {found} in the stats of {volume}")
        cls.last_stderr = r.stderr
        return np.load(depth)

    def render_depth(self, volume, *extra):
        return self.render_depth_cls(volume, *extra)

    def info_json(self, volume, *extra):
        r = self.isowave("info", volume, *extra, "--json")
        self.assertEqual(r.returncode, 0, r.stderr)
        return json.loads(r.stdout)

    # ---- checks ----
    def assert_depth_matches(self, depth, ref, what):
        """The golden tolerance: same hit pixels; median |Δs| ≤ 1e-3 voxel, p99 ≤ 1e-2 voxel (voxel: the
        smallest spacing, so the bound is the strictest of the three axes)."""
        self.assertEqual(depth.shape, (H, W), what)
        hit, ref_hit = np.isfinite(depth), np.isfinite(ref)
        self.assertGreater(ref_hit.sum(), W * H // 16, "the reference sees too little of the sphere")
        self.assertTrue(np.array_equal(hit, ref_hit),
                        f"{what}: {np.sum(hit != ref_hit)} pixels hit in one and not the other")
        err = np.abs(depth[hit].astype(np.float64) - ref[hit]) / min(make_series.SX, make_series.SY, make_series.SZ)
        self.assertLessEqual(np.median(err), 1e-3, what)
        self.assertLessEqual(np.percentile(err, 99), 1e-2, what)

    def assert_on_sphere(self, depth, centre, radius, what):
        """Every hit lies on the analytic sphere |p − C| = R (within 0.02 mm: the profile's interpolation)."""
        hit = np.isfinite(depth)
        p = EYE + depth[..., None].astype(np.float64) * ray_dirs()
        r = np.linalg.norm(p[hit] - np.asarray(centre), axis=-1)
        self.assertLess(np.max(np.abs(r - radius)), 0.02, f"{what}: hits {r.min():.3f}..{r.max():.3f} mm from C")

    def assert_one_line_error(self, r, names, problem, what):
        self.assertEqual(r.returncode, 1, f"{what}: exit {r.returncode}, stderr: {r.stderr}")
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        self.assertEqual(len(lines), 1, f"{what}: stderr is not one line: {r.stderr!r}")
        for name in names:
            self.assertIn(name, lines[0], f"{what}: the error does not name {name}")
        self.assertRegex(lines[0], problem, f"{what}: the error does not say the problem")
        self.assertNotIn("terminate", lines[0])

    # ---- the tests ----
    def test_formats_lists_the_transfer_syntaxes(self):
        r = self.isowave("info", "--formats")
        self.assertEqual(r.returncode, 0, r.stderr)
        for uid in ("1.2.840.10008.1.2", "1.2.840.10008.1.2.1", "1.2.840.10008.1.2.4.70", "1.2.840.10008.1.2.4.90",
                    "1.2.840.10008.1.2.5"):
            self.assertRegex(r.stdout, r"\(" + re.escape(uid) + r"\)", f"{uid} not in --formats")
        self.assertRegex(r.stdout, r"(?i)dicom")

    def test_the_reference_sphere_is_where_the_field_says(self):
        # The comparisons below are only as good as the reference: the raw sphere's hits lie on the sphere.
        self.assert_on_sphere(self.ref, self.m["centre"], self.m["radius"], "raw")
        self.assert_on_sphere(self.ref2, self.m["centre2"], self.m["radius2"], "raw 2")

    def test_each_readable_form_renders_the_raw_sphere(self):
        forms = ["good", "int16_scaled", "uint8", "uint12", "oblique", "jpeg_lossless", "jpeg2000", "rle",
                 "good.zip", "multiframe.dcm", "localizer", "other_size", "other_orientation"]
        for name in forms:
            with self.subTest(case=name):
                depth = self.render_depth(self.path(name))
                self.assert_depth_matches(depth, self.ref, name)
                self.assert_on_sphere(depth, self.m["centre"], self.m["radius"], name)

    def test_info_reports_dims_spacing_values_and_orientation(self):
        raw = self.info_json(self.path(self.m["raw"]), "--spacing", SPACING)
        for name in ["good", "int16_scaled", "uint8", "uint12", "oblique", "rle", "good.zip", "multiframe.dcm"]:
            with self.subTest(case=name):
                info = self.info_json(self.path(name))
                self.assertEqual(info["dims"], self.m["dims"])
                # x = PixelSpacing[1] (between columns), y = PixelSpacing[0] (between rows), z from the positions.
                np.testing.assert_allclose(info["spacing"], self.m["spacing"], rtol=1e-5)
                self.assertEqual(info["value_range"], raw["value_range"], "the rescaled values differ from the raw's")
                self.assertEqual(info["unit"], "HU")
                axes = info["orientation"]["axes"]
                want = self.cases[name].get("axes", [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
                np.testing.assert_allclose(axes, want, atol=1e-6)
                np.testing.assert_allclose(info["orientation"]["origin"], self.m["origin"], atol=1e-4)
                self.assertEqual(info.get("modality"), "CT")

    def test_info_lists_the_series_of_a_folder(self):
        # One line per series, in list order: [N] series NUMBER  MODALITY  USABLE slices of COLSxROWS
        # [(LEFT_OUT left out)]  "DESCRIPTION"  UID; several series and none chosen: the listing, exit 0.
        for name, case in sorted(self.cases.items()):
            if not case["series"] or name.endswith((".zip", ".dcm")):
                continue
            with self.subTest(case=name):
                r = self.isowave("info", self.path(name))
                lines = [x for x in r.stdout.splitlines() if re.match(r"\s*\[\d+\] series", x)]
                self.assertEqual(len(lines), len(case["series"]), r.stdout)
                for n, (line, s) in enumerate(zip(lines, case["series"]), 1):
                    usable = r"\d+" if s["usable"] is None else str(s["usable"])
                    left = rf" \({s['left_out']} left out\)" if s["left_out"] else ""
                    modality = "OT" if name == "rgb" else "CT"
                    size = f"{make_series.NX}x{make_series.NY}"
                    desc, uid = re.escape(s["description"]), re.escape(s["uid"])
                    self.assertRegex(line, rf"^\s*\[{n}\] series {s['number']}\s+{modality}\s+{usable} slices of "
                                           rf"{size}{left}\s+\"{desc}\"\s+{uid}$")
                if len(case["series"]) > 1:
                    self.assertEqual(r.returncode, 0, r.stderr)
                    listing = self.info_json(self.path(name))["series"]
                    self.assertEqual([(x["index"], x["uid"], x["number"], x["description"], x["images"], x["usable"],
                                       x["left_out"], x["modality"], x["size"]) for x in listing],
                                     [(n, s["uid"], s["number"], s["description"], s["images"], s["usable"],
                                       s["left_out"], "CT", [make_series.NX, make_series.NY])
                                      for n, s in enumerate(case["series"], 1)])
        r = self.isowave("info", self.path("good"))
        self.assertRegex(r.stdout, r"orientation\s+i→L j→P k→S \(LPS\), origin -120.5, -98.25, 40 mm")

    def test_left_out_images_are_counted_in_a_warning(self):
        for name, word in (("localizer", "localizer"), ("other_size", "size"), ("other_orientation", "orientation")):
            with self.subTest(case=name):
                self.render_depth(self.path(name))
                self.assertRegex(self.last_stderr, rf"(?i)\b1\b[^\n]*{word}[^\n]*left out",
                                 f"{name}: no warning counting the left-out image")
                r = self.isowave("info", self.path(name))
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertRegex(r.stdout + r.stderr, r"(?i)left out")

    def test_the_good_series_loads_without_a_warning(self):
        self.render_depth(self.path("good"))
        self.assertNotRegex(self.last_stderr, r"(?i)left out|warning")

    def test_series_chosen_by_number_and_by_uid(self):
        folder = self.path("two_series")
        b, a = self.cases["two_series"]["series"]  # list order: SeriesNumber 2 (b), then 5 (a)
        self.assert_depth_matches(self.render_depth(folder, "--series", "2"), self.ref, "--series 2")
        self.assert_depth_matches(self.render_depth(folder, "--series", a["uid"]), self.ref, "--series UID")
        self.assert_depth_matches(self.render_depth(folder, "--series", "1"), self.ref2, "--series 1")
        self.assert_depth_matches(self.render_depth(folder, "--series", b["uid"]), self.ref2, "--series UID 2")
        info = self.info_json(folder, "--series", "1")
        self.assertEqual(info["dims"], [make_series.NX, make_series.NY, make_series.NZ2])

    def test_a_bad_series_choice_is_one_clear_error(self):
        folder = self.path("two_series")
        for i, (args, problem) in enumerate( ((["--series", "3"], r"series 3.*(does not exist|2 series)"),
                              (["--series", "0"], r"series 0"),
                              (["--series", "1.2.3.4.5"], r"1\.2\.3\.4\.5"),
                              ([], r"2 series"))):
            with self.subTest(args=args):
                out = os.path.join(self.work, f"never{i}.png")
                r = self.isowave("render", folder, *args, "--out", out)
                self.assert_one_line_error(r, [folder], problem, f"render {args}")
                self.assertFalse(os.path.exists(out))

    def test_each_malformed_case_is_one_line_naming_the_file_and_problem(self):
        cases = {
            "missing_slice": (self.cases["missing_slice"]["gap_between"], r"missing"),
            "varying_spacing": ([], r"spacing varies"),
            "gantry_tilt": ([], r"(?i)tilt"),
            "gantry_shear": ([], r"(?i)tilt"),
            "gantry_tilt_tag": ([], r"(?i)tilt"),
            "non_orthogonal": ([], r"(?i)orthogonal"),
            "truncated": ([self.cases["truncated"]["file"]], r"(?i)truncated|damaged|does not match"),
            "rgb": ([], r"(?i)colou?r"),
            "no_dicom": ([], r"(?i)no DICOM|without any DICOM"),
        }
        for name, (files, problem) in cases.items():
            for command in ("info", "render"):
                with self.subTest(case=name, command=command):
                    args = [command, self.path(name)]
                    if command == "render":
                        args += ["--out", os.path.join(self.work, f"{name}.png")]
                    r = self.isowave(*args)
                    self.assert_one_line_error(r, [self.path(name), *files], problem, f"{command} {name}")

    def test_bench_takes_a_dicom_folder(self):
        out = os.path.join(self.work, "bench")
        r = self.isowave("bench", "--dataset", self.path("good"), "--iso", "0", "--size", "64x48", "--frames", "1",
                         "--degrees", "1", "--roots", "bernstein", "--precision", "float", "--levels", "0",
                         "--culling", "on", "--out", out)
        self.assertEqual(r.returncode, 0, r.stderr)
        for name in os.listdir(out):
            with open(os.path.join(out, name), errors="replace") as f:
                self.assertEqual(canaries_in(f.read()), [], name)

    def test_no_patient_attribute_in_any_output(self):
        # The files do carry the canaries (else this test proves nothing) ...
        with open(os.path.join(self.path("good"), self.cases["good"]["files_by_slice"][0]), "rb") as f:
            raw = f.read().decode("latin-1")
        for v in make_series.CANARIES.values():
            self.assertIn(v, raw)
        # ... and no command on any case prints them (run() checks every command's stdout and stderr).
        for name in sorted(self.cases):
            for extra in ([], ["--json"], ["--series", "1"], ["--series", "1", "--json"]):
                self.isowave("info", self.path(name), *extra)
        self.isowave("info", "--formats")
