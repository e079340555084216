"""Shared helpers of the reliability tests: an `isowave serve` process on an ephemeral 127.0.0.1 port (stopped
with SIGTERM, wait, SIGKILL in every case), its RSS and open file descriptors from /proc, its /metrics, a raw
WebSocket client on a plain socket (for clients that misbehave on purpose) and the one-line JSON figures."""
import base64
import http.client
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BIN = os.environ.get("ISOWAVE_BIN", os.path.join(ROOT, "build", "isowave"))
SPHERE = "sphere=synth:sphere:48,preload=3"
SPHERE_CAMERA = {"eye": [120, -90, 80], "target": [23.5, 23.5, 23.5], "up": [0, 0, 1], "fovy": 30}
# Close enough that the sphere fills most of the frame: big JPEGs for the slow consumer.
NEAR_CAMERA = {"eye": [60, -20, 40], "target": [23.5, 23.5, 23.5], "up": [0, 0, 1], "fovy": 40}


def figures(**kv):
    """The test's figures as one JSON line on stdout (quoted by README's Reliability table)."""
    print(json.dumps(kv, sort_keys=False), flush=True)


def render_msg(id_, iso=300.0, width=320, height=240, quality="interactive", camera=None, **extra):
    r = {"type": "render", "id": id_, "camera": camera or SPHERE_CAMERA, "iso": [{"value": iso}], "width": width,
         "height": height, "quality": quality}
    r.update(extra)
    return json.dumps(r)


