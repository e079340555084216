#!/usr/bin/python3
"""Datasets as they come, against a real `isowave serve` ($ISOWAVE_BIN): what the listing says of a patient scan
(modality, unit, description, LPS orientation; descriptions hidden on request; no patient attribute anywhere),
DICOM series offered by --data-dir, datasets that cannot be loaded (a clear error, never 500; one start-up log
line each), and uploads (POST /api/datasets?name=NAME, the raw file as the body): a good NRRD and a zipped DICOM
series become datasets that render; oversized (by Content-Length and streamed past the limit), truncated,
malformed, non-volume, slow, unauthenticated, conflicting and too many at once are refused, leaving no file.

Uploads are configured with the --config keys (allow_upload, upload_token_file, max_upload_bytes, max_uploads,
min_upload_rate, hide_descriptions), the config-file equivalents of the serve flags."""
import io
import json
import os
import shutil
import socket
import sys
import tempfile
import time
import unittest
import zipfile

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import BIN, SPHERE, Server  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
NIFTI_QFORM = os.path.join(ROOT, "..", "shared", "data", "nifti", "avg152T1_RL_nifti.nii.gz")
TOKEN = "upload-s3cret"

try:
    import pydicom  # noqa: F401
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, generate_uid
    HAVE_PYDICOM = True
except ImportError:
    HAVE_PYDICOM = False

# Patient-identifying attributes written into every test file: none may reach a log, listing, error or metric.
CANARIES = {"PatientName": "Canary^Upload", "PatientID": "CANARY-UP-0815", "PatientBirthDate": "19700101",
            "AccessionNumber": "ACC-UP-CANARY", "InstitutionName": "Canary Upload Clinic"}


