#!/usr/bin/python3
"""A drain in a fleet: three isowave servers behind HAProxy (deploy/cluster-local.sh), one session rendering on each
of 12 datasets, and a script's expensive still in flight on the instance holding the most. SIGTERM that instance:
its health says `draining` (503) at once, it refuses a new WebSocket with 503, its sessions get close code 1012 and
are served by another instance within 3 s, new sessions of its datasets land elsewhere, the still in flight is
answered in full, and the process exits 0 by itself."""
import json
import os
import signal
import sys
import threading
import time
import unittest
import urllib.request
from collections import Counter

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fleet import CAMERA, Driver, Fleet, figures, percentile  # noqa: E402

GAP_LIMIT_S = 3.0
# Seconds of work on one core: the still is still rendering when the drain starts.
EXPENSIVE = dict(roots="march", march_step=1 / 64, precision="double", culling=False, width=960, height=960)


class DrainTest(unittest.TestCase):
    def test_sigterm_drains_one_instance(self):
        fleet = Fleet("haproxy", extra=("--max-frame-cost", "0", "--max-frame-ms", "0", "--drain-timeout", "60"))
        drivers = []
        try:
            # Where the proxy sends each dataset, from an HTTP render of each.
            client = fleet.client()
            home = {}
            for d in fleet.datasets:
                client.render(d, CAMERA, 300, 32, 24)
                home[d] = client.last_headers["x-isowave-instance"]
            victim = Counter(home.values()).most_common(1)[0][0]
            moved = sorted(d for d, i in home.items() if i == victim)
            # Started again by this test, so that its exit status can be read; then back in the proxy's hash.
            fleet.signal(victim, signal.SIGINT)
            fleet.wait_exit(victim, 10)
            fleet.restart(victim)
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                client.render(moved[0], CAMERA, 300, 32, 24)
                if client.last_headers["x-isowave-instance"] == victim:
                    break
                time.sleep(0.1)
            self.assertEqual(client.last_headers["x-isowave-instance"], victim, "the restarted server got no work")

            for d in fleet.datasets:
                drivers.append(Driver(fleet, d))
            for dr in drivers:
                dr.start()
            for dr in drivers:
                self.assertTrue(dr.ready.wait(60), f"{dr.dataset}: no first frame")
            self.assertEqual({dr.dataset: dr.instance() for dr in drivers}, home)

            # The still in flight, straight to the victim (a script on its box).
            answer = {}

            def still():
                body = dict(dataset=fleet.datasets[0], camera=CAMERA, iso=[{"value": 300}], **EXPENSIVE)
                req = urllib.request.Request(f"http://127.0.0.1:{fleet.instances[victim]['port']}/api/render",
                                             data=json.dumps(body).encode(), method="POST",
                                             headers={"Content-Type": "application/json"})
                t = time.monotonic()
                try:
                    with urllib.request.urlopen(req, timeout=120) as r:
                        answer.update(status=r.status, jpeg=r.read()[:2], s=time.monotonic() - t,
                                  alive_when_answered=fleet.alive(victim))
                except Exception as e:  # noqa: BLE001: the test reports it
                    answer.update(status=getattr(e, "code", repr(e)), s=time.monotonic() - t)
            t_still = threading.Thread(target=still, daemon=True)
            t_still.start()
            time.sleep(0.3)
            self.assertTrue(t_still.is_alive(), f"the still was answered before the drain: {answer}")

            t_term = time.monotonic()
            fleet.signal(victim, signal.SIGTERM)
            time.sleep(0.2)
            status, health = fleet.health(victim)
            self.assertEqual((status, health["state"]), (503, "draining"), health)
            self.assertTrue(t_still.is_alive(), f"the still was answered too soon to test the drain: {answer}")
            # A new WebSocket straight to it is refused (behind the proxy, retried on another server).
            self.assertEqual(self.raw_upgrade_status(fleet.instances[victim]["port"], moved[0]), 503)
            time.sleep(GAP_LIMIT_S)
            gaps = []
            for dr in drivers:
                self.assertEqual(dr.errors, [], dr.dataset)
                if home[dr.dataset] == victim:
                    self.assertEqual(dr.session.last_close[0], 1012, dr.dataset)
                    gap = dr.gap_after(t_term, away_from=victim)
                    self.assertIsNotNone(gap, f"{dr.dataset}: no frame from another instance after the drain began")
                    self.assertNotIn(victim, dr.instances_after(t_term + gap), dr.dataset)
                    gaps.append(gap)
                else:
                    self.assertEqual(dr.session.reconnects, 0, f"{dr.dataset} on another instance was disturbed")
            self.assertEqual(len(gaps), len(moved))
            self.assertLess(max(gaps), GAP_LIMIT_S)
            with fleet.session(moved[0], reconnect_for=0) as s:
                header, _ = s.render(camera=CAMERA, iso=300, width=32, height=24)
                self.assertNotEqual(header["instance"], victim, "a new session went to the draining instance")
            t_still.join(120)
            self.assertEqual(answer.get("status"), 200, f"the still in flight was not answered in full: {answer}")
            self.assertEqual(answer.get("jpeg"), b"\xff\xd8")
            rc = fleet.wait_exit(victim, 10)
            exit_after = time.monotonic() - t_term
            self.assertTrue(answer["alive_when_answered"], "it exited before the still was answered")
            self.assertEqual(rc, 0, fleet.tail(victim + ".restart.log"))
            figures(test="deploy_drain", sessions_moved=len(gaps), gap_p50_ms=round(percentile(gaps, 0.5) * 1e3),
                    gap_max_ms=round(max(gaps) * 1e3), still_s=round(answer["s"], 2),
                    exit_after_sigterm_s=round(exit_after, 2))
        except BaseException:
            fleet.print_logs()
            raise
        finally:
            for dr in drivers:
                dr.stop_event.set()
            for dr in drivers:
                dr.join(40)
            fleet.stop()

    @staticmethod
    def raw_upgrade_status(port, dataset):
        import socket
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.sendall((f"GET /ws?dataset={dataset} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                       "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                       "Sec-WebSocket-Version: 13\r\n\r\n").encode())
            line = s.recv(4096).split(b"\r\n", 1)[0].decode()
        return int(line.split()[1])


if __name__ == "__main__":
    unittest.main(verbosity=2)
