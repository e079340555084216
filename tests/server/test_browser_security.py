#!/usr/bin/python3
"""What a web page of another site can make a user's browser send, against a real `isowave serve` ($ISOWAVE_BIN):
CSRF (a text/plain or form POST needs no preflight; an Origin of another site), DNS rebinding (a Host that is
not this server's, on the WebSocket upgrade, the API and the page), and that none of it counts against the
address as a wrong token would. Also `isowave token` and a misspelt command. Raw sockets and http.client, so
every header is sent exactly as written."""
import json
import os
import socket
import stat
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import BIN, SPHERE, SPHERE_CAMERA, Server  # noqa: E402

RENDER = json.dumps({"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}], "width": 64, "height": 48})


def upgrade_status(port, host, origin=None, target="/ws?dataset=sphere"):
    """The status of a WebSocket upgrade sent with this Host (and Origin)."""
    lines = [f"GET {target} HTTP/1.1", f"Host: {host}", "Upgrade: websocket", "Connection: Upgrade",
             "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==", "Sec-WebSocket-Version: 13"]
    if origin:
        lines.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        head = b""
        while b"\r\n" not in head:
            chunk = s.recv(4096)
            if not chunk:
                break
            head += chunk
    return int(head.split(b" ")[1])


class BrowserCase(unittest.TestCase):
    extra_args = ()

    def setUp(self):
        self.server = Server(*self.extra_args, datasets=(SPHERE,))
        self.port = self.server.port
        self.own = f"127.0.0.1:{self.port}"

    def tearDown(self):
        self.server.stop()

    def post(self, body=RENDER, path="/api/render", **headers):
        return self.server.http("POST", path, body, headers=headers)


class CrossSiteRequestTest(BrowserCase):
    def test_a_body_that_is_not_declared_json_is_refused_with_415(self):
        for ctype in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x"):
            status, _, body = self.post(**{"Content-Type": ctype})
            self.assertEqual(status, 415, f"{ctype}: {body[:200]}")
            err = json.loads(body)["error"]
            self.assertIn("application/json", err["message"])
        status, _, body = self.post(path="/api/pick", **{"Content-Type": "text/plain"})
        self.assertEqual(status, 415, body[:200])
        # Declared JSON (parameters allowed): rendered.
        status, headers, body = self.post(**{"Content-Type": "application/json; charset=utf-8"})
        self.assertEqual(status, 200, body[:200])
        self.assertEqual(headers["Content-Type"], "image/jpeg")

    def test_another_sites_origin_is_refused_on_the_api_and_the_websocket(self):
        status, _, body = self.post(Origin="http://evil.example")
        self.assertEqual(status, 403, body[:200])
        err = json.loads(body)["error"]
        self.assertEqual(err["code"], "forbidden")
        self.assertIn("--allow-origin", err["message"])
        status, _, _ = self.server.http("GET", "/api/datasets", headers={"Origin": "http://evil.example"})
        self.assertEqual(status, 403)
        status, _, _ = self.server.http("GET", "/metrics", headers={"Origin": "http://evil.example"})
        self.assertEqual(status, 403)
        self.assertEqual(upgrade_status(self.port, self.own, origin="http://evil.example"), 403)
        # The page's own origin, and scripts that send none, go through.
        status, _, body = self.post(Origin=f"http://{self.own}")
        self.assertEqual(status, 200, body[:200])
        self.assertEqual(upgrade_status(self.port, self.own, origin=f"http://{self.own}"), 101)
        self.assertEqual(upgrade_status(self.port, self.own), 101)


class DnsRebindingTest(BrowserCase):
    def test_a_host_that_is_not_this_servers_gets_nothing(self):
        for host in ("evil.example", f"evil.example:{self.port}", "127.0.0.1.evil.example"):
            # A rebound page is same-origin with itself: its Origin matches its Host.
            self.assertEqual(upgrade_status(self.port, host, origin=f"http://{host}"), 403, host)
            for method, path, body in (("GET", "/api/datasets", None), ("POST", "/api/render", RENDER),
                                       ("GET", "/metrics", None), ("GET", "/", None), ("GET", "/index.html", None)):
                status, _, answer = self.server.http(method, path, body, headers={"Host": host})
                self.assertEqual(status, 403, f"{method} {path} with Host {host}: {answer[:200]}")
            status, _, body = self.server.http("GET", "/api/datasets", headers={"Host": host})
            self.assertIn("--allow-host", json.loads(body)["error"]["message"])
        # Health stays open for probes; IP literals and localhost names are never rebinding.
        self.assertEqual(self.server.http("GET", "/api/health", headers={"Host": "evil.example"})[0], 200)
        for host in (self.own, f"localhost:{self.port}", f"[::1]:{self.port}", "viewer.localhost"):
            self.assertEqual(self.server.http("GET", "/api/datasets", headers={"Host": host})[0], 200, host)
            self.assertEqual(self.server.http("GET", "/", headers={"Host": host})[0], 200, host)
        self.assertEqual(upgrade_status(self.port, f"localhost:{self.port}"), 101)


class AllowHostTest(BrowserCase):
    extra_args = ("--allow-host", "viz.example", "--token", "s3cret", "--max-auth-failures", "3")

    def test_allowed_names_pass_and_refusals_do_not_lock_the_address_out(self):
        auth = {"Authorization": "Bearer s3cret"}
        self.assertEqual(self.server.http("GET", "/api/datasets", headers={"Host": "viz.example:443", **auth})[0], 200)
        self.assertEqual(self.server.http("GET", "/api/datasets", headers={"Host": "other.example", **auth})[0], 403)
        # Far more refusals than --max-auth-failures, of every kind a page can cause: the right token still works.
        for _ in range(10):
            self.assertEqual(self.server.http("GET", "/api/datasets", headers={"Host": "evil.example"})[0], 403)
            self.assertEqual(self.post(Origin="http://evil.example")[0], 403)
            self.assertEqual(self.post(**{"Content-Type": "text/plain"})[0], 415)
        status, _, body = self.server.http("GET", "/api/datasets", headers=auth)
        self.assertEqual(status, 200, body[:200])


class CommandLineTest(unittest.TestCase):
    def test_token_prints_256_random_bits_and_writes_a_private_file(self):
        a = subprocess.run([BIN, "token"], capture_output=True, text=True, timeout=10)
        b = subprocess.run([BIN, "token"], capture_output=True, text=True, timeout=10)
        self.assertEqual(a.returncode, 0, a.stderr)
        self.assertRegex(a.stdout, r"^[0-9a-f]{64}\n$")
        self.assertNotEqual(a.stdout, b.stdout)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "token")
            r = subprocess.run([BIN, "token", "--out", path], capture_output=True, text=True, timeout=10)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(stat.S_IMODE(os.stat(path).st_mode), 0o600)
            self.assertRegex(open(path).read(), r"^[0-9a-f]{64}\n$")
            again = subprocess.run([BIN, "token", "--out", path], capture_output=True, text=True, timeout=10)
            self.assertNotEqual(again.returncode, 0, "an existing token file must not be overwritten")
            self.assertIn("not overwritten", again.stderr)

    def test_a_misspelt_command_is_named(self):
        r = subprocess.run([BIN, "rendr", "synth:sphere"], capture_output=True, text=True, timeout=10)
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("unknown command 'rendr'", r.stderr)
        self.assertIn("render", r.stderr)


if __name__ == "__main__":
    unittest.main()
