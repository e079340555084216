#!/usr/bin/env python3
"""Reference client of the isowave protocol (proto/protocol.md, version 1).

HTTP uses only the standard library (urllib). ``depth()`` needs numpy (imported there only). The WebSocket
session needs the ``websockets`` package (Debian: python3-websockets), imported when a session is opened.

    from isowave_client import Client
    c = Client("http://127.0.0.1:8080")
    info = c.dataset("foot")
    jpeg = c.render("foot", c.default_camera(info), iso=80, width=800, height=600)
    with c.ws_session("foot") as s:
        header, jpeg = s.render(camera=c.default_camera(info), quality="interactive")

CLI: ``python3 isowave_client.py --url http://127.0.0.1:8080 render foot --out x.jpg`` (also ``datasets``,
``health``, ``depth``, ``pick``).
"""

import argparse
import io
import json
import math
import os
import random
import struct
import sys
import time
import urllib.error
import urllib.parse
import urllib.request

PROTOCOL_VERSION = 1


class IsowaveError(Exception):
    """An error answered by the server (protocol.md "Errors"), or a client-side protocol failure."""

    def __init__(self, code, message, field=None, status=None):
        super().__init__(f"{code}: {message}" + (f" (field {field})" if field else ""))
        self.code = code
        self.message = message
        self.field = field
        self.status = status


# ---- Pure helpers (no network) ----

def normalize_iso(iso):
    """None -> None (the dataset's suggested isovalue); 80 -> [{"value": 80}]; a dict or a list of numbers/dicts."""
    if iso is None:
        return None
    if isinstance(iso, (int, float)):
        return [{"value": float(iso)}]
    if isinstance(iso, dict):
        return [iso]
    return [{"value": float(s)} if isinstance(s, (int, float)) else dict(s) for s in iso]


def unpack_frame(message):
    """A binary frame message -> (header dict, JPEG bytes): 4-byte little-endian length N, N bytes of JSON."""
    data = bytes(message)
    if len(data) < 4:
        raise IsowaveError("bad_request", f"frame message of {len(data)} bytes has no 4-byte length")
    (n,) = struct.unpack("<I", data[:4])
    if n == 0 or n > len(data) - 4:
        raise IsowaveError("bad_request", f"frame header length {n} does not fit the {len(data)}-byte message")
    try:
        header = json.loads(data[4:4 + n].decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise IsowaveError("bad_request", f"frame header is not JSON: {e}") from None
    if not isinstance(header, dict) or header.get("type") != "frame":
        raise IsowaveError("bad_request", "frame header is not a frame object")
    return header, data[4 + n:]


def parse_npy(data):
    """The bytes of a .npy file -> numpy.ndarray (the depth map: float32 (H, W), +inf where nothing was hit)."""
    import numpy  # only here: the rest of the client needs no numpy
    return numpy.load(io.BytesIO(data), allow_pickle=False)


def jpeg_size(data):
    """(width, height) from a JPEG's SOF marker; raises ValueError when there is none."""
    if data[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG (no SOI marker)")
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            raise ValueError(f"bad JPEG marker at byte {i}")
        marker = data[i + 1]
        if marker == 0xFF:
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2:i + 4])
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return w, h
        i += 2 + length
    raise ValueError("no SOF marker in the JPEG")


def dataset_centre(info):
    """The centre of a dataset's world box [0, (dims - 1) * spacing] (CONVENTIONS §1)."""
    extent = info.get("extent") or [(d - 1) * s for d, s in zip(info["dims"], info["spacing"])]
    return [e / 2.0 for e in extent], extent