def sphere_nrrd(n=24):
    """A float32 NRRD (attached raw data): |p - c|² on an n³ grid, spacing 1."""
    c = (n - 1) / 2
    z, y, x = np.mgrid[0:n, 0:n, 0:n]
    a = ((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2).astype("<f4")
    head = f"NRRD0004\ntype: float\ndimension: 3\nsizes: {n} {n} {n}\nendian: little\nencoding: raw\n\n".encode()
    return head + a.tobytes()


def write_series(folder, number, description, n=12, size=16, seed=1):
    """A CT series of n axial int16 slices (a sphere in HU) with the canaries, file names shuffled."""
    os.makedirs(folder, exist_ok=True)
    series_uid = generate_uid(entropy_srcs=[f"series-{seed}-{number}"])
    study_uid = generate_uid(entropy_srcs=[f"study-{seed}"])
    frame_uid = generate_uid(entropy_srcs=[f"frame-{seed}"])
    c = (size - 1) / 2
    yy, xx = np.mgrid[0:size, 0:size]
    order = list(range(n))
    order.reverse()
    for k in order:
        hu = np.where((xx - c) ** 2 + (yy - c) ** 2 + ((k - (n - 1) / 2) * 1.5) ** 2 < 36, 400, -1000).astype("<i2")
        sop = generate_uid(entropy_srcs=[f"sop-{seed}-{number}-{k}"])
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2"
        meta.MediaStorageSOPInstanceUID = sop
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = Dataset()
        ds.file_meta = meta
        ds.is_little_endian, ds.is_implicit_VR = True, False
        ds.SOPClassUID, ds.SOPInstanceUID = meta.MediaStorageSOPClassUID, sop
        ds.StudyInstanceUID, ds.SeriesInstanceUID, ds.FrameOfReferenceUID = study_uid, series_uid, frame_uid
        ds.Modality, ds.SeriesNumber, ds.InstanceNumber = "CT", number, k + 1
        ds.SeriesDescription = description
        for key, value in CANARIES.items():
            setattr(ds, key, value)
        ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
        ds.ImagePositionPatient = [-10.0, -12.0, 30.0 + 1.5 * k]
        ds.PixelSpacing = [1.0, 1.0]
        ds.SliceThickness = 1.5
        ds.Rows = ds.Columns = size
        ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
        ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
        ds.RescaleSlope, ds.RescaleIntercept = 1, 0
        ds.PixelData = hu.tobytes()
        ds.save_as(os.path.join(folder, f"img{(k * 7919) % 1000:03d}_{number}_{k}.dcm"), write_like_original=False)
    return series_uid


def zipped(folder):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(os.listdir(folder)):
            z.write(os.path.join(folder, name), f"series/{name}")
    return buf.getvalue()


def http_raw(port, request, read_timeout=15.0):
    """Sends `request` (bytes) on a fresh socket; the status and body of the answer (0 when none came)."""
    with socket.create_connection(("127.0.0.1", port), timeout=read_timeout) as s:
        try:
            s.sendall(request)
        except OSError:
            pass
        return read_answer(s)


def read_answer(s):
    data = b""
    try:
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        if not head:
            return 0, b""
        length = 0
        for line in head.split(b"\r\n")[1:]:
            k, _, v = line.partition(b":")
            if k.strip().lower() == b"content-length":
                length = int(v)
        while len(body) < length:
            chunk = s.recv(65536)
            if not chunk:
                break
            body += chunk
        return int(head.split(b" ")[1]), body
    except (ConnectionResetError, socket.timeout):
        return 0, b""


def upload_head(port, name, length=None, token=TOKEN, chunked=False):
    h = f"POST /api/datasets?name={name} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/octet-stream\r\n"
    if token:
        h += f"Authorization: Bearer {token}\r\n"
    if chunked:
        h += "Transfer-Encoding: chunked\r\n"
    elif length is not None:
        h += f"Content-Length: {length}\r\n"
    return (h + "\r\n").encode()


class UploadServer(Server):
    """A server with a data folder and uploads on (config-file keys), the sphere beside."""

    def __init__(self, *extra, data_dir=None, config=None, datasets=(SPHERE,), **kw):
        self.tmp = tempfile.TemporaryDirectory(prefix="iso-up-")
        self.data_dir = data_dir or os.path.join(self.tmp.name, "data")
        os.makedirs(self.data_dir, exist_ok=True)
        token_file = os.path.join(self.tmp.name, "upload.token")
        with open(token_file, "w") as f:
            f.write(TOKEN + "\n")
        cfg = {"data_dir": self.data_dir, "allow_upload": True, "upload_token_file": token_file}
        cfg.update(config or {})
        cfg_path = os.path.join(self.tmp.name, "isowave.json")
        with open(cfg_path, "w") as f:
            json.dump(cfg, f)
        super().__init__("--config", cfg_path, *extra, datasets=datasets, **kw)

    def stop(self, grace=5.0):
        rc = super().stop(grace)
        self.tmp.cleanup()
        return rc

    def upload(self, name, body, token=TOKEN, headers=None):
        h = {"Content-Type": "application/octet-stream"}
        if token:
            h["Authorization"] = f"Bearer {token}"
        h.update(headers or {})
        status, _, answer = self.http("POST", f"/api/datasets?name={name}", body, headers=h, timeout=60)
        return status, json.loads(answer) if answer else None

    def files(self):
        """Every entry of the data folder, hidden ones too."""
        return sorted(os.listdir(self.data_dir))

    def datasets(self):
        status, _, body = self.http("GET", "/api/datasets", timeout=60)
        assert status == 200, body
        return {d["name"]: d for d in json.loads(body)["datasets"]}

    def render(self, dataset, iso, extent):
        c = [e / 2 for e in extent]
        body = {"dataset": dataset, "camera": {"eye": [c[0] + 3 * extent[0], c[1] - 2 * extent[1], c[2] + extent[2]],
                                               "target": c}, "iso": [{"value": iso}], "width": 64, "height": 48}
        return self.http("POST", "/api/render", json.dumps(body), timeout=60)

    def wait_for_log(self, text, timeout=10.0):
        deadline = time.monotonic() + timeout
        while text not in self.stderr_tail(10 ** 6):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True


def dicom_supported():
    import subprocess
    out = subprocess.run([BIN, "info", "--formats"], capture_output=True, text=True).stdout
    return HAVE_PYDICOM and "DICOM transfer syntaxes decoded" in out


class ListingTest(unittest.TestCase):
    @unittest.skipUnless(os.path.exists(NIFTI_QFORM), "../shared/data/nifti is not there")
    def test_a_nifti_with_a_qform_lists_its_lps_orientation(self):
        with Server(datasets=(f"avg={NIFTI_QFORM}",), log_level="info") as server:
            status, _, body = server.http("GET", "/api/datasets", timeout=60)
            self.assertEqual(status, 200, body[:300])
            d = json.loads(body)["datasets"][0]
            self.assertTrue(d["loaded"], d.get("error"))
            o = d.get("orientation")
            self.assertIsNotNone(o, "a NIfTI with a qform has an orientation")
            self.assertEqual(o["space"], "LPS")
            axes = np.array(o["axes"])
            self.assertEqual(axes.shape, (3, 3))
            np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1, atol=1e-6)
            np.testing.assert_allclose(np.abs(axes @ axes.T), np.eye(3), atol=1e-6)
            self.assertEqual(len(o["origin"]), 3)
            # NIfTI is RAS: LPS flips x and y. avg152T1_RL is stored with i running right-to-left... whichever way,
            # every axis is one of the patient's (an MNI template is not oblique).
            np.testing.assert_allclose(np.sort(np.abs(axes), axis=1)[:, 2], 1, atol=1e-6)
            self.assertNotIn("modality", d)  # not DICOM

    def test_a_synthetic_volume_has_no_orientation_modality_unit_or_description(self):
        with Server() as server:
            d = json.loads(server.http("GET", "/api/datasets", timeout=60)[2])["datasets"][0]
            for key in ("orientation", "modality", "unit", "description"):
                self.assertNotIn(key, d)

    @unittest.skipUnless(HAVE_PYDICOM, "needs python3-pydicom")
    def test_data_dir_offers_each_series_with_modality_unit_description_and_hides_descriptions_on_request(self):
        if not dicom_supported():
            self.skipTest("this build reads no DICOM")
        with tempfile.TemporaryDirectory() as d:
            data = os.path.join(d, "data")
            os.makedirs(data)
            write_series(os.path.join(data, "exam"), 3, "Thorax 1.5 mm", seed=1)
            write_series(os.path.join(data, "exam"), 7, "Abdomen soft", n=10, seed=1)
            write_series(os.path.join(data, "single"), 2, "Head axial", seed=2)
            with open(os.path.join(data, "notes.txt"), "w") as f:
                f.write("not a volume\n")
            with Server("--data-dir", data, datasets=(), log_level="info") as server:
                listing = {x["name"]: x for x in json.loads(server.http("GET", "/api/datasets", timeout=60)[2])["datasets"]}
                self.assertEqual(sorted(listing), ["exam-3", "exam-7", "single"])
                for name, dims_z, desc in (("exam-3", 12, "Thorax 1.5 mm"), ("exam-7", 10, "Abdomen soft"),
                                           ("single", 12, "Head axial")):
                    x = listing[name]
                    self.assertTrue(x["loaded"], x.get("error"))
                    self.assertEqual(x["dims"], [16, 16, dims_z])
                    self.assertEqual(x["modality"], "CT")
                    self.assertEqual(x["unit"], "HU")
                    self.assertEqual(x["description"], desc)
                    self.assertEqual(x["orientation"]["space"], "LPS")
                    np.testing.assert_allclose(x["orientation"]["axes"], np.eye(3), atol=1e-9)
                    np.testing.assert_allclose(x["orientation"]["origin"], [-10, -12, 30], atol=1e-6)
                status, headers, _ = server.http("POST", "/api/render", json.dumps({
                    "dataset": "exam-7", "camera": {"eye": [60, -40, 40], "target": [7.5, 7.5, 7]},
                    "iso": [{"value": 0}], "width": 64, "height": 48}), timeout=60)
                self.assertEqual(status, 200)
                self.assertEqual(headers["Content-Type"], "image/jpeg")
                # Privacy: no patient attribute in the log, the listing, an error or the metrics.
                everything = server.stderr_tail(10 ** 7) + json.dumps(listing) + \
                    server.http("GET", "/metrics")[2].decode() + \
                    server.http("POST", "/api/render", json.dumps({"dataset": "exam-7", "width": 0}))[2].decode()
                for value in CANARIES.values():
                    self.assertNotIn(value, everything)
                    self.assertNotIn(value.split("^")[0], everything)
            cfg = os.path.join(d, "hide.json")
            with open(cfg, "w") as f:
                json.dump({"hide_descriptions": True}, f)
            with Server("--config", cfg, "--data-dir", data, datasets=()) as server:
                listing = json.loads(server.http("GET", "/api/datasets", timeout=60)[2])["datasets"]
                self.assertEqual(len(listing), 3)
                for x in listing:
                    self.assertTrue(x["loaded"], x.get("error"))
                    self.assertEqual(x["modality"], "CT")
                    self.assertNotIn("description", x)
                self.assertNotIn("Thorax", json.dumps(listing))


