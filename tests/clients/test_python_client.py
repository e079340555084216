"""Tests of the Python reference client (proto/clients/python) and of the JSON schemas (proto/schema).

Offline tests need nothing running. Live tests start `$ISOWAVE_BIN serve` (default ./build/isowave) on
127.0.0.1 and skip, saying why, when the binary has no `serve` subcommand. Run from the repository root:

    /usr/bin/python3 -m unittest discover -s tests/clients -v
"""

import http.server
import io
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import unittest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "proto", "clients", "python"))
import isowave_client as ic  # noqa: E402

try:
    import numpy
except ImportError:
    numpy = None


def jpeg_bytes(width, height):
    """A minimal byte string with SOI, an APP0 segment, a baseline SOF0 of the given size and EOI."""
    app0 = b"\xff\xe0" + struct.pack(">H", 16) + b"JFIF\x00" + b"\x01\x01\x00\x00\x01\x00\x01\x00\x00"
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 11, 8, height, width, 1) + b"\x01\x11\x00"
    return b"\xff\xd8" + app0 + sof + b"\xff\xd9"


def frame_message(header, jpeg):
    h = json.dumps(header).encode()
    return struct.pack("<I", len(h)) + h + jpeg


# ---- a tiny JSON Schema checker (the subset proto/schema uses) ----

SCHEMA_DIR = os.path.join(ROOT, "proto", "schema")


def load_schema(rel):
    with open(os.path.join(SCHEMA_DIR, rel)) as f:
        return json.load(f)


def check(instance, schema, base, root, path="$"):
    """Returns a list of error strings. base: the schema file's folder (for relative $refs), root: its document."""
    errors = []
    if "$ref" in schema:
        ref = schema["$ref"]
        file_part, _, frag = ref.partition("#")
        doc, new_base = root, base
        if file_part:
            full = os.path.normpath(os.path.join(base, file_part))
            with open(full) as f:
                doc = json.load(f)
            new_base = os.path.dirname(full)
        target = doc
        for part in [p for p in frag.split("/") if p]:
            target = target[part]
        errors += check(instance, target, new_base, doc, path)
    t = schema.get("type")
    types = {"object": dict, "array": list, "string": str, "boolean": bool}
    if t == "integer":
        ok = isinstance(instance, (int, float)) and not isinstance(instance, bool) and float(instance).is_integer()
        if not ok:
            return errors + [f"{path}: not an integer"]
    elif t == "number":
        if not isinstance(instance, (int, float)) or isinstance(instance, bool):
            return errors + [f"{path}: not a number"]
    elif t in types and not isinstance(instance, types[t]):
        return errors + [f"{path}: not a {t}"]
    if "const" in schema and instance != schema["const"]:
        errors.append(f"{path}: not {schema['const']!r}")
    if "enum" in schema and instance not in schema["enum"]:
        errors.append(f"{path}: not one of {schema['enum']}")
    if isinstance(instance, (int, float)) and not isinstance(instance, bool):
        if "minimum" in schema and instance < schema["minimum"]:
            errors.append(f"{path}: below {schema['minimum']}")
        if "maximum" in schema and instance > schema["maximum"]:
            errors.append(f"{path}: above {schema['maximum']}")
        if "exclusiveMinimum" in schema and instance <= schema["exclusiveMinimum"]:
            errors.append(f"{path}: not above {schema['exclusiveMinimum']}")
        if "exclusiveMaximum" in schema and instance >= schema["exclusiveMaximum"]:
            errors.append(f"{path}: not below {schema['exclusiveMaximum']}")
    if isinstance(instance, str) and "pattern" in schema:
        import re
        if not re.search(schema["pattern"], instance):
            errors.append(f"{path}: does not match {schema['pattern']}")
    if "not" in schema and not check(instance, schema["not"], base, root, path):
        errors.append(f"{path}: matches a forbidden schema")
    if isinstance(instance, list):
        if "minItems" in schema and len(instance) < schema["minItems"]:
            errors.append(f"{path}: fewer than {schema['minItems']} items")
        if "maxItems" in schema and len(instance) > schema["maxItems"]:
            errors.append(f"{path}: more than {schema['maxItems']} items")
        if "items" in schema:
            for i, v in enumerate(instance):
                errors += check(v, schema["items"], base, root, f"{path}[{i}]")
    if isinstance(instance, dict):
        for k in schema.get("required", []):
            if k not in instance:
                errors.append(f"{path}: missing {k}")
        props = schema.get("properties", {})
        for k, v in instance.items():
            if k in props:
                errors += check(v, props[k], base, root, f"{path}.{k}")
            elif schema.get("additionalProperties") is False:
                errors.append(f"{path}: unexpected {k}")
    for sub in schema.get("allOf", []):
        errors += check(instance, sub, base, root, path)
    if "anyOf" in schema and all(check(instance, s, base, root, path) for s in schema["anyOf"]):
        errors.append(f"{path}: matches none of anyOf")
    if "if" in schema and not check(instance, schema["if"], base, root, path) and "then" in schema:
        errors += check(instance, schema["then"], base, root, path)
    return errors


