#!/usr/bin/python3
"""Faults: dataset files missing, truncated or corrupt at first use; a memory budget smaller than one tree;
SIGTERM under full load; SIGKILL and a restart on the same port."""
import gzip
import json
import os
import signal
import sys
import tempfile
import threading
import time
import unittest

import numpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import Server, RawWs, figures, render_msg  # noqa: E402

N = 32
CAMERA = {"eye": [80, -60, 50], "target": [15.5, 15.5, 15.5], "up": [0, 0, 1], "fovy": 40}


BACKOFF_S = 3  # --failure-backoff: a failed dataset is retried after this many seconds


def good_volume_gz():
    x, y, z = numpy.meshgrid(*[numpy.arange(N) - 15.5] * 3, indexing="ij")
    v = numpy.clip(255 - 12 * numpy.sqrt(x * x + y * y + z * z), 0, 255).astype(numpy.uint8)
    return gzip.compress(v.transpose(2, 1, 0).tobytes())  # x fastest


def ws_render(port, dataset, id_=1, camera=CAMERA, iso=150.0, timeout=60):
    ws = RawWs(port, path="/ws?dataset=sphere", timeout=timeout)
    try:
        ws.recv_message()
        ws.send_text(render_msg(id_, width=160, height=120, quality="still", camera=camera, iso=iso, dataset=dataset))
        return ws.recv_message()
    finally:
        ws.close()