def orbit_camera(info, azimuth_deg=45.0, elevation_deg=25.0, fovy=40.0, distance_scale=1.0):
    """A camera looking at the dataset's centre from (azimuth, elevation), z up, far enough to see all of it."""
    centre, extent = dataset_centre(info)
    radius = 0.5 * math.sqrt(sum(e * e for e in extent)) or 1.0
    dist = distance_scale * radius / math.sin(math.radians(fovy) / 2.0) * 1.05
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    eye = [centre[0] + dist * math.cos(el) * math.cos(az), centre[1] + dist * math.cos(el) * math.sin(az),
           centre[2] + dist * math.sin(el)]
    return {"eye": eye, "target": centre, "up": [0, 0, 1], "fovy": fovy}


def _clip_plane(plane):
    """One clip plane in the protocol's form. A dict is sent as it is ({"normal": [x, y, z], "offset": d} or
    {"axis": "x", "position": p}, each with an optional "cap"); ("x", p) or ("-x", p, cap) is the axis form
    ("x" keeps x <= p, "-x" keeps x >= p); (nx, ny, nz, d) or (nx, ny, nz, d, cap) the plane n.x <= d."""
    if isinstance(plane, dict):
        return dict(plane)
    plane = list(plane)
    if plane and isinstance(plane[0], str):
        if len(plane) not in (2, 3):
            raise ValueError(f"an axis clip plane is (axis, position[, cap]), not {plane!r}")
        out, cap = {"axis": plane[0], "position": float(plane[1])}, plane[2:]
    else:
        if len(plane) not in (4, 5):
            raise ValueError(f"a clip plane is (nx, ny, nz, offset[, cap]), not {plane!r}")
        out, cap = {"normal": [float(v) for v in plane[:3]], "offset": float(plane[3])}, plane[4:]
    if cap:
        out["cap"] = bool(cap[0])
    return out


def look_inside(clip=None, crop=None, inside=None, color_by=None, colormap=None, color_range=None,
                second_dataset=None):
    """The render fields that look inside a volume (protocol.md "Looking inside"), for a request body; None
    leaves a field out (the server's default).

    clip: up to 6 planes, each as _clip_plane() takes it: [("x", 40), ("-z", 10, False), (0, 1, 1, 25)].
    crop: {"min": [x, y, z], "max": [x, y, z], "cap": True} or (min, max[, cap]), world units.
    inside: "above" (the solid is where the field exceeds the isovalue: CT, MR) or "below".
    color_by: "fixed", "value", "mean_curvature", "gaussian_curvature" (curvature needs degree 2 or 3) or
    "second_dataset" (needs second_dataset).
    colormap: "viridis", "grey" or "coolwarm" (default: coolwarm for curvature, viridis otherwise).
    color_range: (low, high), low < high (default: the dataset's value range, the second dataset's for
    "second_dataset", or +-1/(4 * finest spacing) for mean curvature and its square for Gaussian curvature).
    second_dataset: the name of a served dataset on the same grid (dims and spacing) as the request's, e.g. a dose
    or PET volume over a CT: sampled at level 0 at each hit, it colours surfaces and caps with color_by
    "second_dataset", and a pick of such a request reports it as "second_value" (with any color_by). A grid that
    differs, or an unknown name, is an IsowaveError whose field is "second_dataset".
    """
    fields = {}
    if clip is not None:
        fields["clip"] = [_clip_plane(p) for p in clip]
    if crop is not None:
        if isinstance(crop, dict):
            fields["crop"] = dict(crop)
        else:
            crop = list(crop)
            if len(crop) not in (2, 3):
                raise ValueError(f"crop is (min, max[, cap]) or a dict, not {crop!r}")
            fields["crop"] = {"min": [float(v) for v in crop[0]], "max": [float(v) for v in crop[1]]}
            if len(crop) == 3:
                fields["crop"]["cap"] = bool(crop[2])
    if inside is not None:
        fields["inside"] = inside
    if color_by is not None:
        fields["color_by"] = color_by
    if colormap is not None:
        fields["colormap"] = colormap
    if color_range is not None:
        lo, hi = color_range
        fields["color_range"] = [float(lo), float(hi)]
    if second_dataset is not None:
        fields["second_dataset"] = second_dataset
    return fields


