#!/usr/bin/python3
"""Interactive pacing by detail (issue 22, server/include/iso/server/pacing.h) against a real `isowave serve`
($ISOWAVE_BIN) through the reference client over the WebSocket. Which option wins depends on this machine's
costs, so this suite checks what holds whatever the costs: every interactive frame's header says truthfully what
was rendered (`detail`, `lod`, `ratio`, sizes), a request at level 0 under a budget it cannot hold gets coarser
frames (at least the pacer's exploration frames), a fixed level and "fastest" are never changed, the still
follow-up is the request itself at full size, `--pace-detail off` renders only the request's detail, and /metrics
counts the interactive frames by detail. The choice itself is tested deterministically in tests/server
(pacing_test.cpp, scheduler_pacing_test.cpp)."""
import math
import os
import re
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "reliability"))
sys.path.insert(0, os.path.join(HERE, "..", "..", "proto", "clients", "python"))
from common import SPHERE, Server  # noqa: E402
import isowave_client  # noqa: E402

W, H = 640, 480
FRAMES = 24  # the pacer explores at most one option in 8 frames: 24 frames hold at least two explorations
DETAILS = {"requested", "auto_2px", "fastest"}


def orbit(i):
    """A drag: the camera turns 3° a frame around the sphere (48³, centre 23.5)."""
    a = math.radians(30 + 3 * i)
    return {"eye": [23.5 + 150 * math.cos(a), 23.5 + 150 * math.sin(a), 80], "target": [23.5, 23.5, 23.5],
            "up": [0, 0, 1], "fovy": 30}


class PacingTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # A 5 ms budget no 640x480 frame holds on this machine: the pacing has something to choose.
        cls.server = Server("--frame-budget-ms", "5", datasets=(SPHERE,))
        cls.addClassCleanup(cls.server.stop)
        cls.client = isowave_client.Client(f"http://127.0.0.1:{cls.server.port}", timeout=60)
        cls.levels = cls.client.dataset("sphere")["levels"]

    def drag(self, session, n=FRAMES, **fields):
        headers = []
        for i in range(n):
            header, jpeg = session.render(camera=orbit(i), iso=300, width=W, height=H, quality="interactive",
                                          **fields)
            self.assertEqual(header["quality"], "interactive")
            self.assertEqual(isowave_client.jpeg_size(jpeg), (header["width"], header["height"]))
            headers.append(header)
        return headers

    def check_truthful(self, h, allowed):
        """The header describes the frame as rendered."""
        self.assertIn(h["detail"], allowed, h)
        self.assertEqual((h["request_width"], h["request_height"]), (W, H))
        self.assertAlmostEqual(h["ratio"], h["width"] / W, places=9)
        self.assertLessEqual(h["width"], W)
        lod = h["lod"]
        self.assertEqual(sum(lod["levels"]), h["hit_pixels"], h)
        if h["detail"] == "auto_2px":
            self.assertIs(lod["bounded"], True, h)
            self.assertLessEqual(lod["max_px"], 2.0, h)
        elif h["detail"] == "fastest":
            self.assertIs(lod["bounded"], False, h)
            self.assertIsNone(lod["max_px"], h)

    def metric(self, name):
        text = self.server.http("GET", "/metrics")[2].decode()
        m = re.search("^" + re.escape(name) + r" (\S+)$", text, re.M)
        self.assertIsNotNone(m, f"no {name} in /metrics")
        return float(m.group(1))

    def by_detail(self):
        return {d: self.metric(f'isowave_interactive_frames_by_detail_total{{detail="{d}"}}') for d in DETAILS}

    def test_level_zero_gets_coarser_interactive_frames_and_an_exact_still(self):
        before = self.by_detail()
        explored_before = self.metric("isowave_pacing_exploration_frames_total")
        with self.client.ws_session("sphere", timeout=60, reconnect_for=0) as s:
            headers = self.drag(s, level=0)
            still, jpeg = s.next_frame()
        for h in headers:
            self.check_truthful(h, DETAILS)
            if h["detail"] == "requested":  # level 0 as asked: exact
                self.assertEqual((h["lod"]["max_px"], h["level_min"], h["level_max"]), (0, 0, 0), h)
        coarser = [h for h in headers if h["detail"] != "requested"]
        self.assertGreaterEqual(len(coarser), 1, "the budget binds: the pacer must at least measure a coarser level")
        # The still follow-up renders the request itself: level 0, full size, exact.
        self.assertEqual((still["quality"], still["id"], still["detail"]), ("still", headers[-1]["id"], "requested"))
        self.assertEqual((still["width"], still["height"], still["ratio"]), (W, H, 1))
        self.assertEqual((still["lod"]["bounded"], still["lod"]["max_px"], still["level_max"]), (True, 0, 0))
        self.assertEqual(isowave_client.jpeg_size(jpeg), (W, H))
        after = self.by_detail()
        for d in DETAILS:
            self.assertEqual(after[d] - before[d], sum(1 for h in headers if h["detail"] == d), d)
        self.assertGreaterEqual(self.metric("isowave_pacing_exploration_frames_total") - explored_before, 1)

    def test_a_fixed_level_and_fastest_are_never_changed(self):
        self.assertGreaterEqual(self.levels, 2)
        with self.client.ws_session("sphere", timeout=60, reconnect_for=0) as s:
            for fields in ({"level": 1}, {"lod_pixels": "fastest"}):
                with self.subTest(**fields):
                    for h in self.drag(s, **fields):
                        self.check_truthful(h, {"requested"})
                        self.assertIs(h["lod"]["bounded"], False, h)
                        if "level" in fields:
                            self.assertEqual(h["lod"]["levels"][1], h["hit_pixels"], h)

    def test_a_coarse_budget_is_never_made_finer(self):
        # lod_pixels 4 is coarser than auto_2px: only "fastest" is coarser still.
        with self.client.ws_session("sphere", timeout=60, reconnect_for=0) as s:
            for h in self.drag(s, lod_pixels=4):
                self.check_truthful(h, {"requested", "fastest"})
                if h["detail"] == "requested":
                    self.assertLessEqual(h["lod"]["max_px"], 4, h)


class PaceDetailOffTest(unittest.TestCase):
    def test_only_the_resolution_adapts(self):
        with Server("--frame-budget-ms", "5", "--pace-detail", "off", datasets=(SPHERE,)) as server:
            client = isowave_client.Client(f"http://127.0.0.1:{server.port}", timeout=60)
            with client.ws_session("sphere", timeout=60, reconnect_for=0) as s:
                for i in range(FRAMES):
                    h, _ = s.render(camera=orbit(i), iso=300, width=W, height=H, quality="interactive", level=0)
                    self.assertEqual((h["detail"], h["lod"]["max_px"]), ("requested", 0), h)
                    if i >= 8:
                        self.assertLess(h["ratio"], 1, h)


if __name__ == "__main__":
    unittest.main(verbosity=2)