class DatasetFaults(unittest.TestCase):
    def test_missing_truncated_corrupt_then_repaired(self):
        tmp = tempfile.TemporaryDirectory(prefix="iso-rel-data-")
        secret_dir = os.path.join(tmp.name, "secret-server-dir")
        os.makedirs(secret_dir)
        good = good_volume_gz()
        files = {name: os.path.join(secret_dir, f"{name}_{N}x{N}x{N}_uint8.raw.gz")
                 for name in ("missing", "trunc", "corrupt")}
        with open(files["trunc"], "wb") as f:
            f.write(good[: len(good) // 2])
        with open(files["corrupt"], "wb") as f:
            f.write(numpy.random.default_rng(3).integers(0, 256, size=len(good), dtype=numpy.uint8).tobytes())
        server = Server("--failure-backoff", str(BACKOFF_S),
                        datasets=["sphere=synth:sphere:48,preload=3"] + [f"{k}={v}" for k, v in files.items()])
        rows = {}
        try:
            for name, path in files.items():
                kind, m = ws_render(server.port, name)
                self.assertEqual(kind, "text", f"{name}: expected an error, got {kind} {m}")
                self.assertEqual(m["type"], "error", m)
                self.assertEqual(m["id"], 1, m)
                self.assertTrue(m["code"] in ("internal", "bad_request"), m)
                self.assertTrue(m["message"], m)
                self.assertNotIn(secret_dir, m["message"], f"{name}: the message shows the server's directory")
                self.assertNotIn(tmp.name, m["message"])
                status, _, body = server.http("POST", "/api/render", json.dumps(
                    {"dataset": name, "camera": CAMERA, "iso": [{"value": 150}], "width": 64, "height": 48}))
                self.assertGreaterEqual(status, 400, body[:200])
                err = json.loads(body)["error"]
                self.assertNotIn(tmp.name, err["message"], f"{name} over HTTP: the message shows the directory")
                rows[name] = {"code": m["code"], "message": m["message"][:160], "http": status}
                # The server and the other datasets carry on.
                kind, m = ws_render(server.port, "sphere", camera=None, iso=300.0)
                self.assertEqual(kind, "frame", f"sphere after {name}'s failure: {m}")
            status, _, body = server.http("GET", "/api/datasets")
            self.assertEqual(status, 200)
            self.assertNotIn(tmp.name, body.decode(), "/api/datasets shows the server's directory")
            # Repair every file. Within --failure-backoff the remembered error is answered (no rebuild on every
            # request); after it, the next request tries again and renders.
            for name, path in files.items():
                with open(path + ".tmp", "wb") as f:
                    f.write(good)
                os.replace(path + ".tmp", path)
            kind, m = ws_render(server.port, "corrupt", id_=2)
            self.assertEqual(kind, "text", f"corrupt within its back-off: {m}")
            time.sleep(BACKOFF_S + 0.2)
            for name, path in files.items():
                kind, m = ws_render(server.port, name, id_=2)
                self.assertEqual(kind, "frame", f"{name} after the file was repaired: {m}")
                self.assertGreater(m["hit_pixels"], 0)
                rows[name]["after_repair"] = "frame"
            self.assertIsNone(server.proc.poll(), "the server died")
            figures(test="faults_dataset", **rows)
        finally:
            server.stop()
            tmp.cleanup()


class MemoryBudget(unittest.TestCase):
    def test_budget_below_one_tree(self):
        server = Server("--memory-budget", "64KiB")
        try:
            outcomes = []
            for i, degree in enumerate((3, 1, 2, 3, 1)):
                ws = RawWs(server.port, timeout=60)
                try:
                    ws.recv_message()
                    ws.send_text(render_msg(i + 1, width=160, height=120, quality="still", degree=degree))
                    kind, m = ws.recv_message()
                finally:
                    ws.close()
                if kind == "frame":
                    outcomes.append("frame")
                    self.assertEqual(m["id"], i + 1)
                else:
                    self.assertEqual(m["type"], "error", m)
                    self.assertTrue(m["message"], "an error without a message")
                    outcomes.append(f"error {m['code']}: {m['message'][:80]}")
                self.assertIsNone(server.proc.poll(), f"the server died at request {i + 1}: {server.stderr_tail()}")
            self.assertEqual(server.http("GET", "/api/health")[0], 200)
            m = server.metrics()
            figures(test="faults_memory_budget", budget_bytes=65536, outcomes=outcomes,
                    resident_bytes=m.get('isowave_dataset_resident_bytes{dataset="sphere"}'))
        finally:
            server.stop()


def load_client(port, stop, counts, i):
    """Interactive renders in a closed loop until stop or the server goes away (bounded: 60 s)."""
    try:
        ws = RawWs(port, timeout=10)
        ws.recv_message()
        rid = 0
        end = time.monotonic() + 60
        while not stop.is_set() and time.monotonic() < end:
            rid += 1
            ws.send_text(render_msg(rid, width=320, height=240, iso=250.0 + (rid + i) % 100))
            while True:
                kind, m = ws.recv_message()
                if kind != "frame" or m["id"] == rid:
                    break
            if kind == "close":
                break
            counts[i] += 1
        ws.close(abort=True)
    except (OSError, ConnectionError, ValueError):
        pass  # the server went away: expected here


class Signals(unittest.TestCase):
    def test_sigterm_under_full_load_exits_0_within_2_s(self):
        server = Server()
        stop = threading.Event()
        counts = [0] * 16
        threads = [threading.Thread(target=load_client, args=(server.port, stop, counts, i), daemon=True)
                   for i in range(16)]
        try:
            for t in threads:
                t.start()
            deadline = time.monotonic() + 20
            while min(counts) == 0 and time.monotonic() < deadline:
                time.sleep(0.1)
            self.assertGreater(min(counts), 0, "not every session was rendering before the signal")
            sessions = server.metric("isowave_sessions")
            t = time.monotonic()
            server.proc.send_signal(signal.SIGTERM)
            try:
                rc = server.proc.wait(10)
            except Exception:
                rc = None
            exit_s = time.monotonic() - t
            figures(test="faults_sigterm", sessions=int(sessions), frames_before=sum(counts),
                    exit_s=round(exit_s, 3), rc=rc)
            self.assertEqual(rc, 0, f"exit status {rc}: {server.stderr_tail()}")
            self.assertLess(exit_s, 2.0, f"SIGTERM under load took {exit_s:.2f} s")
        finally:
            stop.set()
            server.stop()
            for t in threads:
                t.join(15)

    def test_sigkill_then_restart_on_the_same_port(self):
        first = Server()
        port = first.port
        second = None
        try:
            # Connections open at the kill leave the port's sockets in TIME_WAIT/closing states.
            clients = [RawWs(port) for _ in range(4)]
            for c in clients:
                c.recv_message()
                c.send_text(render_msg(1, width=160, height=120, quality="still"))
            t = time.monotonic()
            first.kill()
            for c in clients:
                c.close()
            second = Server(port=port)
            restart_s = time.monotonic() - t
            self.assertEqual(second.port, port)
            status, _, _ = second.http("GET", "/api/health")
            self.assertEqual(status, 200)
            ws = RawWs(port)
            ws.recv_message()
            ws.send_text(render_msg(1, width=160, height=120, quality="still"))
            kind, m = ws.recv_message()
            ws.close()
            self.assertEqual(kind, "frame", m)
            figures(test="faults_sigkill_restart", port_reused=True, restart_to_healthy_s=round(restart_s, 2))
        finally:
            first.stop()
            if second:
                second.stop()


if __name__ == "__main__":
    unittest.main(verbosity=2)
