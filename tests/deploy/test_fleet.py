#!/usr/bin/python3
"""Three isowave servers behind HAProxy, then nginx (deploy/cluster-local.sh), 12 datasets, 2 WebSocket sessions per
dataset, every session rendering all the time:

- affinity: both sessions of every dataset land on one instance (consistent hashing on ?dataset=);
- failover: SIGKILL the instance holding the most datasets: only its sessions drop, each is served again by a
  survivor within 3 s (the Python client reconnects through the proxy and restores its view), no session on a
  survivor is disturbed, and no HTTP render gets a 5xx once the proxy has marked the server down;
- the dead server comes back: its datasets' new sessions go back to it, the reconnected sessions stay where they
  are, so those datasets are resident twice until they end.

Each prints its figures as one JSON line (gap p50/p95/max, spread, duplicate builds). PROXY=haproxy|nginx runs one."""
import os
import signal
import sys
import threading
import time
import unittest
import urllib.error
import urllib.request
from collections import Counter, defaultdict

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fleet import CAMERA, Driver, Fleet, figures, ic, percentile  # noqa: E402

GAP_LIMIT_S = 3.0
MARK_DOWN_S = 1.5  # HAProxy: a refused connection marks the server down at once (observe layer4), checks every
#                    500 ms (fall 2) otherwise; nginx: the first failed try marks it failed for fail_timeout


class HttpProbe(threading.Thread):
    """HTTP renders through the proxy, round robin over the datasets: the status and the time of each answer."""

    def __init__(self, fleet):
        super().__init__(daemon=True)
        self.fleet = fleet
        self.results = []  # (start time, status, instance)
        self.stop_event = threading.Event()

    def run(self):
        client = self.fleet.client(timeout=10)
        k = 0
        while not self.stop_event.is_set():
            d = self.fleet.datasets[k % len(self.fleet.datasets)]
            t = time.monotonic()
            try:
                client.render(d, CAMERA, 300, 32, 24)
                status = 200
            except ic.IsowaveError as e:
                status = e.status or 599  # unreachable: counted as a server-side failure
            self.results.append((t, status, client.last_headers.get("x-isowave-instance")))
            k += 1
            time.sleep(0.01)

    def stop(self):
        self.stop_event.set()
        self.join(20)