class Server:
    """`isowave serve` on 127.0.0.1:PORT (0: ephemeral). Use as a context manager or call stop() in finally."""

    def __init__(self, *extra, datasets=(SPHERE,), port=0, log_level="warn", start_timeout=60):
        self.dir = tempfile.TemporaryDirectory(prefix="iso-rel-")
        self.port_file = os.path.join(self.dir.name, "port")
        self.stderr_path = os.path.join(self.dir.name, "stderr")
        args = [BIN, "serve", "--listen", f"127.0.0.1:{port}", "--port-file", self.port_file,
                "--log-level", log_level]
        for d in datasets:
            args += ["--dataset", d]
        args += list(extra)
        self.args = args
        self._stderr = open(self.stderr_path, "wb")
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=self._stderr)
        try:
            deadline = time.monotonic() + start_timeout
            while not os.path.exists(self.port_file):
                if self.proc.poll() is not None:
                    raise RuntimeError(f"the server exited at start-up ({self.proc.returncode}): {self.stderr_tail()}")
                if time.monotonic() > deadline:
                    raise RuntimeError("the server did not write its port")
                time.sleep(0.02)
            with open(self.port_file) as f:
                self.port = int(f.read())
            self.wait_healthy(start_timeout)
        except BaseException:
            self.stop()
            raise

    @property
    def pid(self):
        return self.proc.pid

    def stderr_tail(self, n=2000):
        try:
            with open(self.stderr_path, "rb") as f:
                return f.read()[-n:].decode(errors="replace")
        except OSError:
            return ""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def stop(self, grace=5.0):
        """SIGTERM, wait, SIGKILL. Returns the exit status. Safe to call twice."""
        rc = None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                rc = self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                rc = self.proc.wait(10)
        else:
            rc = self.proc.returncode
        try:
            self._stderr.close()
        except Exception:
            pass
        self.dir.cleanup()
        return rc

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)

    # ---- /proc ----
    def rss_kib(self):
        with open(f"/proc/{self.pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        raise RuntimeError("no VmRSS")

    def fd_count(self):
        return len(os.listdir(f"/proc/{self.pid}/fd"))

    # ---- HTTP ----
    def http(self, method, path, body=None, timeout=10.0, headers=None):
        """One request; a body is sent as application/json unless `headers` says otherwise (the server answers
        415 to any other type)."""
        headers = dict(headers or {})
        if body is not None and not any(k.lower() == "content-type" for k in headers):
            headers["Content-Type"] = "application/json"
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        try:
            c.request(method, path, body=body, headers=headers)
            r = c.getresponse()
            return r.status, dict(r.getheaders()), r.read()
        finally:
            c.close()

    def wait_healthy(self, timeout=30.0):
        deadline = time.monotonic() + timeout
        while True:
            try:
                status, _, _ = self.http("GET", "/api/health", timeout=2.0)
                if status == 200:
                    return
            except OSError:
                pass
            if self.proc.poll() is not None:
                raise RuntimeError(f"the server exited ({self.proc.returncode}): {self.stderr_tail()}")
            if time.monotonic() > deadline:
                raise RuntimeError("the server is not healthy")
            time.sleep(0.05)

    def metrics(self):
        """{name or name{labels}: value} from /metrics."""
        status, _, body = self.http("GET", "/metrics")
        assert status == 200, status
        out = {}
        for line in body.decode().splitlines():
            if not line or line.startswith("#"):
                continue
            key, _, value = line.rpartition(" ")
            try:
                out[key] = float(value)
            except ValueError:
                pass
        return out

    def metric(self, name, default=0.0):
        return self.metrics().get(name, default)

    def wait_metric(self, name, want, timeout=15.0):
        deadline = time.monotonic() + timeout
        while True:
            v = self.metric(name)
            if v == want or time.monotonic() > deadline:
                return v
            time.sleep(0.1)


# ---- a WebSocket client on a raw socket ----

def _mask(payload, key):
    n = len(payload)
    k = (key * (n // 4 + 1))[:n]
    return bytes(a ^ b for a, b in zip(payload, k)) if n < 256 else \
        (int.from_bytes(payload, "little") ^ int.from_bytes(k, "little")).to_bytes(n, "little")


def ws_frame(payload, opcode=0x1):
    """A client frame (FIN, masked)."""
    if isinstance(payload, str):
        payload = payload.encode()
    n = len(payload)
    head = bytes([0x80 | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + struct.pack(">H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack(">Q", n)
    key = os.urandom(4)
    return head + key + _mask(payload, key)


class RawWs:
    """Upgrade on a plain socket; send masked text frames; read server frames (or not read at all)."""

    def __init__(self, port, path="/ws?dataset=sphere", rcvbuf=None, timeout=10.0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(timeout)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("closed during the upgrade")
            self.buf += chunk
        head, _, self.buf = self.buf.partition(b"\r\n\r\n")
        if not head.startswith(b"HTTP/1.1 101"):
            raise ConnectionError(head.decode(errors="replace"))

    def send_text(self, text):
        self.sock.sendall(ws_frame(text))

    def _need(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(max(65536, n - len(self.buf)))
            if not chunk:
                raise ConnectionError("closed")
            self.buf += chunk

    def recv(self):
        """(opcode, payload) of the next whole server message (server frames are unfragmented here)."""
        self._need(2)
        b0, b1 = self.buf[0], self.buf[1]
        n = b1 & 0x7F
        off = 2
        if n == 126:
            self._need(4)
            n = struct.unpack(">H", self.buf[2:4])[0]
            off = 4
        elif n == 127:
            self._need(10)
            n = struct.unpack(">Q", self.buf[2:10])[0]
            off = 10
        self._need(off + n)
        payload = self.buf[off:off + n]
        self.buf = self.buf[off + n:]
        return b0 & 0x0F, payload

    def recv_message(self):
        """("frame", header) / ("text", json) / ("close", code); skips pings."""
        while True:
            op, p = self.recv()
            if op == 0x2:
                n = struct.unpack("<I", p[:4])[0]
                return "frame", json.loads(p[4:4 + n])
            if op == 0x1:
                return "text", json.loads(p)
            if op == 0x8:
                return "close", struct.unpack(">H", p[:2])[0] if len(p) >= 2 else None

    def close(self, abort=False):
        try:
            if abort:
                # RST instead of FIN: the server's next write fails at once.
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            else:
                self.sock.sendall(ws_frame(struct.pack(">H", 1000), opcode=0x8))
        except OSError:
            pass
        self.sock.close()


def median(xs):
    s = sorted(xs)
    n = len(s)
    if n == 0:
        return float("nan")
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def fail(msg):
    print("FAIL: " + msg, file=sys.stderr, flush=True)
    sys.exit(1)