class UnusableDatasetTest(unittest.TestCase):
    def test_unusable_paths_are_logged_at_start_and_answered_with_the_problem_not_500(self):
        with tempfile.TemporaryDirectory() as d:
            folder = os.path.join(d, "just_a_folder")
            os.makedirs(folder)
            with open(os.path.join(folder, "readme.txt"), "w") as f:
                f.write("no scans here\n")
            text = os.path.join(d, "table.csv")
            with open(text, "w") as f:
                f.write("1,2,3\n")
            bad_nrrd = os.path.join(d, "broken.nrrd")
            with open(bad_nrrd, "wb") as f:
                f.write(b"NRRD0004\ntype: float\ndimension: 3\nsizes: 8 8 8\nencoding: raw\n\n" + b"\0" * 100)
            with Server(datasets=(SPHERE, f"folder={folder}", f"gone={d}/missing.nii.gz", f"csv={text}",
                                  f"broken={bad_nrrd}"), log_level="info") as server:
                log = server.stderr_tail(10 ** 6)
                self.assertIn("dataset unusable: folder:", log)
                self.assertIn("dataset unusable: gone:", log)
                self.assertIn("does not exist", log)
                self.assertIn("dataset unusable: csv:", log)
                self.assertIn("format is not recognised", log)
                self.assertNotIn("dataset unusable: sphere", log)
                self.assertNotIn("dataset unusable: broken", log)  # looks usable until read
                for name, why in (("folder", "just_a_folder"), ("gone", "missing.nii.gz"), ("broken", "broken.nrrd")):
                    body = {"dataset": name, "camera": {"eye": [30, 30, 30], "target": [4, 4, 4]},
                            "iso": [{"value": 1}], "width": 32, "height": 32}
                    status, _, answer = server.http("POST", "/api/render", json.dumps(body), timeout=60)
                    self.assertEqual(status, 400, answer[:300])
                    e = json.loads(answer)["error"]
                    self.assertEqual(e["code"], "bad_request")
                    self.assertEqual(e.get("field"), "dataset")
                    self.assertIn(why, e["message"])
                    self.assertNotIn(d, e["message"], "a server folder reached the client")
                # The listing says why too, and the server goes on serving the rest.
                listing = {x["name"]: x for x in json.loads(server.http("GET", "/api/datasets", timeout=60)[2])["datasets"]}
                self.assertTrue(listing["sphere"]["loaded"])
                self.assertFalse(listing["folder"]["loaded"])
                self.assertNotIn(d, json.dumps(listing))
                status, _, _ = server.http("POST", "/api/render", json.dumps({
                    "dataset": "sphere", "camera": {"eye": [120, -90, 80], "target": [23.5, 23.5, 23.5]},
                    "iso": [{"value": 300}], "width": 32, "height": 32}))
                self.assertEqual(status, 200)
                self.assertEqual(server.metric('isowave_http_requests_total{status="500"}'), 0)