class FleetTest:
    PROXY = "haproxy"

    def test_affinity_failover_and_return(self):
        fleet = Fleet(self.PROXY)
        drivers = []
        probe = None
        try:
            # The admin API is not for the public address: the proxy refuses it.
            req = urllib.request.Request(fleet.url + "/api/admin/drain", data=b"", method="POST",
                                         headers={"Authorization": "Bearer guess"})
            with self.assertRaises(urllib.error.HTTPError) as refused:
                urllib.request.urlopen(req, timeout=5, context=fleet.ssl)
            self.assertEqual(refused.exception.code, 403)
            self.assertEqual(refused.exception.headers.get("X-Isowave-Instance"), None, "it reached a server")
            for d in fleet.datasets:
                for _ in range(2):
                    drivers.append(Driver(fleet, d))
            for dr in drivers:
                dr.start()
            for dr in drivers:
                self.assertTrue(dr.ready.wait(60), f"{dr.dataset}: no first frame")
            time.sleep(0.5)
            for dr in drivers:
                self.assertEqual(dr.errors, [], dr.dataset)

            # Affinity: every dataset's sessions on one instance.
            by_dataset = defaultdict(set)
            for dr in drivers:
                by_dataset[dr.dataset].add(dr.instance())
            split = {d: sorted(i) for d, i in by_dataset.items() if len(i) != 1}
            self.assertEqual(split, {}, "a dataset's sessions landed on more than one instance")
            home = {d: next(iter(i)) for d, i in by_dataset.items()}
            spread = Counter(home.values())
            self.assertEqual(sum(spread.values()), len(fleet.datasets))

            # Failover: SIGKILL the busiest instance while every session renders and a script renders over HTTP.
            victim = spread.most_common(1)[0][0]
            moved = sorted(d for d, i in home.items() if i == victim)
            before = {n: fleet.builds(n) for n in fleet.instances}
            probe = HttpProbe(fleet)
            probe.start()
            time.sleep(0.5)
            t_kill = time.monotonic()
            fleet.signal(victim, signal.SIGKILL)
            time.sleep(GAP_LIMIT_S + 2)
            gaps = []
            for dr in drivers:
                self.assertEqual(dr.errors, [], f"{dr.dataset} ({home[dr.dataset]})")
                if home[dr.dataset] == victim:
                    gap = dr.gap_after(t_kill, away_from=victim)
                    self.assertIsNotNone(gap, f"{dr.dataset}: no frame from a survivor after the kill")
                    self.assertNotIn(victim, dr.instances_after(t_kill + gap))
                    gaps.append(gap)
                else:
                    self.assertEqual(dr.session.reconnects, 0, f"{dr.dataset} on a survivor was disturbed")
                    self.assertEqual(dr.instances_after(t_kill), {home[dr.dataset]}, dr.dataset)
            failures_after = [(round(t - t_kill, 3), s) for t, s, _ in probe.results
                              if s >= 500 and t > t_kill + MARK_DOWN_S]
            failures_during = [s for t, s, _ in probe.results if s >= 500 and t_kill <= t <= t_kill + MARK_DOWN_S]
            self.assertEqual(failures_after, [], "HTTP renders failed after the proxy marked the server down")
            survivors = [n for n in fleet.instances if n != victim]
            after = {n: fleet.builds(n) for n in survivors}
            # A moved dataset is built once on the survivor its sessions go to; a second survivor building it is a
            # duplicate (a retry that redispatched elsewhere than the hash picks once the server is down).
            rebuilt = {d: [n for n in survivors if after[n].get(d, 0) > before[n].get(d, 0)] for d in moved}
            duplicates = sum(max(0, len(ns) - 1) for ns in rebuilt.values())
            moved_split = {d for d in moved if len({dr.instance() for dr in drivers if dr.dataset == d}) > 1}
            self.assertTrue(all(rebuilt[d] for d in moved), f"a moved dataset was never rebuilt: {rebuilt}")
            self.assertGreater(len(gaps), 0)
            self.assertLess(max(gaps), GAP_LIMIT_S, f"a session waited {max(gaps):.2f} s for a survivor")

            # The dead server returns: new sessions of its datasets go back to it; the old ones stay.
            fleet.restart(victim)
            time.sleep(2.0)  # the proxy sees it up (rise 2 × 500 ms); nginx after fail_timeout
            deadline = time.monotonic() + 10
            back = None
            while time.monotonic() < deadline:
                with fleet.session(moved[0], reconnect_for=0) as s:
                    header, _ = s.render(camera=CAMERA, iso=300, width=32, height=24)
                    back = header.get("instance")
                if back == victim:
                    break
                time.sleep(0.5)
            self.assertEqual(back, victim, "a new session of a moved dataset did not go back to its server")
            twice = []
            for d in moved:
                holders = [n for n in fleet.instances if any(r["dataset"] == d for r in fleet.health(n)[1]["resident"])]
                if len(holders) > 1:
                    twice.append(d)
            stayed = sum(1 for dr in drivers if home[dr.dataset] == victim and dr.instance() != victim)
            figures(test=f"deploy_fleet_{self.PROXY}", instances=3, datasets=len(fleet.datasets),
                    sessions=len(drivers), spread=dict(sorted(spread.items())), killed=victim, moved=len(moved),
                    gap_p50_ms=round(percentile(gaps, 0.5) * 1e3), gap_p95_ms=round(percentile(gaps, 0.95) * 1e3),
                    gap_max_ms=round(max(gaps) * 1e3), http_renders=len(probe.results),
                    http_5xx_before_mark_down=len(failures_during), http_5xx_after=len(failures_after),
                    duplicate_builds=duplicates, moved_datasets_split=len(moved_split),
                    resident_twice_after_return=len(twice), reconnected_sessions_stayed=stayed)
        except BaseException:
            fleet.print_logs()
            raise
        finally:
            if probe is not None:
                probe.stop()
            for dr in drivers:
                dr.stop_event.set()
            for dr in drivers:
                dr.join(40)
            fleet.stop()


class HaproxyFleet(FleetTest, unittest.TestCase):
    PROXY = "haproxy"


class NginxFleet(FleetTest, unittest.TestCase):
    PROXY = "nginx"


if __name__ == "__main__":
    only = os.environ.get("PROXY")
    if only:
        suite = unittest.TestLoader().loadTestsFromTestCase(HaproxyFleet if only == "haproxy" else NginxFleet)
        sys.exit(0 if unittest.TextTestRunner(verbosity=2).run(suite).wasSuccessful() else 1)
    unittest.main(verbosity=2)
