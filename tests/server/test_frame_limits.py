#!/usr/bin/python3
"""What one frame may cost, against a real `isowave serve` ($ISOWAVE_BIN): a march step finer than 1/64 voxel and
a frame estimated over --max-frame-cost are refused before any work, a frame past --max-frame-ms is stopped and
answered with an error that says so, and a WebSocket or an HTTP client closed during an expensive frame stops it
within 50 ms (measured from the close to the server's log line). The server serves on after each."""
import asyncio
import datetime
import json
import os
import socket
import sys
import time
import unittest

import websockets

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import SPHERE, SPHERE_CAMERA, Server, render_msg  # noqa: E402


def body(**extra):
    b = {"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}], "width": 64, "height": 48}
    b.update(extra)
    return json.dumps(b)


# About 1e10 cost units (1024² pixels × 5300 samples per ray × 2): seconds on the CPU.
EXPENSIVE = dict(roots="march", march_step=1 / 64, precision="double", culling=False, width=1024, height=1024)


class LimitCase(unittest.TestCase):
    extra_args = ()
    log_level = "warn"

    def setUp(self):
        self.server = Server(*self.extra_args, datasets=(SPHERE,), log_level=self.log_level)

    def tearDown(self):
        self.server.stop()

    def render(self, **extra):
        t0 = time.monotonic()
        status, headers, answer = self.server.http("POST", "/api/render", body(**extra), timeout=60)
        return status, headers, answer, time.monotonic() - t0

    def assert_still_serves(self):
        status, headers, answer, _ = self.render()
        self.assertEqual(status, 200, answer[:200])
        self.assertEqual(headers["Content-Type"], "image/jpeg")


class RefusalTest(LimitCase):
    def test_a_finer_march_step_than_one_64th_voxel_is_too_large(self):
        status, _, answer, _ = self.render(roots="march", march_step=0.001)
        self.assertEqual(status, 413, answer[:200])
        err = json.loads(answer)["error"]
        self.assertEqual((err["code"], err["field"]), ("too_large", "march_step"))
        self.assert_still_serves()

    def test_a_frame_estimated_over_the_cost_limit_is_refused_at_once(self):
        status, _, answer, elapsed = self.render(**{**EXPENSIVE, "width": 4096, "height": 4096})
        self.assertEqual(status, 413, answer[:200])
        err = json.loads(answer)["error"]
        self.assertEqual((err["code"], err["field"]), ("too_large", "march_step"))
        self.assertIn("--max-frame-cost", err["message"])
        self.assertLess(elapsed, 2.0, "refused before rendering")
        self.assert_still_serves()


class DeadlineTest(LimitCase):
    extra_args = ("--max-frame-ms", "300", "--max-frame-cost", "0")

    def test_a_frame_past_its_deadline_is_stopped_and_answered_with_an_error(self):
        status, _, answer, elapsed = self.render(**EXPENSIVE)
        self.assertEqual(status, 413, answer[:200])
        err = json.loads(answer)["error"]
        self.assertEqual(err["code"], "too_large")
        self.assertIn("--max-frame-ms", err["message"])
        print(f"\nthe 300 ms deadline answered after {elapsed * 1e3:.0f} ms", file=sys.stderr)
        self.assertLess(elapsed, 1.5, "the deadline must stop the frame soon after 300 ms")
        self.assert_still_serves()


class CancelTest(LimitCase):
    """A client that goes away mid-frame stops its frame within 50 ms: measured from the moment the test closed the
    socket to the server's "frame cancelled" log line (both wall-clock time on this machine, the log's to the ms).
    The next client's queue time would not show it: frames of different clients interleave in slices anyway."""
    extra_args = ("--max-frame-cost", "0", "--max-frame-ms", "0")
    log_level = "debug"

    def cancelled_after(self, closed_at, timeout=5.0):
        """Seconds from `closed_at` (time.time()) to the first "frame cancelled" line logged after it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with open(self.server.stderr_path, "rb") as f:
                for line in f.read().decode(errors="replace").splitlines():
                    if "frame cancelled" not in line:
                        continue
                    stamp = datetime.datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S.%f").timestamp()
                    if stamp >= closed_at - 0.002:
                        return stamp - closed_at
            time.sleep(0.02)
        self.fail("no 'frame cancelled' line after the client went away: " + self.server.stderr_tail(800))

    def assert_stopped_within_50_ms(self, closed_at, what):
        after = self.cancelled_after(closed_at)
        print(f"\n{what}: the frame stopped {after * 1e3:.0f} ms after the client went away", file=sys.stderr)
        self.assertLess(after, 0.050, what)
        self.assert_still_serves()

    def test_a_closed_websocket_stops_its_frame_within_50_ms(self):
        async def start_and_close():
            async with websockets.connect(f"ws://127.0.0.1:{self.server.port}/ws?dataset=sphere",
                                          max_size=None) as ws:
                await ws.recv()  # hello
                await ws.send(render_msg(1, iso=300.0, quality="still", camera=SPHERE_CAMERA, **EXPENSIVE))
                await asyncio.sleep(0.4)  # rendering by now (seconds of work)
                return time.time()
            # Leaving the block closed the socket.
        closed_at = asyncio.run(asyncio.wait_for(start_and_close(), 30))
        self.assert_stopped_within_50_ms(closed_at, "closed WebSocket")

    def test_a_closed_http_client_stops_its_frame_within_50_ms(self):
        b = body(**EXPENSIVE).encode()
        s = socket.create_connection(("127.0.0.1", self.server.port), timeout=10)
        s.sendall(b"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                  b"Content-Length: " + str(len(b)).encode() + b"\r\n\r\n" + b)
        time.sleep(0.4)  # rendering by now (seconds of work)
        closed_at = time.time()
        s.close()
        self.assert_stopped_within_50_ms(closed_at, "closed HTTP client")


if __name__ == "__main__":
    unittest.main()
