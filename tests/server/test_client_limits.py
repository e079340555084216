#!/usr/bin/python3
"""What one client may hold, against a real `isowave serve` ($ISOWAVE_BIN): --max-sessions-per-client counts a
client's WebSocket sessions and HTTP renders in progress together, per address (any of 127.0.0.0/8 can be bound
as a source, so two addresses are two clients), and --max-connections closes a connection over it at once."""
import json
import os
import socket
import sys
import time
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import SPHERE, SPHERE_CAMERA, Server  # noqa: E402

EXPENSIVE = dict(roots="march", march_step=1 / 64, precision="double", culling=False, width=640, height=640)


def connect(port, source):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.settimeout(10)
    s.bind((source, 0))
    s.connect(("127.0.0.1", port))
    return s


def upgrade(port, source):
    """(status, socket): the socket stays open, and the session with it when the upgrade succeeded."""
    s = connect(port, source)
    s.sendall((f"GET /ws?dataset=sphere HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
               "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
               ).encode())
    head = s.recv(65536)
    return int(head.split(b" ")[1]), s


def post(port, source, body, wait=True):
    s = connect(port, source)
    data = json.dumps(body).encode()
    s.sendall(b"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: " +
              str(len(data)).encode() + b"\r\n\r\n" + data)
    if not wait:
        return None, s
    head = s.recv(65536)
    return int(head.split(b" ")[1]), s


class PerClientTest(unittest.TestCase):
    def test_sessions_and_http_renders_of_one_address_are_limited_together(self):
        with Server("--max-sessions-per-client", "2", "--max-frame-cost", "0", datasets=(SPHERE,)) as server:
            a, sa = upgrade(server.port, "127.0.0.1")
            b, sb = upgrade(server.port, "127.0.0.1")
            self.assertEqual((a, b), (101, 101))
            c, sc = upgrade(server.port, "127.0.0.1")
            self.assertEqual(c, 429, "a third session of one client")
            sc.close()
            d, sd = upgrade(server.port, "127.0.0.2")
            self.assertEqual(d, 101, "another address is another client")
            # An HTTP render counts too: refused from the client with two sessions, served from the other one.
            render = {"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}], "width": 64, "height": 48}
            status, s1 = post(server.port, "127.0.0.1", render)
            self.assertEqual(status, 429)
            s1.close()
            status, s2 = post(server.port, "127.0.0.3", render)
            self.assertEqual(status, 200)
            s2.close()
            # A session that ends gives its slot back.
            sa.close()
            deadline = time.monotonic() + 5
            while True:
                e, se = upgrade(server.port, "127.0.0.1")
                if e == 101 or time.monotonic() > deadline:
                    break
                se.close()
                time.sleep(0.05)
            self.assertEqual(e, 101, "the closed session's slot was not given back")
            for s in (sb, sd, se):
                s.close()

    def test_parallel_http_renders_of_one_client_are_bounded(self):
        with Server("--max-sessions-per-client", "3", "--max-frame-cost", "0", "--max-frame-ms", "0",
                    datasets=(SPHERE,)) as server:
            body = {"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}], **EXPENSIVE}
            held = [post(server.port, "127.0.0.5", body, wait=False)[1] for _ in range(3)]
            time.sleep(0.3)  # all three in progress (seconds of work each)
            status, s = post(server.port, "127.0.0.5", body)
            self.assertEqual(status, 429, "a fourth render in progress of one client")
            s.close()
            for h in held:  # hanging up abandons them, and gives the slots back
                h.close()
            cheap = {"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}], "width": 64, "height": 48}
            deadline = time.monotonic() + 5
            while True:
                status, s = post(server.port, "127.0.0.5", cheap)
                s.close()
                if status == 200 or time.monotonic() > deadline:
                    break
                time.sleep(0.05)
            self.assertEqual(status, 200)


class ConnectionCapTest(unittest.TestCase):
    def test_a_connection_over_the_cap_is_closed_at_once_and_the_server_recovers(self):
        with Server("--max-connections", "4", datasets=(SPHERE,)) as server:
            time.sleep(0.2)  # the start-up health checks' connections are gone
            idle = [connect(server.port, "127.0.0.1") for _ in range(4)]
            time.sleep(0.2)
            extra = connect(server.port, "127.0.0.1")
            extra.settimeout(2)
            try:
                got = extra.recv(1)
            except ConnectionResetError:
                got = b""
            self.assertEqual(got, b"", "the fifth connection was not closed")
            extra.close()
            for s in idle:
                s.close()
            time.sleep(0.2)
            status, _, _ = server.http("GET", "/api/health")
            self.assertEqual(status, 200, "the server serves again once connections are closed")


if __name__ == "__main__":
    unittest.main()