class UploadTest(unittest.TestCase):
    def test_a_good_nrrd_becomes_a_dataset_that_renders_and_is_kept(self):
        with UploadServer(log_level="info") as server:
            status, info = server.upload("ball", sphere_nrrd())
            self.assertEqual(status, 201, info)
            self.assertEqual(info["name"], "ball")
            self.assertTrue(info["loaded"])
            self.assertEqual(info["dims"], [24, 24, 24])
            self.assertEqual(info["source"], "ball.nrrd")
            self.assertEqual(server.files(), ["ball.nrrd"])
            self.assertIn("ball", server.datasets())
            status, headers, jpeg = server.render("ball", 64, info["extent"])
            self.assertEqual(status, 200, jpeg[:200])
            self.assertEqual(headers["Content-Type"], "image/jpeg")
            self.assertEqual(server.metric('isowave_uploads_total{result="accepted"}'), 1)
            # Taken now: a second upload of the name is refused, and nothing is left of it.
            status, answer = server.upload("ball", sphere_nrrd())
            self.assertEqual(status, 409, answer)
            self.assertEqual(answer["error"]["code"], "conflict")
            self.assertEqual(server.files(), ["ball.nrrd"])
            data = server.data_dir
            keep = tempfile.mkdtemp()
            shutil.copy(os.path.join(data, "ball.nrrd"), keep)
        # A restart serves it from --data-dir like any other file there.
        try:
            with Server("--data-dir", keep, datasets=()) as again:
                names = [x["name"] for x in json.loads(again.http("GET", "/api/datasets", timeout=60)[2])["datasets"]]
                self.assertEqual(names, ["ball"])
        finally:
            shutil.rmtree(keep)

    @unittest.skipUnless(HAVE_PYDICOM, "needs python3-pydicom")
    def test_a_zipped_dicom_series_becomes_a_dataset(self):
        if not dicom_supported():
            self.skipTest("this build reads no DICOM")
        with tempfile.TemporaryDirectory() as d, UploadServer(log_level="info") as server:
            write_series(os.path.join(d, "s"), 4, "Upload series", seed=3)
            status, info = server.upload("ct_upload", zipped(os.path.join(d, "s")))
            self.assertEqual(status, 201, info)
            self.assertEqual(info["dims"], [16, 16, 12])
            self.assertEqual(info["modality"], "CT")
            self.assertEqual(info["unit"], "HU")
            self.assertEqual(info["orientation"]["space"], "LPS")
            self.assertEqual(server.files(), ["ct_upload.zip"])
            status, _, _ = server.render("ct_upload", 0, info["extent"])
            self.assertEqual(status, 200)
            everything = server.stderr_tail(10 ** 7) + json.dumps(server.datasets()) + server.http("GET", "/metrics")[2].decode()
            for value in CANARIES.values():
                self.assertNotIn(value, everything)

    def test_a_file_that_makes_gdcm_abort_is_refused_and_the_server_goes_on(self):
        # The fuzzer's regression input holds two files; on its second (563 bytes) GDCM, as Debian builds it, fails
        # an assert() and aborts the process that parses it. The server parses DICOM in a child process: the
        # upload is refused, the file is not kept, and the same server renders for the next request.
        if not dicom_supported():
            self.skipTest("this build reads no DICOM")
        regression = os.path.join(ROOT, "tests", "fuzz", "regressions", "dicom", "gdcm_assert_contained_by_the_child")
        with open(regression, "rb") as f:
            poison = f.read().split(b"\n--isowave-next-file--\n")[1]  # fuzz_dicom.cpp's kSeparator
        self.assertEqual(len(poison), 563)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("series/poison.dcm", poison)
        with UploadServer(log_level="info") as server:
            status, info = server.upload("poison", buf.getvalue())
            self.assertEqual(status, 400, info)
            self.assertIn("signal", info["error"]["message"])
            self.assertEqual(server.files(), [])
            status, _, _ = server.render("sphere", 0.5, [47, 47, 47])
            self.assertEqual(status, 200)

    def test_unfinished_uploads_of_an_earlier_run_are_swept_once_an_hour_old(self):
        with tempfile.TemporaryDirectory() as d:
            data = os.path.join(d, "data")
            os.makedirs(data)
            old, fresh = os.path.join(data, ".upload-1-ab.part"), os.path.join(data, ".upload-2-cd.nii.gz")
            for path in (old, fresh):
                with open(path, "wb") as f:
                    f.write(b"half an upload")
            two_hours_ago = time.time() - 7200
            os.utime(old, (two_hours_ago, two_hours_ago))
            with UploadServer(data_dir=data, log_level="info") as server:
                self.assertEqual(server.files(), [".upload-2-cd.nii.gz"])
                server.wait_for_log("removed 1 unfinished upload file(s)")

    def test_bad_uploads_are_refused_and_leave_no_file(self):
        cfg = {"max_upload_bytes": 200000}
        with UploadServer(config=cfg, log_level="info") as server:
            good = sphere_nrrd()  # 55 KiB
            cases = [
                ("no token", lambda: server.upload("a1", good, token=None), 401, "unauthorized"),
                ("the user's idea of a token", lambda: server.upload("a2", good, token="guess"), 401, "unauthorized"),
                ("a bad name", lambda: server.upload("..%2Fescape", good), 400, "bad_request"),
                ("no name", lambda: server.upload("", good), 400, "bad_request"),
                ("truncated NRRD data", lambda: server.upload("a3", good[:20000]), 400, "bad_request"),
                ("not a volume", lambda: server.upload("a4", b"%PDF-1.4 " + b"x" * 5000), 400, "bad_request"),
                ("an empty body", lambda: server.upload("a5", b""), 400, "bad_request"),
                ("a NIfTI magic but garbage", lambda: server.upload("a6", b"\x1f\x8b" + os.urandom(3000)), 400,
                 "bad_request"),
                ("a zip of no DICOM", lambda: server.upload("a7", zipped_text()), 400, "bad_request"),
                ("a detached NRRD", lambda: server.upload("a8", b"NRRD0004\ntype: float\ndimension: 3\n"
                                                                b"sizes: 2 2 2\nencoding: raw\ndata file: /etc/passwd\n\n"),
                 400, "bad_request"),
            ]
            for what, call, want, code in cases:
                with self.subTest(what):
                    status, answer = call()
                    self.assertEqual(status, want, f"{what}: {answer}")
                    self.assertEqual(answer["error"]["code"], code)
                    self.assertNotIn(server.data_dir, json.dumps(answer))
                    self.assertEqual(server.files(), [], f"{what} left a file")
            # The truncated upload's message names the problem.
            status, answer = server.upload("a9", good[:20000])
            self.assertIn("too short", answer["error"]["message"])
            # Over the limit by Content-Length: refused before a byte of the body is read.
            status, body = http_raw(server.port, upload_head(server.port, "big", length=300000) + b"NRRD" + b"\0" * 1000)
            self.assertEqual(status, 413, body)
            # Streamed past it without a length (chunked).
            s = socket.create_connection(("127.0.0.1", server.port), timeout=15)
            s.sendall(upload_head(server.port, "big2", chunked=True))
            try:
                chunk = b"NRRD" + b"\0" * 16380
                for _ in range(20):  # 320 KiB
                    s.sendall(b"%x\r\n" % len(chunk) + chunk + b"\r\n")
            except OSError:
                pass
            status, body = read_answer(s)
            s.close()
            self.assertIn(status, (413, 0))  # the answer may be lost under a reset; the metric and the files say
            self.assertTrue(server.wait_for_log("over the server's --max-upload-bytes (200000)"))
            # A client that hangs up in the middle of its body: the partial file goes.
            s = socket.create_connection(("127.0.0.1", server.port), timeout=15)
            s.sendall(upload_head(server.port, "half", length=len(good)) + good[:30000])
            self.assertTrue(server.wait_for_log("upload started: 'half'"))
            time.sleep(0.3)
            s.close()
            self.assertTrue(server.wait_for_log("upload 'half' ended before its body was whole"))
            time.sleep(0.2)
            self.assertEqual(server.files(), [])
            self.assertEqual(server.metric('isowave_uploads_total{result="accepted"}'), 0)
            self.assertGreaterEqual(server.metric('isowave_uploads_total{result="refused"}'), len(cases) + 4)
            # Still taking good ones.
            self.assertEqual(server.upload("fine", good)[0], 201)
            self.assertEqual(server.files(), ["fine.nrrd"])

    def test_the_python_client_uploads_a_file(self):
        sys.path.insert(0, os.path.join(ROOT, "proto", "clients", "python"))
        import isowave_client
        with UploadServer() as server, tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "mine.nrrd")
            with open(path, "wb") as f:
                f.write(sphere_nrrd())
            client = isowave_client.Client(f"http://127.0.0.1:{server.port}")
            info = client.upload("mine", path, TOKEN)
            self.assertEqual(info["dims"], [24, 24, 24])
            self.assertIn("mine", [x["name"] for x in client.datasets()])
            with self.assertRaises(isowave_client.IsowaveError) as caught:
                client.upload("mine", path, TOKEN)
            self.assertEqual((caught.exception.code, caught.exception.status), ("conflict", 409))

    def test_uploads_off_are_refused(self):
        with Server() as server:
            status, _, body = server.http("POST", "/api/datasets?name=x", sphere_nrrd(),
                                          headers={"Content-Type": "application/octet-stream",
                                                   "Authorization": f"Bearer {TOKEN}"})
            self.assertEqual(status, 403, body)
            self.assertIn("--allow-upload", json.loads(body)["error"]["message"])

    def test_uploads_need_a_data_dir_and_their_own_token(self):
        import subprocess
        with tempfile.TemporaryDirectory() as d:
            tok = os.path.join(d, "t")
            with open(tok, "w") as f:
                f.write("same\n")
            for cfg, why in (({"allow_upload": True, "upload_token_file": tok}, "--data-dir"),
                             ({"allow_upload": True, "data_dir": d}, "--upload-token-file"),
                             ({"allow_upload": True, "data_dir": d, "upload_token_file": tok, "token": "same"}, "differ")):
                path = os.path.join(d, "c.json")
                with open(path, "w") as f:
                    json.dump(cfg, f)
                p = subprocess.run([BIN, "serve", "--listen", "127.0.0.1:0", "--config", path, "--dataset", SPHERE],
                                   capture_output=True, text=True, timeout=60)
                self.assertNotEqual(p.returncode, 0)
                self.assertIn(why, p.stderr + p.stdout)

    def test_slow_and_concurrent_uploads_are_bounded(self):
        cfg = {"max_uploads": 1, "min_upload_rate": "1MiB"}
        with UploadServer("--request-timeout", "2", config=cfg, log_level="info") as server:
            good = sphere_nrrd()
            slow = socket.create_connection(("127.0.0.1", server.port), timeout=15)
            slow.sendall(upload_head(server.port, "slow", length=len(good)) + good[:1000])
            self.assertTrue(server.wait_for_log("upload started: 'slow'"))
            # The one slot is taken: a second upload gets 503 at once.
            status, answer = server.upload("second", good)
            self.assertEqual(status, 503, answer)
            self.assertEqual(answer["error"]["code"], "busy")
            # 1 KiB a second (under 1 MiB/s once 2 s have passed): cut off with 408, the file gone.
            t0 = time.monotonic()
            status = 0
            import select
            try:
                for i in range(1, 20):
                    if select.select([slow], [], [], 0.5)[0]:
                        break  # the answer came
                    slow.sendall(good[1000 * i:1000 * i + 500])
            except OSError:
                pass
            status, body = read_answer(slow)
            slow.close()
            self.assertLess(time.monotonic() - t0, 9)
            self.assertIn(status, (408, 0), body)
            self.assertTrue(server.wait_for_log("the upload is too slow"))
            time.sleep(0.2)
            self.assertEqual(server.files(), [])
            self.assertEqual(server.upload("second", good)[0], 201)

    def test_wrong_upload_tokens_are_throttled(self):
        with UploadServer("--max-auth-failures", "3") as server:
            for i in range(3):
                self.assertEqual(server.upload(f"t{i}", b"x", token=f"guess{i}")[0], 401)
            status, answer = server.upload("t9", sphere_nrrd())
            self.assertEqual(status, 429, answer)
            self.assertEqual(server.files(), [])

    def test_hello_says_whether_uploads_are_taken(self):
        from common import RawWs
        with UploadServer(config={"max_upload_bytes": 123456}) as server:
            ws = RawWs(server.port, "/ws")
            _, payload = ws.recv()
            hello = json.loads(payload)
            self.assertEqual(hello["uploads"], {"enabled": True, "max_bytes": 123456})
            ws.sock.close()
        with Server() as server:
            ws = RawWs(server.port, "/ws")
            hello = json.loads(ws.recv()[1])
            self.assertEqual(hello["uploads"], {"enabled": False, "max_bytes": 0})
            ws.sock.close()


def zipped_text():
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("notes.txt", "nothing to see\n")
    return buf.getvalue()


if __name__ == "__main__":
    unittest.main()