def validate(instance, rel):
    full = os.path.join(SCHEMA_DIR, rel)
    return check(instance, load_schema(rel), os.path.dirname(full), load_schema(rel))


CAM = {"eye": [100, 100, 100], "target": [0, 0, 0]}


class SchemaTest(unittest.TestCase):
    def test_every_schema_is_versioned_draft_2020_12(self):
        for folder, _, files in os.walk(SCHEMA_DIR):
            for name in files:
                with open(os.path.join(folder, name)) as f:
                    s = json.load(f)
                self.assertEqual(s["$schema"], "https://json-schema.org/draft/2020-12/schema", name)
                self.assertIn("/v1/", s["$id"], name)

    def test_good_client_messages_pass(self):
        good = [
            ({"type": "render", "id": 7, "dataset": "foot", "camera": dict(CAM, up=[0, 0, 1], fovy=40),
              "iso": [{"value": 80, "color": [0.9, 0.8, 0.7], "opacity": 1.0}], "width": 800, "height": 600,
              "quality": "still", "jpeg_quality": 90, "level": "auto", "degree": 3}, "client/render.schema.json"),
            ({"type": "render", "camera": dict(CAM, projection="orthographic", height=3), "level": 2,
              "future": 1}, "client/render.schema.json"),
            ({"type": "pick", "id": 2, "x": 4, "y": 5}, "client/pick.schema.json"),
            ({"type": "hello"}, "client/hello.schema.json"),
            ({"type": "cancel", "id": 3}, "client/cancel.schema.json"),
            ({"dataset": "foot", "camera": CAM, "output": "depth"}, "http/render.schema.json"),
            ({"dataset": "foot", "camera": CAM, "x": 1, "y": 2}, "http/pick.schema.json"),
        ]
        for msg, rel in good:
            self.assertEqual(validate(msg, rel), [], (rel, msg))

    def test_bad_client_messages_fail_like_the_cpp_validation(self):
        # Each one is refused by iso::proto::parse_client_message too (tests/proto/parse_test.cpp).
        bad = [
            {"type": "render", "dataset": "foot"},                                   # camera missing
            {"type": "render", "camera": {"eye": [1, 2], "target": [0, 0, 0]}},      # eye of 2
            {"type": "render", "camera": CAM, "width": 0},
            {"type": "render", "camera": CAM, "width": 100000},
            {"type": "render", "camera": CAM, "level": 99},
            {"type": "render", "camera": CAM, "level": "coarse"},
            {"type": "render", "camera": CAM, "degree": 4},
            {"type": "render", "camera": CAM, "jpeg_quality": -5},
            {"type": "render", "camera": CAM, "dataset": "../etc"},
            {"type": "render", "camera": CAM, "dataset": "a..b"},
            {"type": "render", "camera": CAM, "iso": [{"value": i} for i in range(5)]},
            {"type": "render", "camera": CAM, "iso": [{"value": 1, "opacity": 2}]},
            {"type": "render", "camera": CAM, "output": "depth"},
            {"type": "render", "camera": dict(CAM, projection="orthographic")},     # no height
            {"type": "render", "camera": CAM, "id": -1},
        ]
        for msg in bad:
            self.assertNotEqual(validate(msg, "client/render.schema.json"), [], msg)
        self.assertNotEqual(validate({"camera": CAM}, "http/render.schema.json"), [])  # dataset required over HTTP

    def test_looking_inside_fields_like_the_cpp_validation(self):
        # The same cases as ProtoParseLookInside in tests/proto/parse_test.cpp, where a schema can say them.
        good = [{"clip": [{"normal": [0, 3, 4], "offset": -2.5}, {"axis": "-x", "position": 3, "cap": False}]},
                {"crop": {"min": [0, 0, 0], "max": [1, 1, 1], "cap": False}, "inside": "below"},
                {"color_by": "mean_curvature", "colormap": "gray", "color_range": [-0.5, 0.5]},
                {"clip": [{"axis": "z", "position": 1}] * 6}]
        for fields in good:
            self.assertEqual(validate(dict({"type": "render", "camera": CAM}, **fields), "client/render.schema.json"),
                             [], fields)
            self.assertEqual(validate(dict({"dataset": "foot", "camera": CAM, "x": 1, "y": 2}, **fields),
                                      "http/pick.schema.json"), [], fields)
        bad = [{"clip": [{"normal": [0, 0, 1], "ofset": 3}]},                       # misspelt key
               {"clip": [{"normal": [0, 0, 1], "offset": 3, "capp": False}]},        # one beside a full plane
               {"clip": [{"normal": [0, 0, 1], "offset": 3, "axis": "x", "position": 1}]},  # both forms
               {"clip": [{"normal": [0, 0, 1]}]},                                    # offset missing
               {"clip": [{"axis": "w", "position": 1}]},
               {"clip": [{"axis": "z", "position": 1}] * 7},
               {"crop": {"min": [0, 0, 0]}},
               {"crop": {"min": [0, 0, 0], "max": [1, 1, 1], "mx": 1}},
               {"inside": "sideways"}, {"color_by": "normal"}, {"colormap": "jet"}, {"color_range": [1]}]
        for fields in bad:
            self.assertNotEqual(validate(dict({"type": "render", "camera": CAM}, **fields),
                                         "client/render.schema.json"), [], fields)
        legend = {"by": "value", "colormap": "viridis", "range": [0, 1], "caps": True, "cap_colormap": "grey",
                  "cap_range": [0, 1]}
        header = {"type": "frame", "id": 1, "dataset": "d", "width": 1, "height": 1, "request_width": 1,
                  "request_height": 1, "ratio": 1, "quality": "still", "degree": 3, "level": 0, "level_min": 0,
                  "level_max": 0, "render_ms": 1, "encode_ms": 1, "queue_ms": 0, "hit_pixels": 0, "bytes": 0,
                  "jpeg_quality": 90}
        self.assertEqual(validate(dict(header, legend=legend), "server/frame.schema.json"), [])
        self.assertNotEqual(validate(dict(header, legend=dict(legend, by="normal")), "server/frame.schema.json"), [])
        cap_hit = {"type": "pick", "id": 1, "hit": True, "world": [0, 0, 0], "voxel": [0, 0, 0], "value": 1,
                   "normal": [0, 0, 1], "surface": -1, "depth": 1, "level": 0, "cap": True}
        self.assertEqual(validate(cap_hit, "server/pick.schema.json"), [])
        self.assertNotEqual(validate({k: v for k, v in cap_hit.items() if k != "cap"}, "server/pick.schema.json"), [])

    def test_lod_fields_like_the_cpp_validation(self):
        # ProtoParse's lod_pixels rows (tests/proto/parse_test.cpp), and the frame header's lod.
        for good in (0.5, 2, 64, 1e-6, "fastest"):
            self.assertEqual(validate({"type": "render", "camera": CAM, "lod_pixels": good}, "client/render.schema.json"),
                             [], good)
        for bad in (0, -0.5, 64.5, "fast", "Fastest", None, True, [0.5]):
            self.assertNotEqual(validate({"type": "render", "camera": CAM, "lod_pixels": bad},
                                         "client/render.schema.json"), [], bad)
        header = {"type": "frame", "id": 1, "dataset": "d", "width": 1, "height": 1, "request_width": 1,
                  "request_height": 1, "ratio": 1, "quality": "still", "degree": 3, "level": 0, "level_min": 0,
                  "level_max": 0, "render_ms": 1, "encode_ms": 1, "queue_ms": 0, "hit_pixels": 3, "bytes": 0,
                  "jpeg_quality": 90}
        for lod in ({"max_px": 0.37, "p99_px": 0.25, "levels": [2, 1], "bounded": True},
                    {"max_px": None, "p99_px": None, "levels": [0, 3], "bounded": False}):
            self.assertEqual(validate(dict(header, lod=lod), "server/frame.schema.json"), [], lod)
        for lod in ({"max_px": 0.37, "p99_px": 0.25, "levels": [2, 1]},                      # bounded missing
                    {"max_px": "0.3", "p99_px": 0.25, "levels": [2, 1], "bounded": True},
                    {"max_px": 0, "p99_px": 0, "levels": [-1], "bounded": True},
                    {"max_px": 0, "p99_px": 0, "levels": [], "bounded": True, "budget": 1}):  # an unknown key
            self.assertNotEqual(validate(dict(header, lod=lod), "server/frame.schema.json"), [], lod)

    def test_server_message_samples(self):
        self.assertEqual(validate({"type": "error", "id": 7, "code": "bad_request", "message": "m", "field": "camera"},
                                  "server/error.schema.json"), [])
        self.assertNotEqual(validate({"type": "error", "code": "nope", "message": "m"}, "server/error.schema.json"), [])
        self.assertEqual(validate({"error": {"code": "busy", "message": "m"}}, "http/error.schema.json"), [])
        self.assertNotEqual(validate({"type": "pick", "id": 1, "hit": True}, "server/pick.schema.json"), [])
        self.assertEqual(validate({"type": "pick", "id": 1, "hit": False}, "server/pick.schema.json"), [])