def lod_fields(lod_pixels=None):
    """The auto level's error budget as a render field (protocol.md "Level of detail"): lod_pixels a number of
    pixels in (0, 64], or "fastest" (also float("inf")) for no error bound; None leaves it out (the server's 0.5).
    It applies to level "auto" only. Every frame's header reports what it got as "lod": {"max_px", "p99_px",
    "levels", "bounded"} (max_px/p99_px None when bounded is False); over HTTP see Client.last_lod."""
    if lod_pixels is None:
        return {}
    # JSON has no infinity; anything else goes as it is, for the server to judge (bad_request naming lod_pixels).
    if isinstance(lod_pixels, float) and lod_pixels == math.inf:
        return {"lod_pixels": "fastest"}
    return {"lod_pixels": lod_pixels}


def _error_from_body(status, body):
    try:
        e = json.loads(body.decode("utf-8"))["error"]
        return IsowaveError(e["code"], e.get("message", ""), e.get("field"), status)
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        text = body[:200].decode("utf-8", "replace")
        return IsowaveError("http_error", f"HTTP {status}: {text}", None, status)


# ---- HTTP ----

class Client:
    """The HTTP API (GET /api/datasets, POST /api/render, POST /api/pick, GET /api/health)."""

    def __init__(self, url="http://127.0.0.1:8080", token=None, timeout=60.0, ssl_context=None):
        """ssl_context: an ssl.SSLContext for https:// and wss:// (e.g. one trusting a proxy's own CA)."""
        self.url = url.rstrip("/")
        self.token = token
        self.timeout = timeout
        self.ssl_context = ssl_context
        self.last_headers = {}  # the x-isowave-* headers of the last answer, lower-case names

    @property
    def last_lod(self):
        """The last render's level-of-detail report (X-Isowave-Lod) as a dict, as a frame header's "lod"; None
        when the last answer had none."""
        text = self.last_headers.get("x-isowave-lod")
        return json.loads(text) if text else None

    def _request(self, method, path, body=None):
        headers = {"Accept": "*/*"}
        data = None
        if body is not None:
            data = json.dumps(body, allow_nan=False).encode("utf-8")
            headers["Content-Type"] = "application/json"
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        req = urllib.request.Request(self.url + path, data=data, headers=headers, method=method)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout, context=self.ssl_context) as resp:
                payload = resp.read()
                self.last_headers = {k.lower(): v for k, v in resp.headers.items() if k.lower().startswith("x-isowave-")}
                return resp.headers.get("Content-Type", ""), payload
        except urllib.error.HTTPError as e:
            raise _error_from_body(e.code, e.read()) from None
        except urllib.error.URLError as e:
            raise IsowaveError("unreachable", f"{self.url}: {e.reason}") from None

    def _json(self, method, path, body=None):
        _, payload = self._request(method, path, body)
        try:
            return json.loads(payload.decode("utf-8"))
        except (ValueError, UnicodeDecodeError):
            raise IsowaveError("bad_response", f"{path} did not answer JSON") from None

    def health(self):
        return self._json("GET", "/api/health")

    def datasets(self):
        return self._json("GET", "/api/datasets")["datasets"]

    def upload(self, name, path, upload_token):
        """POST /api/datasets?name=NAME with the file at `path` (a NRRD, NIfTI .nii/.nii.gz or a zipped DICOM series)
        streamed as the body, with the server's upload token (--upload-token-file, not --token); the new dataset's
        entry (201), or IsowaveError (400 not a volume, 401, 409 the name is taken, 413 too big, 503 busy)."""
        size = os.path.getsize(path)
        headers = {"Content-Type": "application/octet-stream", "Content-Length": str(size),
                   "Authorization": f"Bearer {upload_token}"}
        with open(path, "rb") as f:
            req = urllib.request.Request(self.url + "/api/datasets?name=" + urllib.parse.quote(name, safe=""),
                                         data=f, headers=headers, method="POST")
            try:
                with urllib.request.urlopen(req, timeout=self.timeout, context=self.ssl_context) as resp:
                    return json.loads(resp.read().decode("utf-8"))
            except urllib.error.HTTPError as e:
                raise _error_from_body(e.code, e.read()) from None
            except urllib.error.URLError as e:
                raise IsowaveError("unreachable", f"{self.url}: {e.reason}") from None

    def dataset(self, name):
        for d in self.datasets():
            if d["name"] == name:
                return d
        raise IsowaveError("unknown_dataset", f"no dataset {name!r}", "dataset", 404)

    def default_camera(self, info_or_name, **kw):
        info = self.dataset(info_or_name) if isinstance(info_or_name, str) else info_or_name
        return orbit_camera(info, **kw)

    @staticmethod
    def _routed(path, dataset):
        """/api/render?dataset=NAME: the body names it too, but a proxy hashes on the URL (deploy/haproxy.cfg)."""
        return f"{path}?{urllib.parse.urlencode({'dataset': dataset})}" if dataset else path

    @staticmethod
    def _body(dataset, camera, iso, width, height, opts, look=None, lod_pixels=None):
        body = {"dataset": dataset, "camera": camera, "width": width, "height": height}
        iso = normalize_iso(iso)
        if iso is not None:
            body["iso"] = iso
        body.update(look_inside(**(look or {})))
        body.update(lod_fields(lod_pixels))
        body.update(opts)
        return body

    def render(self, dataset, camera=None, iso=None, width=800, height=600, *, clip=None, crop=None, inside=None, color_by=None, colormap=None, color_range=None, second_dataset=None, lod_pixels=None, **opts):
        """JPEG bytes. camera None: orbit_camera() of the dataset. opts: any render field (level, degree, ...).

        clip, crop, inside, color_by, colormap, color_range, second_dataset look inside the volume: see look_inside(). The
        response headers (last_headers) then carry X-Isowave-Legend, the JSON legend of the frame's colours.
        lod_pixels: level auto's error budget, pixels or "fastest" (see lod_fields()); the frame's error is last_lod.
        """
        camera = camera or self.default_camera(dataset)
        look = dict(clip=clip, crop=crop, inside=inside, color_by=color_by, colormap=colormap, color_range=color_range,
                    second_dataset=second_dataset)
        ctype, payload = self._request("POST", self._routed("/api/render", dataset),
                                       self._body(dataset, camera, iso, width, height, opts, look, lod_pixels))
        if not ctype.startswith("image/jpeg"):
            raise IsowaveError("bad_response", f"/api/render answered {ctype!r}, not image/jpeg")
        return payload

    def render_to_file(self, path, dataset, camera=None, iso=None, width=800, height=600, **opts):
        """render() (clip= etc. included, through opts) into a file; returns its size in bytes."""
        data = self.render(dataset, camera, iso, width, height, **opts)
        with open(path, "wb") as f:
            f.write(data)
        return len(data)

    def depth(self, dataset, camera=None, iso=None, width=800, height=600, *, clip=None, crop=None, inside=None, color_by=None, colormap=None, color_range=None, second_dataset=None, lod_pixels=None, **opts):
        """numpy float32 (height, width): distance along each ray, +inf where nothing was hit (a cap's depth is
        the cut's). clip= etc. and lod_pixels= as render()."""
        camera = camera or self.default_camera(dataset)
        opts = dict(opts, output="depth")
        look = dict(clip=clip, crop=crop, inside=inside, color_by=color_by, colormap=colormap, color_range=color_range,
                    second_dataset=second_dataset)
        ctype, payload = self._request("POST", self._routed("/api/render", dataset),
                                       self._body(dataset, camera, iso, width, height, opts, look, lod_pixels))
        if not ctype.startswith("application/x-npy"):
            raise IsowaveError("bad_response", f"depth answered {ctype!r}, not application/x-npy")
        return parse_npy(payload)

    def pick(self, dataset, camera=None, iso=None, width=800, height=600, x=None, y=None, *, clip=None, crop=None, inside=None, color_by=None, colormap=None, color_range=None, second_dataset=None, lod_pixels=None, **opts):
        """What lies under pixel (x, y) (default: the centre) of that render: the pick message as a dict.

        With clip= etc. (as render()) the ray is cut the same way: "cap" says whether the hit is a cap (the cut
        through the solid, "surface" -1), and a surface hit at degree 2 or 3 carries "mean_curvature" and
        "gaussian_curvature" (world units); with second_dataset= a hit carries "second_value", the second dataset's
        field there.
        """
        camera = camera or self.default_camera(dataset)
        look = dict(clip=clip, crop=crop, inside=inside, color_by=color_by, colormap=colormap, color_range=color_range,
                    second_dataset=second_dataset)
        body = self._body(dataset, camera, iso, width, height, opts, look, lod_pixels)
        body["x"] = width // 2 if x is None else x
        body["y"] = height // 2 if y is None else y
        return self._json("POST", self._routed("/api/pick", dataset), body)

    def ws_session(self, dataset=None, timeout=None, reconnect_for=30.0):
        return WsSession(self.url, self.token, dataset, self.timeout if timeout is None else timeout,
                         ssl_context=self.ssl_context, reconnect_for=reconnect_for)


