#!/usr/bin/python3
"""The error-bounded level of detail (issue 22) against a real `isowave serve` ($ISOWAVE_BIN), through the
reference client (proto/clients/python/isowave_client.py) over the WebSocket and HTTP: `lod_pixels` is taken
(a number of pixels or "fastest") and refused naming its field; every frame header carries `lod` (level 0 exact,
auto within its budget, "fastest" unbounded with null errors), also the still follow-up's and over HTTP as
X-Isowave-Lod; /metrics has the frames' error histograms and the hit pixels by level. What the renderer's bound
is worth is tests/renderer's matter: here the server passes on what it reports."""
import json
import os
import re
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "reliability"))
sys.path.insert(0, os.path.join(HERE, "..", "..", "proto", "clients", "python"))
from common import SPHERE, SPHERE_CAMERA, Server  # noqa: E402
import isowave_client  # noqa: E402

W, H = 96, 72
# Far from the sphere: its pixels cover several voxels, so the auto level has coarse levels to choose from.
FAR_CAMERA = {"eye": [400, -300, 260], "target": [23.5, 23.5, 23.5], "up": [0, 0, 1], "fovy": 30}

# (what, lod_pixels as sent, what the message says). Each refused by the parser, naming lod_pixels.
BAD = [
    ("zero", 0, "(0, 64]"),
    ("negative", -1, "(0, 64]"),
    ("over 64", 65, "(0, 64]"),
    ("another word", "slowest", '"fastest"'),
    ("a boolean", True, '"fastest"'),
]


class LodTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server(datasets=(SPHERE,))
        # A class cleanup, not tearDownClass: it also runs when the rest of setUpClass fails.
        cls.addClassCleanup(cls.server.stop)
        cls.client = isowave_client.Client(f"http://127.0.0.1:{cls.server.port}", timeout=60)
        cls.levels = cls.client.dataset("sphere")["levels"]

    def session(self):
        return self.client.ws_session("sphere", timeout=60, reconnect_for=0)

    def check_lod(self, header, bounded):
        lod = header["lod"]
        self.assertEqual(set(lod), {"max_px", "p99_px", "levels", "bounded"}, lod)
        self.assertIs(lod["bounded"], bounded, lod)
        # One entry per level of the tree, counting every hit pixel once (by the level of its first hit).
        self.assertEqual(len(lod["levels"]), self.levels, lod)
        self.assertGreater(header["hit_pixels"], 0)
        self.assertEqual(sum(lod["levels"]), header["hit_pixels"], lod)
        if bounded:
            self.assertIsInstance(lod["max_px"], (int, float))
            self.assertLessEqual(0, lod["p99_px"])
            self.assertLessEqual(lod["p99_px"], lod["max_px"])
        else:
            self.assertIsNone(lod["max_px"])
            self.assertIsNone(lod["p99_px"])
        return lod

    def test_the_tree_has_levels_to_choose_from(self):
        self.assertGreaterEqual(self.levels, 2, "with one level every frame is exact and nothing here is tested")

    def test_level_zero_is_exact(self):
        with self.session() as s:
            header, _ = s.render(camera=FAR_CAMERA, iso=300, width=W, height=H, level=0)
        lod = self.check_lod(header, True)
        self.assertEqual((lod["max_px"], lod["p99_px"]), (0, 0))
        self.assertEqual(lod["levels"][0], header["hit_pixels"])

    def test_auto_stays_within_its_budget(self):
        with self.session() as s:
            for budget in (None, 0.5, 2, 64):
                with self.subTest(budget=budget):
                    header, _ = s.render(camera=FAR_CAMERA, iso=300, width=W, height=H, lod_pixels=budget)
                    lod = self.check_lod(header, True)
                    # The renderer keeps a coarse hit only while its projected error is within the budget.
                    self.assertLessEqual(lod["max_px"], 0.5 if budget is None else budget, lod)

    def test_fastest_has_no_bound(self):
        with self.session() as s:
            for fastest in ("fastest", float("inf")):
                with self.subTest(fastest=fastest):
                    header, _ = s.render(camera=FAR_CAMERA, iso=300, width=W, height=H, lod_pixels=fastest)
                    lod = self.check_lod(header, False)
                    # This far away the pixel footprint alone picks a coarse level.
                    self.assertGreater(sum(lod["levels"][1:]), 0, lod)
            # A fixed coarser level measures no error either.
            header, _ = s.render(camera=FAR_CAMERA, iso=300, width=W, height=H, level=1)
            lod = self.check_lod(header, False)
            self.assertEqual(lod["levels"][1], header["hit_pixels"])

    def test_the_still_follow_up_keeps_the_budget_and_reports_it(self):
        with self.session() as s:
            fast, _ = s.render(camera=FAR_CAMERA, iso=300, width=160, height=120, quality="interactive",
                               lod_pixels="fastest")
            still, _ = s.next_frame()
            self.assertEqual((fast["quality"], still["quality"], still["id"]), ("interactive", "still", fast["id"]))
            self.check_lod(fast, False)
            self.check_lod(still, False)

    def test_bad_budgets_are_refused_naming_lod_pixels(self):
        with self.session() as s:
            for what, value, says in BAD:
                with self.subTest(what, over="websocket"):
                    with self.assertRaises(isowave_client.IsowaveError) as caught:
                        s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, lod_pixels=value)
                    self.assertEqual((caught.exception.code, caught.exception.field), ("bad_request", "lod_pixels"))
                    self.assertIn(says, caught.exception.message)
            header, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, lod_pixels=1)
            self.check_lod(header, True)  # the session goes on
        for what, value, says in BAD:
            for call in ("render", "pick"):
                with self.subTest(what, over=call):
                    with self.assertRaises(isowave_client.IsowaveError) as caught:
                        getattr(self.client, call)("sphere", SPHERE_CAMERA, 300, W, H, lod_pixels=value)
                    self.assertEqual((caught.exception.status, caught.exception.field), (400, "lod_pixels"))

    def test_http_render_carries_lod_as_a_header(self):
        self.client.render("sphere", FAR_CAMERA, 300, W, H, level=0)
        exact = self.client.last_lod
        self.assertEqual(json.loads(self.client.last_headers["x-isowave-lod"]), exact)
        self.assertEqual((exact["bounded"], exact["max_px"]), (True, 0))
        self.assertEqual(len(exact["levels"]), self.levels)
        self.client.render("sphere", FAR_CAMERA, 300, W, H, lod_pixels=0.5)
        self.assertTrue(self.client.last_lod["bounded"])
        self.assertLessEqual(self.client.last_lod["max_px"], 0.5)
        self.client.render("sphere", FAR_CAMERA, 300, W, H, lod_pixels="fastest")
        self.assertEqual(self.client.last_lod["bounded"], False)
        self.assertIsNone(self.client.last_lod["max_px"])

    def test_metrics_count_the_frames_error_and_hit_pixels_by_level(self):
        with self.session() as s:
            s.render(camera=FAR_CAMERA, iso=300, width=W, height=H, level=0)
            s.render(camera=FAR_CAMERA, iso=300, width=W, height=H, lod_pixels=0.5)
            s.render(camera=FAR_CAMERA, iso=300, width=W, height=H, lod_pixels="fastest")
        text = self.server.http("GET", "/metrics")[2].decode()

        def value(line_start):
            m = re.search("^" + re.escape(line_start) + r" (\S+)$", text, re.M)
            self.assertIsNotNone(m, f"no {line_start} in /metrics")
            return float(m.group(1))

        for name in ("isowave_frame_lod_max_pixels", "isowave_frame_lod_p99_pixels"):
            self.assertIn(f"# TYPE {name} histogram", text)
            self.assertGreaterEqual(value(f"{name}_count"), 2)
            # The exact frame is in the le="0" bucket; every bounded frame of the default budget within 0.5 px.
            self.assertGreaterEqual(value(f'{name}_bucket{{le="0"}}'), 1)
            self.assertGreaterEqual(value(f'{name}_bucket{{le="0.5"}}'), 2)
        self.assertGreaterEqual(value("isowave_frames_lod_unbounded_total"), 1)
        self.assertGreater(value('isowave_hit_pixels_by_level_total{level="0"}'), 0)
        self.assertIn(f'isowave_hit_pixels_by_level_total{{level="{self.levels - 1}"}}', text)


if __name__ == "__main__":
    unittest.main(verbosity=2)