# ---- offline client tests ----

class Canned(http.server.BaseHTTPRequestHandler):
    """Answers from the server's `routes` table: path -> (status, content type, body bytes, extra headers)."""

    def _answer(self):
        length = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(length) if length else b""
        self.server.seen.append((self.command, self.path, dict(self.headers), body))
        status, ctype, payload, extra = self.server.routes.get(self.path.split("?")[0],
                                                                (404, "text/plain", b"no route", {}))
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(payload)))
        for k, v in extra.items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(payload)

    do_GET = do_POST = _answer

    def log_message(self, *args):
        pass


class OfflineTest(unittest.TestCase):
    def setUp(self):
        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Canned)
        self.server.routes, self.server.seen = {}, []
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()
        self.client = ic.Client(f"http://127.0.0.1:{self.server.server_address[1]}", token="s3cret")

    def tearDown(self):
        self.server.shutdown()
        self.server.server_close()

    def route(self, path, status, ctype, payload, **headers):
        self.server.routes[path] = (status, ctype, payload, headers)

    def test_error_body_maps_to_isowave_error(self):
        body = json.dumps({"error": {"code": "bad_request", "message": "eye and target coincide",
                                     "field": "camera"}}).encode()
        self.route("/api/render", 400, "application/json", body)
        with self.assertRaises(ic.IsowaveError) as cm:
            self.client.render("foot", CAM, 80, 64, 48)
        e = cm.exception
        self.assertEqual((e.code, e.field, e.status), ("bad_request", "camera", 400))
        self.assertIn("coincide", e.message)
        method, path, headers, sent = self.server.seen[-1]
        self.assertEqual((method, path), ("POST", "/api/render?dataset=foot"), "the URL names the dataset for a proxy")
        self.assertEqual(headers.get("Authorization"), "Bearer s3cret")
        req = json.loads(sent)
        self.assertEqual(req["iso"], [{"value": 80.0}])
        self.assertEqual((req["width"], req["height"], req["dataset"]), (64, 48, "foot"))

    def test_non_json_error_body(self):
        self.route("/api/datasets", 502, "text/html", b"<html>bad gateway</html>")
        with self.assertRaises(ic.IsowaveError) as cm:
            self.client.datasets()
        self.assertEqual((cm.exception.code, cm.exception.status), ("http_error", 502))

    def test_unauthorized(self):
        self.route("/api/datasets", 401, "application/json",
                   b'{"error":{"code":"unauthorized","message":"token required"}}')
        with self.assertRaises(ic.IsowaveError) as cm:
            self.client.datasets()
        self.assertEqual((cm.exception.code, cm.exception.field, cm.exception.status), ("unauthorized", None, 401))

    def run_cli(self, *argv):
        """The client's command line against the canned server: (exit status, stderr)."""
        import contextlib
        import io as _io
        err = _io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(_io.StringIO()):
            try:
                rc = ic.main(["--url", f"http://127.0.0.1:{self.server.server_address[1]}", *argv])
            except SystemExit as e:
                rc = e.code
        return rc, err.getvalue()

    def test_cli_mistakes_are_named_before_any_request(self):
        rc, err = self.run_cli("render", "foot", "--level", "fine", "--out", "/tmp/x.jpg")
        self.assertEqual(rc, 2)
        self.assertIn("'fine' is not 'auto' or a level number", err)
        rc, err = self.run_cli("render", "foot", "--iso", "60:1,0.8", "--out", "/tmp/x.jpg")
        self.assertEqual(rc, 2)
        self.assertIn("V[:r,g,b[:opacity]]", err)
        rc, err = self.run_cli("render", "foot", "--out", "/no/such/folder/x.jpg")
        self.assertEqual(rc, 2)
        self.assertIn("does not exist", err)
        self.assertEqual(self.server.seen, [], "a request went out before the mistakes were found")

    def test_cli_iso_takes_colour_and_opacity_as_the_isowave_cli(self):
        self.assertEqual(ic._iso("60"), {"value": 60.0})
        self.assertEqual(ic._iso("60:1,0.8,0.6:0.4"), {"value": 60.0, "color": [1.0, 0.8, 0.6], "opacity": 0.4})
        self.route("/api/render", 200, "image/jpeg", jpeg_bytes(64, 48))
        with tempfile.TemporaryDirectory() as d:
            rc, err = self.run_cli("render", "foot", "--eye", "1,2,3", "--target", "0,0,0", "--size", "64x48",
                                   "--iso", "60:1,0.8,0.6:0.4", "--iso", "90", "--level", "2",
                                   "--out", os.path.join(d, "x.jpg"))
        self.assertEqual(rc, 0, err)
        sent = json.loads(self.server.seen[-1][3])
        self.assertEqual(sent["iso"], [{"value": 60.0, "color": [1.0, 0.8, 0.6], "opacity": 0.4}, {"value": 90.0}])
        self.assertEqual(sent["level"], 2)

    def test_cli_401_names_the_token_flag(self):
        self.route("/api/datasets", 401, "application/json",
                   b'{"error":{"code":"unauthorized","message":"a token is needed"}}')
        rc, err = self.run_cli("datasets")
        self.assertEqual(rc, 1)
        self.assertIn("--token", err)

    def test_render_jpeg_and_headers(self):
        self.route("/api/render", 200, "image/jpeg", jpeg_bytes(64, 48), **{"X-Isowave-Render-Ms": "3.5"})
        data = self.client.render("foot", CAM, None, 64, 48, level=1)
        self.assertEqual(ic.jpeg_size(data), (64, 48))
        self.assertEqual(self.client.last_headers["x-isowave-render-ms"], "3.5")
        self.assertNotIn("iso", json.loads(self.server.seen[-1][3]))
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "x.jpg")
            self.client.render_to_file(path, "foot", CAM, 80, 64, 48)
            with open(path, "rb") as f:
                self.assertEqual(f.read(), data)
        self.route("/api/render", 200, "text/plain", b"hello")
        with self.assertRaises(ic.IsowaveError):
            self.client.render("foot", CAM, 80, 64, 48)

    @unittest.skipIf(numpy is None, "numpy is not installed (use /usr/bin/python3 with python3-numpy)")
    def test_depth_npy(self):
        depth = numpy.full((3, 4), numpy.inf, dtype=numpy.float32)
        depth[1, 2] = 12.5
        buf = io.BytesIO()
        numpy.save(buf, depth)
        self.route("/api/render", 200, "application/x-npy", buf.getvalue())
        got = self.client.depth("foot", CAM, 80, 4, 3)
        self.assertEqual(got.shape, (3, 4))
        self.assertEqual(got.dtype, numpy.float32)
        self.assertEqual(got[1, 2], 12.5)
        self.assertTrue(numpy.isinf(got[0, 0]))
        self.assertEqual(json.loads(self.server.seen[-1][3])["output"], "depth")

    def test_datasets_pick_health_and_default_camera(self):
        info = {"name": "foot", "dims": [65, 33, 17], "spacing": [1, 2, 1], "extent": [64, 64, 16]}
        self.route("/api/datasets", 200, "application/json", json.dumps({"datasets": [info]}).encode())
        self.route("/api/pick", 200, "application/json", b'{"type":"pick","id":0,"hit":false}')
        self.route("/api/health", 200, "application/json", b'{"status":"ok","protocol":1}')
        self.assertEqual(self.client.datasets()[0]["name"], "foot")
        cam = self.client.default_camera("foot")
        self.assertEqual(cam["target"], [32.0, 32.0, 8.0])
        self.assertGreater(cam["eye"][2], cam["target"][2])
        self.assertEqual(self.client.pick("foot", CAM, 80, 64, 48)["hit"], False)
        sent = json.loads(self.server.seen[-1][3])
        self.assertEqual((sent["x"], sent["y"]), (32, 24))
        self.assertEqual(self.client.health()["status"], "ok")
        with self.assertRaises(ic.IsowaveError) as cm:
            self.client.dataset("nope")
        self.assertEqual(cm.exception.code, "unknown_dataset")

    def test_unreachable_server(self):
        import socket
        with socket.socket() as sock:  # a port that nothing listens on once closed
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
        with self.assertRaises(ic.IsowaveError) as cm:
            ic.Client(f"http://127.0.0.1:{port}", timeout=5).health()
        self.assertEqual(cm.exception.code, "unreachable")

    def test_unpack_frame(self):
        header = {"type": "frame", "id": 7, "width": 64, "height": 48}
        jpeg = jpeg_bytes(64, 48)
        h, j = ic.unpack_frame(frame_message(header, jpeg))
        self.assertEqual(h, header)
        self.assertEqual(j, jpeg)
        msg = frame_message(header, jpeg)
        for bad in (msg[:3], msg[:10], struct.pack("<I", 0) + msg[4:], struct.pack("<I", 1 << 30) + msg[4:],
                    frame_message({"type": "error"}, b"")):
            with self.assertRaises(ic.IsowaveError):
                ic.unpack_frame(bad)
        # The length is little-endian: a header of 300+ bytes uses the second byte.
        big = dict(header, dataset="d" * 300)
        self.assertEqual(ic.unpack_frame(frame_message(big, b"xy")), (big, b"xy"))

    def test_jpeg_size_and_iso(self):
        self.assertEqual(ic.jpeg_size(jpeg_bytes(801, 7)), (801, 7))
        with self.assertRaises(ValueError):
            ic.jpeg_size(b"\x89PNG....")
        self.assertEqual(ic.normalize_iso([1, {"value": 2, "opacity": 0.5}]),
                         [{"value": 1.0}, {"value": 2, "opacity": 0.5}])
        self.assertIsNone(ic.normalize_iso(None))

    def test_look_inside_fields(self):
        self.assertEqual(ic.look_inside(), {})
        f = ic.look_inside(clip=[("x", 4), ("-z", 1, False), (0, 1, 1, 2.5), (1, 0, 0, 3, False),
                                 {"axis": "y", "position": 2}],
                           crop=([0, 0, 0], [1, 2, 3], False), inside="below", color_by="value", colormap="grey",
                           color_range=(0, 1))
        self.assertEqual(f["clip"], [{"axis": "x", "position": 4.0}, {"axis": "-z", "position": 1.0, "cap": False},
                                     {"normal": [0.0, 1.0, 1.0], "offset": 2.5},
                                     {"normal": [1.0, 0.0, 0.0], "offset": 3.0, "cap": False},
                                     {"axis": "y", "position": 2}])
        self.assertEqual(f["crop"], {"min": [0.0, 0.0, 0.0], "max": [1.0, 2.0, 3.0], "cap": False})
        self.assertEqual((f["inside"], f["color_by"], f["colormap"], f["color_range"]), ("below", "value", "grey", [0.0, 1.0]))
        for bad in ([("x",)], [(1, 0, 3)], [(1, 0, 0, 3, True, 1)]):
            with self.assertRaises(ValueError):
                ic.look_inside(clip=bad)
        with self.assertRaises(ValueError):
            ic.look_inside(crop=([0, 0, 0],))
        # The second dataset is passed through as a name (the server resolves it); absent, it is left out.
        self.assertEqual(ic.look_inside(color_by="second_dataset", second_dataset="dose"),
                         {"color_by": "second_dataset", "second_dataset": "dose"})
        self.assertNotIn("second_dataset", ic.look_inside(color_by="value"))

    def test_lod_pixels_and_the_lod_header(self):
        self.assertEqual(ic.lod_fields(), {})
        self.assertEqual(ic.lod_fields(2), {"lod_pixels": 2})
        self.assertEqual(ic.lod_fields("fastest"), {"lod_pixels": "fastest"})
        self.assertEqual(ic.lod_fields(float("inf")), {"lod_pixels": "fastest"}, "JSON has no infinity")
        self.assertEqual(ic.lod_fields("slow"), {"lod_pixels": "slow"}, "the server judges, naming the field")
        lod = {"max_px": 0.37, "p99_px": 0.25, "levels": [10, 2], "bounded": True}
        self.route("/api/render", 200, "image/jpeg", jpeg_bytes(64, 48), **{"X-Isowave-Lod": json.dumps(lod)})
        self.client.render("foot", CAM, None, 64, 48, lod_pixels=float("inf"))
        self.assertEqual(json.loads(self.server.seen[-1][3])["lod_pixels"], "fastest")
        self.assertEqual(self.client.last_lod, lod)
        self.route("/api/pick", 200, "application/json", b'{"type":"pick","id":0,"hit":false}')
        self.client.pick("foot", CAM, None, 64, 48, lod_pixels=0.5)
        self.assertEqual(json.loads(self.server.seen[-1][3])["lod_pixels"], 0.5)
        self.route("/api/render", 200, "image/jpeg", jpeg_bytes(64, 48))
        self.client.render("foot", CAM, None, 64, 48)
        self.assertNotIn("lod_pixels", json.loads(self.server.seen[-1][3]), "left out: the server's default")
        self.assertIsNone(self.client.last_lod)


