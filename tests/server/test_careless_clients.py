#!/usr/bin/python3
"""What a careless user trips over, against a real `isowave serve` ($ISOWAVE_BIN): a misspelt dataset is answered
with the names that exist; requests without a token do not lock the right token out (only wrong tokens count);
an HTTP body over the WebSocket message limit but under --max-body-bytes is served; every HTTP error answered
leaves a line in the log; a --config file takes the file and thread keys of the flags; behind a trusted proxy the
throttle counts each forwarded client apart (and believes X-Forwarded-For from no one else)."""
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import BIN, SPHERE, SPHERE_CAMERA, Server  # noqa: E402

RENDER = {"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}], "width": 64, "height": 48}


def upgrade_status(port, target):
    req = (f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(req.encode())
        head = s.recv(65536)
    return int(head.split(b" ")[1]), head.split(b"\r\n\r\n", 1)[-1]


class CarelessClientTest(unittest.TestCase):
    def test_a_misspelt_dataset_is_answered_with_the_names_served(self):
        with Server(datasets=(SPHERE, "torus=synth:torus:24")) as server:
            status, _, body = server.http("POST", "/api/render", json.dumps({**RENDER, "dataset": "Sphere"}))
            self.assertEqual(status, 404, body[:200])
            message = json.loads(body)["error"]["message"]
            self.assertIn("'Sphere'", message)
            self.assertIn("sphere", message.replace("'Sphere'", ""))
            self.assertIn("torus", message)
            status, body = upgrade_status(server.port, "/ws?dataset=Sphere")
            self.assertEqual(status, 404)
            self.assertIn(b"torus", body)

    def test_requests_without_a_token_do_not_lock_the_right_token_out(self):
        with Server("--token", "s3cret", "--max-auth-failures", "3") as server:
            for _ in range(10):
                status, _, body = server.http("GET", "/api/datasets")
                self.assertEqual(status, 401)
                self.assertIn("a token is needed", json.loads(body)["error"]["message"])
            status, _, body = server.http("GET", "/api/datasets", headers={"Authorization": "Bearer s3cret"})
            self.assertEqual(status, 200, body[:200])
            # Wrong tokens still count: after three, even the right one waits.
            for i in range(3):
                self.assertEqual(server.http("GET", f"/api/datasets?token=guess{i}")[0], 401)
            self.assertEqual(server.http("GET", "/api/datasets", headers={"Authorization": "Bearer s3cret"})[0], 429)

    def test_a_body_over_64_KiB_within_the_body_limit_is_served(self):
        with Server() as server:
            big = json.dumps({**RENDER, "note": "x" * (200 * 1024)})
            status, headers, body = server.http("POST", "/api/render", big)
            self.assertEqual(status, 200, body[:200])
            self.assertEqual(headers["Content-Type"], "image/jpeg")

    def test_every_http_error_answered_is_logged(self):
        with Server(log_level="info") as server:
            server.http("POST", "/api/render", json.dumps({**RENDER, "width": 0}))
            server.http("POST", "/api/render", "{}", headers={"Content-Type": "text/plain"})
            server.http("GET", "/api/nothing")
            log = server.stderr_tail(20000)
            self.assertIn("POST /api/render from 127.0.0.1: 400", log)
            self.assertIn("POST /api/render from 127.0.0.1: 415", log)
            self.assertIn("GET /api/nothing from 127.0.0.1: 400", log)

    def test_a_config_file_takes_the_port_file_token_file_and_thread_keys(self):
        with tempfile.TemporaryDirectory() as d:
            token = os.path.join(d, "token")
            with open(token, "w") as f:
                f.write("fromfile\n")
            port_file = os.path.join(d, "port-from-config")
            config = os.path.join(d, "isowave.json")
            with open(config, "w") as f:
                json.dump({"listen": "127.0.0.1:0", "token_file": token, "port_file": port_file, "io_threads": 2,
                           "encoder_threads": 2}, f)
            # Server() passes its own --port-file too, which overrides the config's; the config's must still be
            # accepted, and the token must come from the file.
            with Server("--config", config) as server:
                self.assertEqual(server.http("GET", "/api/datasets")[0], 401)
                status, _, _ = server.http("GET", "/api/datasets", headers={"Authorization": "Bearer fromfile"})
                self.assertEqual(status, 200)


class FrameHeadersTest(unittest.TestCase):
    def test_an_http_frame_carries_every_field_of_the_websocket_frame_header(self):
        import asyncio
        import struct
        import websockets
        from common import render_msg
        with Server() as server:
            async def ws_header():
                async with websockets.connect(f"ws://127.0.0.1:{server.port}/ws?dataset=sphere", max_size=None) as ws:
                    await ws.recv()  # hello
                    await ws.send(render_msg(1, width=64, height=48, quality="still"))
                    while True:
                        m = await asyncio.wait_for(ws.recv(), 20)
                        if isinstance(m, bytes):
                            n = struct.unpack("<I", m[:4])[0]
                            return json.loads(m[4:4 + n])
            header = asyncio.run(ws_header())
            status, headers, body = server.http("POST", "/api/render", json.dumps(RENDER))
            self.assertEqual(status, 200, body[:200])
            for key, value in header.items():
                if key == "type":
                    continue
                name = "X-Isowave-" + "-".join(part.capitalize() for part in key.split("_"))
                self.assertIn(name, headers, f"{key} has no {name} header")
            self.assertEqual(headers["X-Isowave-Dataset"], "sphere")
            self.assertEqual(headers["X-Isowave-Quality"], "still")
            self.assertEqual(int(headers["X-Isowave-Bytes"]), len(body))


class StartUpTest(unittest.TestCase):
    def test_a_taken_port_fails_at_once_before_any_tree_is_built(self):
        with socket.socket() as taken:
            taken.bind(("127.0.0.1", 0))
            taken.listen()
            port = taken.getsockname()[1]
            t0 = time.monotonic()
            r = subprocess.run([BIN, "serve", "--listen", f"127.0.0.1:{port}", "--dataset",
                                "big=synth:marschner-lobb:160,preload=3"], capture_output=True, text=True, timeout=60)
            elapsed = time.monotonic() - t0
        self.assertNotEqual(r.returncode, 0)
        self.assertIn(f"cannot listen on 127.0.0.1:{port}", r.stderr)
        self.assertNotIn("build progress", r.stderr, "the tree was built before the port was tried")
        self.assertLess(elapsed, 2.0)


class FileDescriptorTest(unittest.TestCase):
    # Not in the sanitizer build (deploy/sanitize.sh sets ASAN_OPTIONS): UBSan's vptr check opens a pipe to probe
    # memory, which an exhausted descriptor table cannot give, and then reports valid objects as invalid (seen:
    # "object has invalid vptr" on asio's strand and on Boost's error category, with "Can't create a socket
    # pair", errno 24). The release suite runs it.
    @unittest.skipIf(os.environ.get("ASAN_OPTIONS"), "out of descriptors, UBSan's own memory probe fails")
    def test_out_of_file_descriptors_the_server_waits_instead_of_spinning_and_recovers(self):
        with tempfile.TemporaryDirectory() as d:
            port_file, log_path = os.path.join(d, "port"), os.path.join(d, "log")
            with open(log_path, "wb") as log:
                proc = subprocess.Popen(["prlimit", "--nofile=24:24", BIN, "serve", "--listen", "127.0.0.1:0",
                                         "--port-file", port_file, "--dataset", SPHERE, "--log-level", "warn"],
                                        stdout=subprocess.DEVNULL, stderr=log)
            socks = []
            try:
                for _ in range(300):
                    if os.path.exists(port_file):
                        break
                    time.sleep(0.05)
                with open(port_file) as f:
                    port = int(f.read())
                # More connections than descriptors: the ones past the limit stay in the backlog.
                socks = [socket.create_connection(("127.0.0.1", port), timeout=5) for _ in range(40)]
                time.sleep(0.5)

                def cpu_ticks():
                    with open(f"/proc/{proc.pid}/stat") as f:
                        fields = f.read().rsplit(")", 1)[1].split()
                    return int(fields[11]) + int(fields[12])  # utime + stime
                before = cpu_ticks()
                time.sleep(1.0)
                used = cpu_ticks() - before
                print(f"\nout of descriptors: {used} CPU ticks in 1 s", file=sys.stderr)
                self.assertLess(used, 30, "the accept loop spins while out of descriptors")
                for s in socks:
                    s.close()
                socks = []
                # Served again once descriptors are free: the backlog's closed connections are accepted and
                # dropped first, 100 ms apart whenever the limit is hit again (generous: the sanitizer build runs
                # this beside other suites).
                deadline = time.monotonic() + 20
                while True:
                    try:
                        c = socket.create_connection(("127.0.0.1", port), timeout=1)
                        c.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
                        if b" 200 " in c.recv(4096):
                            c.close()
                            break
                        c.close()
                    except OSError:
                        pass
                    self.assertLess(time.monotonic(), deadline, "not served again after descriptors came back")
                    time.sleep(0.1)
            finally:
                for s in socks:
                    s.close()
                proc.terminate()
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:  # stopped here whatever happened above
                    proc.kill()
                    proc.wait(10)
            warnings = open(log_path, errors="replace").read().count("accept: ")
            self.assertLessEqual(warnings, 5, "the log is flooded with accept errors")


class TrustedProxyTest(unittest.TestCase):
    """Every test connection comes from 127.0.0.1: with --trusted-proxy 127.0.0.1 it plays the reverse proxy."""

    def flood(self, server, forwarded_for, n=4):
        for i in range(n):
            server.http("GET", f"/api/datasets?token=guess{i}", headers={"X-Forwarded-For": forwarded_for})

    def right_token(self, server, forwarded_for):
        return server.http("GET", "/api/datasets", headers={"Authorization": "Bearer s3cret",
                                                            "X-Forwarded-For": forwarded_for})[0]

    def test_a_wrong_token_flood_from_one_forwarded_client_does_not_lock_out_another(self):
        with Server("--token", "s3cret", "--max-auth-failures", "3", "--trusted-proxy", "127.0.0.1") as server:
            self.flood(server, "203.0.113.7")
            self.assertEqual(self.right_token(server, "203.0.113.7"), 429, "the flooding client is throttled")
            self.assertEqual(self.right_token(server, "198.51.100.9"), 200, "another client behind the proxy is not")
            # A spoofed entry in front of the proxy's own does not help the flooder.
            self.assertEqual(self.right_token(server, "198.51.100.9, 203.0.113.7"), 429)
            # IPv6 clients share their /64.
            self.flood(server, "2001:db8:1:2::10")
            self.assertEqual(self.right_token(server, "2001:db8:1:2::99"), 429)
            self.assertEqual(self.right_token(server, "2001:db8:1:3::99"), 200)

    def test_without_a_trusted_proxy_the_header_is_ignored(self):
        with Server("--token", "s3cret", "--max-auth-failures", "3") as server:
            self.flood(server, "203.0.113.7")
            # The flood came from 127.0.0.1, whatever it claimed: 127.0.0.1 is throttled.
            self.assertEqual(self.right_token(server, "198.51.100.9"), 429)

    def test_a_bad_trusted_proxy_is_refused_at_start(self):
        with self.assertRaises(RuntimeError) as refused:
            Server("--trusted-proxy", "10.0.0.0/33")
        self.assertIn("--trusted-proxy", str(refused.exception))


if __name__ == "__main__":
    unittest.main()