# ---- WebSocket ----

def _import_websockets():
    try:
        import websockets  # noqa: F401
        import websockets.client  # noqa: F401
        return websockets
    except ImportError:
        raise ImportError("the WebSocket session needs the 'websockets' package "
                          "(Debian: apt install python3-websockets); the HTTP API works without it") from None


class WsSession:
    """One /ws session. Synchronous: each call runs the asyncio client until its answer arrives.

    Messages that answer nothing asked for here (the server's hello on connect, frames of older ids) are kept in
    ``self.hello`` / skipped. Render answers are matched by id: an error with the request's id raises
    IsowaveError; a request replaced by a newer one is never answered (latest wins).

    A connection the server ends (1012 on a drain, 1001 at shutdown, a crash) is opened again, through the same
    URL (a proxy then picks a live server), with jittered backoff capped at about 1 s, for up to
    ``reconnect_for`` seconds (0: never). The last render request is sent again there, so the view is restored,
    and the request being waited for as well: a caller sees at most a slower answer. ``reconnects`` counts them,
    ``instance`` names the server of the last hello.
    """

    BACKOFF_START_S = 0.1
    BACKOFF_CAP_S = 1.0

    def __init__(self, url, token=None, dataset=None, timeout=60.0, ssl_context=None, reconnect_for=30.0):
        import asyncio
        self._websockets = _import_websockets()
        parts = urllib.parse.urlsplit(url)
        scheme = {"http": "ws", "https": "wss"}.get(parts.scheme, parts.scheme)
        query = {}
        if dataset:
            query["dataset"] = dataset
        if token:
            query["token"] = token
        self.ws_url = urllib.parse.urlunsplit((scheme, parts.netloc, "/ws", urllib.parse.urlencode(query), ""))
        self.timeout = timeout
        self.ssl_context = ssl_context
        self.reconnect_for = reconnect_for
        self.hello = None
        self.instance = None
        self.reconnects = 0
        self.last_close = None  # (code, reason) of the last connection the server ended
        self._next_id = 1
        self._last_render = None  # the view: sent again after a reconnect
        self._awaited = None      # the request _wait is answering, sent again after a reconnect
        self._outage_since = None  # when the connection was lost, until a message comes in again
        self._asyncio = asyncio
        self._loop = asyncio.new_event_loop()
        try:
            self._ws = self._run(self._connect())
        except Exception:
            self._loop.close()
            raise

    async def _connect(self):  # built inside the running loop: older websockets bind the current loop
        kw = {"ssl": self.ssl_context} if self.ws_url.startswith("wss:") and self.ssl_context else {}
        return await self._websockets.client.connect(self.ws_url, max_size=None, **kw)

    def _run(self, coro):
        return self._loop.run_until_complete(self._asyncio.wait_for(coro, self.timeout))

    # Close codes after which the same request may succeed on a server the proxy picks: none (the connection
    # dropped), going away, internal error, service restart, try again later, bad gateway.
    RECONNECT_CODES = (None, 1001, 1006, 1011, 1012, 1013, 1014)

    def _reconnect(self, closed):
        """The server ended the connection: open it again and restore the view, or raise IsowaveError."""
        code = getattr(closed, "code", None)
        self.last_close = (code, getattr(closed, "reason", ""))
        if self.reconnect_for <= 0 or code not in self.RECONNECT_CODES:
            raise IsowaveError("closed", f"the server closed the session ({code} {self.last_close[1]})") from None
        # One deadline per outage, not per try: a view that no server can render (a crash each time) is not
        # replayed forever. It ends when a message comes in again (receive()).
        if self._outage_since is None:
            self._outage_since = time.monotonic()
        deadline = self._outage_since + self.reconnect_for
        delay = self.BACKOFF_START_S
        # 1001 (going away), 1012 (service restart): come back at once, elsewhere.
        at_once = code in (1001, 1012)
        # The view, and the text request being answered (request(): never a render).
        resend = [m for m in (self._last_render, self._awaited) if m is not None]
        while True:
            if time.monotonic() >= deadline:
                raise IsowaveError("unreachable", f"{self.ws_url}: no server answered for {self.reconnect_for:.0f} s "
                                                  f"after the session was closed ({code})") from None
            time.sleep(random.uniform(0.5, 1.0) * (self.BACKOFF_START_S if at_once else delay))
            at_once = False
            try:
                self._ws = self._run(self._connect())
                for m in resend:
                    self._run(self._ws.send(json.dumps(m, allow_nan=False)))
                break
            except self._websockets.exceptions.InvalidStatusCode as e:
                # Refused for good (a token, a dataset no longer served): no retry. 429 and 5xx are passing.
                if 400 <= e.status_code < 500 and e.status_code != 429:
                    raise IsowaveError("refused", f"{self.ws_url}: reconnecting was refused with HTTP "
                                                  f"{e.status_code}", status=e.status_code) from None
            except (OSError, self._asyncio.TimeoutError, self._websockets.exceptions.WebSocketException):
                pass
            delay = min(self.BACKOFF_CAP_S, delay * 2)
        self.reconnects += 1
        self.hello = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self._loop.is_closed():
            return
        try:
            self._run(self._ws.close())
        finally:
            self._loop.close()

    def send(self, message):
        """Sends a dict as a JSON text message; gives it the next id unless it has one. Returns the id."""
        if "id" not in message:
            message = dict(message, id=self._next_id)
        self._next_id = max(self._next_id, int(message["id"]) + 1)
        if message.get("type") == "render":
            self._last_render = message
        text = json.dumps(message, allow_nan=False)
        try:
            self._run(self._ws.send(text))
        except self._websockets.exceptions.ConnectionClosed as e:
            self._reconnect(e)  # sends the last render again, which may be this one
            while message.get("type") != "render":
                try:
                    self._run(self._ws.send(text))
                    break
                except self._websockets.exceptions.ConnectionClosed as again:
                    self._reconnect(again)
        return message["id"]

    def receive(self):
        """The next message: a dict for a text message, (header, jpeg) for a binary frame."""
        while True:
            try:
                msg = self._run(self._ws.recv())
                self._outage_since = None
                break
            except self._websockets.exceptions.ConnectionClosed as e:
                self._reconnect(e)
        if isinstance(msg, (bytes, bytearray, memoryview)):
            header, jpeg = unpack_frame(msg)
            self.instance = header.get("instance", self.instance)
            return header, jpeg
        data = json.loads(msg)
        if data.get("type") == "hello" and self.hello is None:
            self.hello = data
            self.instance = data.get("instance", self.instance)
        return data

    def _wait(self, request_id, want):
        while True:
            m = self.receive()
            if isinstance(m, tuple):
                if want == "frame" and m[0].get("id") == request_id:
                    return m
                continue
            if m.get("type") == "error" and m.get("id") in (request_id, None):
                raise IsowaveError(m.get("code"), m.get("message", ""), m.get("field"))
            if m.get("type") == want and m.get("id") == request_id:
                return m

    def request(self, type_, **fields):
        """A text request (hello, datasets, stats, pick) and its answer of the same type and id."""
        message = dict(fields, type=type_, id=self._next_id)
        rid = self.send(message)
        self._awaited = message
        try:
            return self._wait(rid, type_)
        finally:
            self._awaited = None

    def render(self, dataset=None, camera=None, iso=None, width=800, height=600, *, clip=None, crop=None, inside=None, color_by=None, colormap=None, color_range=None, second_dataset=None, lod_pixels=None, **opts):
        """Sends a render request and returns its first frame as (header dict, JPEG bytes).

        quality="interactive" returns the interactive frame; the still that follows it (same id) is returned by
        ``next_frame()``. camera is required (the session knows no dataset geometry). clip, crop, inside,
        color_by, colormap, color_range, second_dataset: see look_inside(); the header then carries "legend" when the colours
        mean something (color_by not "fixed", or caps). A later ``pick()`` picks in this request's view, cuts
        included. lod_pixels: level auto's error budget in pixels, or "fastest" (lod_fields()); every header
        carries "lod": {"max_px", "p99_px", "levels", "bounded"}, the frame's error against level 0.
        """
        if camera is None:
            raise ValueError("render over the WebSocket needs a camera (see Client.default_camera)")
        msg = {"type": "render", "camera": camera, "width": width, "height": height}
        if dataset:
            msg["dataset"] = dataset
        iso = normalize_iso(iso)
        if iso is not None:
            msg["iso"] = iso
        msg.update(look_inside(clip=clip, crop=crop, inside=inside, color_by=color_by, colormap=colormap, color_range=color_range,
                    second_dataset=second_dataset))
        msg.update(lod_fields(lod_pixels))
        msg.update(opts)
        rid = self.send(msg)
        self.last_id = rid
        return self._wait(rid, "frame")

    def next_frame(self, request_id=None):
        """The next frame of request_id (default: the last render), e.g. the still after an interactive frame."""
        return self._wait(self.last_id if request_id is None else request_id, "frame")

    def datasets(self):
        return self.request("datasets")["datasets"]

    def stats(self):
        return self.request("stats")

    def pick(self, x, y):
        return self.request("pick", x=x, y=y)

    def cancel(self):
        self.send({"type": "cancel"})