def _have_websockets():
    try:
        ic._import_websockets()
        return True
    except ImportError:
        return False


@unittest.skipUnless(_have_websockets(), "the websockets package is not installed (python3-websockets)")
class FakeWsTest(unittest.TestCase):
    """ws_session against a fake WebSocket server on 127.0.0.1 that answers the way protocol.md says."""

    def setUp(self):
        import asyncio
        import websockets
        self.received = []
        ready = threading.Event()

        async def handler(ws, *_):
            await ws.send(json.dumps({"type": "hello", "id": 0, "protocol": 1}))
            async for text in ws:
                m = json.loads(text)
                self.received.append(m)
                if m["type"] == "render" and m["camera"]["eye"] == m["camera"]["target"]:
                    await ws.send(json.dumps({"type": "error", "id": m["id"], "code": "bad_request",
                                              "field": "camera", "message": "eye and target coincide"}))
                elif m["type"] == "render":
                    # An old frame first (must be skipped), then the interactive frame, then the still.
                    await ws.send(frame_message({"type": "frame", "id": m["id"] - 1, "width": 1, "height": 1}, b""))
                    for q, scale in (("interactive", 2), ("still", 1)):
                        w, h = m["width"] // scale, m["height"] // scale
                        await ws.send(frame_message({"type": "frame", "id": m["id"], "width": w, "height": h,
                                                     "quality": q}, jpeg_bytes(w, h)))
                elif m["type"] == "stats":
                    await ws.send(json.dumps({"type": "stats", "id": m["id"], "frames": 2}))

        def run():
            self.loop = asyncio.new_event_loop()
            asyncio.set_event_loop(self.loop)
            self.server = self.loop.run_until_complete(websockets.serve(handler, "127.0.0.1", 0))
            self.port = self.server.sockets[0].getsockname()[1]
            ready.set()
            self.loop.run_forever()

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        self.assertTrue(ready.wait(10))

    def tearDown(self):
        async def stop():
            self.server.close()
            await self.server.wait_closed()
        import asyncio
        asyncio.run_coroutine_threadsafe(stop(), self.loop).result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)

    def test_session(self):
        c = ic.Client(f"http://127.0.0.1:{self.port}", token="t")
        with c.ws_session("foot", timeout=10) as s:
            self.assertIn("dataset=foot", s.ws_url)
            self.assertIn("token=t", s.ws_url)
            header, jpeg = s.render(camera=CAM, iso=80, width=64, height=48, quality="interactive")
            self.assertEqual((header["quality"], header["id"]), ("interactive", 1))
            self.assertEqual(ic.jpeg_size(jpeg), (32, 24))
            header, jpeg = s.next_frame()
            self.assertEqual((header["quality"], ic.jpeg_size(jpeg)), ("still", (64, 48)))
            self.assertEqual(s.hello["protocol"], 1)
            with self.assertRaises(ic.IsowaveError) as cm:
                s.render(camera={"eye": [1, 1, 1], "target": [1, 1, 1]})
            self.assertEqual((cm.exception.code, cm.exception.field), ("bad_request", "camera"))
            self.assertEqual(s.stats()["frames"], 2)
        self.assertEqual([m["id"] for m in self.received], [1, 2, 3])  # ids increase
        self.assertEqual(self.received[0]["iso"], [{"value": 80.0}])


