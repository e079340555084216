#!/usr/bin/python3
"""SIGINT (stop now: SIGTERM drains first, tests/deploy/test_drain.py) at the worst moments, against a real
`isowave serve` ($ISOWAVE_BIN): during a tree build, during an HTTP render and while frames are being uploaded to a
client that does not read. Each time the server exits 0 within 2 s, and its log shows the staged shutdown (builds
cancelled, scheduler stopped, connections closed). Under the
ASan build (deploy/sanitize.sh) a use-after-free or leak in that order would also end it non-zero."""
import json
import os
import signal
import socket
import sys
import threading
import time
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "reliability"))
from common import SPHERE, SPHERE_CAMERA, NEAR_CAMERA, RawWs, Server  # noqa: E402

EXIT_LIMIT_S = 2.0
EXPENSIVE = dict(roots="march", march_step=1 / 64, precision="double", culling=False, width=960, height=960)


def wait_for_log(server, text, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with open(server.stderr_path, "rb") as f:
            if text in f.read().decode(errors="replace"):
                return
        time.sleep(0.02)
    raise AssertionError(f"no '{text}' in the log: {server.stderr_tail(800)}")


def post_in_background(server, body):
    """A render request on a socket of its own, left waiting for its answer (the server may die first)."""
    s = socket.create_connection(("127.0.0.1", server.port), timeout=30)
    data = json.dumps(body).encode()
    s.sendall(b"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
              b"Content-Length: " + str(len(data)).encode() + b"\r\n\r\n" + data)

    def drain():
        try:
            while s.recv(65536):
                pass
        except OSError:
            pass
    t = threading.Thread(target=drain, daemon=True)
    t.start()
    return s


class ShutdownTest(unittest.TestCase):
    def terminate_and_check(self, server, what):
        t0 = time.monotonic()
        server.proc.send_signal(signal.SIGINT)
        try:
            rc = server.proc.wait(10)
        except Exception:
            server.proc.kill()
            raise
        took = time.monotonic() - t0
        log = server.stderr_tail(20000)
        print(f"\nSIGINT {what}: exit {rc} after {took * 1e3:.0f} ms", file=sys.stderr)
        self.assertEqual(rc, 0, f"SIGINT {what}: exit status {rc}: {log[-1500:]}")
        self.assertLess(took, EXIT_LIMIT_S, f"SIGINT {what} took {took:.2f} s")
        for stage in ("shutdown: cancelling builds", "shutdown: stopping the scheduler", "shutdown: done"):
            self.assertIn(stage, log, what)
        return log

    def test_during_a_tree_build(self):
        # A 256³ volume, degree 3, not preloaded: the first render starts a build of a few seconds.
        server = Server(datasets=("big=synth:sphere:256",), log_level="info")
        try:
            s = post_in_background(server, {"dataset": "big", "camera": SPHERE_CAMERA, "iso": [{"value": 300}],
                                            "width": 64, "height": 48})
            wait_for_log(server, "build progress: big degree 3")
            log = self.terminate_and_check(server, "during a build")
            self.assertIn("build cancelled: big degree 3", log)
            self.assertNotIn("build done: big", log, "the build ran to its end")
            s.close()
        finally:
            server.stop()

    def test_during_an_http_render(self):
        server = Server("--max-frame-cost", "0", "--max-frame-ms", "0", datasets=(SPHERE,), log_level="info")
        try:
            s = post_in_background(server, {"dataset": "sphere", "camera": SPHERE_CAMERA, "iso": [{"value": 300}],
                                            **EXPENSIVE})
            time.sleep(0.5)  # rendering: seconds of work
            self.terminate_and_check(server, "during an HTTP render")
            s.close()
        finally:
            server.stop()

    def test_while_frames_are_uploaded_to_a_client_that_does_not_read(self):
        server = Server(datasets=(SPHERE,), log_level="info")
        try:
            ws = RawWs(server.port, rcvbuf=4096)
            for i in range(1, 6):  # 2048² stills of a near view: megabytes the client never reads
                ws.send_text(json.dumps({"type": "render", "id": i, "camera": NEAR_CAMERA, "iso": [{"value": 300}],
                                         "width": 2048, "height": 2048, "quality": "still", "jpeg_quality": 100}))
            time.sleep(2.0)  # rendered and stuck in the socket by now
            self.terminate_and_check(server, "while uploading frames")
            ws.sock.close()
        finally:
            server.stop()


if __name__ == "__main__":
    unittest.main()