# ---- CLI ----

def _vec(text):
    v = [float(t) for t in text.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not x,y,z")
    return v


def _size(text):
    try:
        w, h = (int(t) for t in text.lower().split("x"))
        return w, h
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WxH") from None


def _level(text):
    if text == "auto":
        return text
    try:
        level = int(text)
    except ValueError:
        level = -1
    if level < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not 'auto' or a level number (0 = finest)")
    return level


def _lod_pixels(text):
    if text == "fastest":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of pixels or 'fastest'") from None


def _iso(text):
    """V[:r,g,b[:opacity]], as the isowave CLI's --iso: 60, 60:1,0.8,0.6 or 60:1,0.8,0.6:0.4."""
    parts = text.split(":")
    try:
        if len(parts) > 3:
            raise ValueError
        surface = {"value": float(parts[0])}
        if len(parts) >= 2:
            color = [float(c) for c in parts[1].split(",")]
            if len(color) != 3:
                raise ValueError
            surface["color"] = color
        if len(parts) == 3:
            surface["opacity"] = float(parts[2])
        return surface
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not V[:r,g,b[:opacity]] (e.g. 60 or 60:1,0.8,0.6:0.5)") from None


def _camera_args(client, args):
    if args.eye or args.target:
        if not (args.eye and args.target):
            raise SystemExit("--eye and --target go together")
        return {"eye": args.eye, "target": args.target, "up": args.up or [0, 0, 1], "fovy": args.fovy}
    return client.default_camera(args.dataset, fovy=args.fovy)


def main(argv=None):
    p = argparse.ArgumentParser(description="isowave reference client (protocol version 1)")
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--token")
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("datasets", help="list the datasets")
    sub.add_parser("health", help="GET /api/health")
    for name in ("render", "depth", "pick"):
        s = sub.add_parser(name)
        s.add_argument("dataset")
        s.add_argument("--size", type=_size, default=(800, 600), help="WxH (default 800x600)")
        s.add_argument("--iso", type=_iso, action="append",
                       help="isosurface V[:r,g,b[:opacity]] (repeat for more surfaces; default: the suggested one)")
        s.add_argument("--eye", type=_vec)
        s.add_argument("--target", type=_vec)
        s.add_argument("--up", type=_vec)
        s.add_argument("--fovy", type=float, default=40.0)
        s.add_argument("--level", type=_level, default="auto", help="'auto' or a level (0 = finest)")
        s.add_argument("--lod-pixels", type=_lod_pixels,
                       help="level auto's error budget: pixels in (0, 64] or 'fastest' (default: the server's 0.5)")
        s.add_argument("--degree", type=int, default=3)
        if name == "render":
            s.add_argument("--jpeg-quality", type=int, default=90)
        if name in ("render", "depth"):
            s.add_argument("--out", required=True)
        if name == "pick":
            s.add_argument("--x", type=int)
            s.add_argument("--y", type=int)
    args = p.parse_args(argv)
    out = getattr(args, "out", None)
    if out and not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        p.error(f"--out {out}: the folder {os.path.dirname(os.path.abspath(out))} does not exist")
    c = Client(args.url, args.token)
    try:
        if args.cmd == "datasets":
            for d in c.datasets():
                print(f"{d['name']}: {'x'.join(map(str, d['dims']))} spacing {d['spacing']} "
                      f"range {d['value_range']} suggested iso {d['suggested_isovalue']}")
            return 0
        if args.cmd == "health":
            print(json.dumps(c.health()))
            return 0
        cam = _camera_args(c, args)
        w, h = args.size
        opts = {"level": args.level, "degree": args.degree, "lod_pixels": args.lod_pixels}
        if args.cmd == "render":
            n = c.render_to_file(args.out, args.dataset, cam, args.iso, w, h, jpeg_quality=args.jpeg_quality, **opts)
            print(f"{args.out}: {n} bytes, render {c.last_headers.get('x-isowave-render-ms', '?')} ms, "
                  f"lod {json.dumps(c.last_lod)}")
        elif args.cmd == "depth":
            import numpy
            d = c.depth(args.dataset, cam, args.iso, w, h, **opts)
            numpy.save(args.out, d)
            print(f"{args.out}: {d.shape} {d.dtype}, {int(numpy.isfinite(d).sum())} hit pixels")
        else:
            print(json.dumps(c.pick(args.dataset, cam, args.iso, w, h, args.x, args.y, **opts)))
        return 0
    except IsowaveError as e:
        hint = ""
        if e.code == "unauthorized":
            hint = " (the server wants its token: --token T)" if not args.token else " (is --token the server's?)"
        print(f"error: {e}{hint}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