# ---- live tests against `isowave serve` ----

ISOWAVE_BIN = os.environ.get("ISOWAVE_BIN", os.path.join(ROOT, "build", "isowave"))


def _serve_available():
    if not os.path.exists(ISOWAVE_BIN):
        return f"{ISOWAVE_BIN} does not exist (set ISOWAVE_BIN)"
    try:
        r = subprocess.run([ISOWAVE_BIN, "serve", "--help"], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"{ISOWAVE_BIN} serve --help failed: {e}"
    if r.returncode != 0 or b"--port-file" not in r.stdout + r.stderr:
        return f"{ISOWAVE_BIN} has no `serve` subcommand with --port-file yet"
    return None


SERVE_MISSING = _serve_available()


@unittest.skipIf(SERVE_MISSING, f"live tests skipped: {SERVE_MISSING}")
class LiveTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        port_file = os.path.join(self.tmp.name, "port")
        self.log = open(os.path.join(self.tmp.name, "server.log"), "w+")
        self.proc = subprocess.Popen([ISOWAVE_BIN, "serve", "--listen", "127.0.0.1:0", "--port-file", port_file,
                                      "--dataset", "sphere=synth:sphere:48"], stdout=self.log, stderr=self.log)
        self.addCleanup(self._stop)
        deadline = time.monotonic() + 60
        port = None
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self.fail(f"server exited with {self.proc.returncode}: {self._log_text()}")
            try:
                with open(port_file) as f:
                    text = f.read().strip()
                if text:
                    port = int(text)
                    break
            except (OSError, ValueError):
                pass
            time.sleep(0.05)
        self.assertIsNotNone(port, "the server wrote no port file within 60 s")
        self.client = ic.Client(f"http://127.0.0.1:{port}")
        self.info = self.client.dataset("sphere")
        self.camera = ic.orbit_camera(self.info)

    def _log_text(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read()[-2000:]

    def _stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.log.close()
        self.tmp.cleanup()

    def _restart(self, *extra):
        """Stops the server at once (SIGINT: 1001 to its sessions) and starts another on the same port."""
        port = int(self.client.url.rsplit(":", 1)[1])
        self.proc.send_signal(signal.SIGINT)
        self.proc.wait(10)
        self.proc = subprocess.Popen([ISOWAVE_BIN, "serve", "--listen", f"127.0.0.1:{port}",
                                      "--dataset", "sphere=synth:sphere:48", *extra], stdout=self.log, stderr=self.log)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1):
                    return
            except OSError:
                time.sleep(0.05)
        self.fail(f"the restarted server did not listen: {self._log_text()}")

    def test_ws_session_reconnects_restores_its_view_and_stops_at_a_refusal(self):
        with self.client.ws_session("sphere", timeout=30, reconnect_for=20) as s:
            first, _ = s.render(camera=self.camera, iso=300, width=64, height=48)
            self._restart()
            # The next request finds the connection closed, reconnects, and is answered by the new server.
            again, jpeg = s.render(camera=self.camera, iso=300, width=64, height=48)
            self.assertEqual(jpeg[:2], b"\xff\xd8")
            self.assertEqual(s.reconnects, 1)
            self.assertEqual(s.last_close[0], 1001)
            self.assertEqual(again["width"], first["width"])
            # A server that refuses the session (now it needs a token) ends the retries at once, not after 20 s.
            self._restart("--token", "secret")
            t = time.monotonic()
            with self.assertRaises(ic.IsowaveError) as refused:
                s.render(camera=self.camera, iso=300, width=64, height=48)
            self.assertEqual((refused.exception.code, refused.exception.status), ("refused", 401))
            self.assertLess(time.monotonic() - t, 5.0)

    def test_datasets_lists_sphere(self):
        names = [d["name"] for d in self.client.datasets()]
        self.assertIn("sphere", names)
        self.assertEqual(self.info["dims"], [48, 48, 48])
        self.assertEqual(self.client.health()["status"], "ok")

    def test_render_is_a_jpeg_of_the_requested_size(self):
        data = self.client.render("sphere", self.camera, None, 160, 120)
        self.assertEqual(ic.jpeg_size(data), (160, 120))

    @unittest.skipIf(numpy is None, "numpy is not installed")
    def test_depth_is_finite_where_the_sphere_is(self):
        d = self.client.depth("sphere", self.camera, None, 64, 48)
        self.assertEqual(d.shape, (48, 64))
        self.assertEqual(d.dtype, numpy.float32)
        self.assertTrue(numpy.isfinite(d[24, 32]), "the centre pixel looks at the sphere")
        self.assertTrue(numpy.isinf(d[0, 0]), "the corner pixel misses it")
        dist = numpy.linalg.norm(numpy.subtract(self.camera["eye"], self.camera["target"]))
        self.assertLess(d[24, 32], dist)

    def test_pick_at_the_centre_hits_the_isovalue(self):
        iso = self.info["suggested_isovalue"]
        p = self.client.pick("sphere", self.camera, iso, 64, 48, 32, 24)
        self.assertTrue(p["hit"], p)
        span = self.info["value_range"][1] - self.info["value_range"][0]
        self.assertLess(abs(p["value"] - iso), 1e-3 * span + 1e-6, p)

    def test_bad_camera_raises(self):
        with self.assertRaises(ic.IsowaveError) as cm:
            self.client.render("sphere", {"eye": [1, 1, 1], "target": [1, 1, 1]}, None, 64, 48)
        e = cm.exception
        self.assertEqual((e.code, e.field, e.status), ("bad_request", "camera", 400))

    def test_turntable_writes_n_files(self):
        out = os.path.join(self.tmp.name, "turn")
        r = subprocess.run([sys.executable, os.path.join(ROOT, "proto", "clients", "python", "turntable.py"),
                            "sphere", "--frames", "3", "--out", out, "--url", self.client.url, "--size", "64x48"],
                           capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        files = sorted(os.listdir(out))
        self.assertEqual(files, ["frame_0000.jpg", "frame_0001.jpg", "frame_0002.jpg"])
        with open(os.path.join(out, files[1]), "rb") as f:
            self.assertEqual(ic.jpeg_size(f.read()), (64, 48))
        self.assertEqual(r.stdout.count("frame "), 3)


if __name__ == "__main__":
    unittest.main()
