#!/usr/bin/python3
"""Looking inside (issue 21) against a real `isowave serve` ($ISOWAVE_BIN), through the reference client
(proto/clients/python/isowave_client.py) over the WebSocket and HTTP: bad clip planes, crop boxes and colourings
are refused naming their field, the session going on; frame headers carry the legend (also the still follow-up's,
and over HTTP as X-Isowave-Legend); picks carry `cap`; a second dataset on the same grid colours frames and picks
report it (SecondDatasetTest). Nothing here depends on what the cut pictures look like (SecondDatasetTest only
asks that two colourings of one view differ): the per-ray code lands separately, and these assertions hold before
and after it."""
import json
import os
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "reliability"))
sys.path.insert(0, os.path.join(HERE, "..", "..", "proto", "clients", "python"))
from common import SPHERE, SPHERE_CAMERA, Server  # noqa: E402
import isowave_client  # noqa: E402

W, H = 64, 48
# A plane that keeps the whole sphere (x ≤ 1000): a hit in the middle of the frame stays a hit once cuts render.
FAR_PLANE = ("x", 1000.0)

# (what, render fields, field named by the error). Each is refused by the parser, before any rendering.
BAD = [
    ("zero normal", {"clip": [{"normal": [0, 0, 0], "offset": 1}]}, "clip[0].normal"),
    ("non-finite normal element", {"clip": [FAR_PLANE, {"normal": [0, "1", 0], "offset": 0}]}, "clip[1].normal[1]"),
    ("misspelt offset", {"clip": [{"normal": [0, 0, 1], "ofset": 3}]}, "clip[0].ofset"),
    ("both forms in one plane", {"clip": [{"normal": [0, 0, 1], "offset": 3, "axis": "x", "position": 1}]},
     "clip[0].axis"),
    ("unknown axis", {"clip": [("w", 3)]}, "clip[0].axis"),
    ("seven planes", {"clip": [FAR_PLANE] * 7}, "clip"),
    ("crop max below min", {"crop": ([0, 5, 0], [1, 4, 1])}, "crop.max[1]"),
    ("crop misspelt key", {"crop": {"min": [0, 0, 0], "max": [1, 1, 1], "capp": False}}, "crop.capp"),
    ("inside sideways", {"inside": "sideways"}, "inside"),
    ("unknown colouring", {"color_by": "normal"}, "color_by"),
    ("unknown colour map", {"colormap": "jet"}, "colormap"),
    ("reversed colour range", {"color_range": (2, 1)}, "color_range[1]"),
    ("curvature at degree 1", {"color_by": "mean_curvature", "degree": 1}, "color_by"),
]


class LookInsideTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = Server(datasets=(SPHERE,))
        # A class cleanup, not tearDownClass: it also runs when the rest of setUpClass fails.
        cls.addClassCleanup(cls.server.stop)
        cls.client = isowave_client.Client(f"http://127.0.0.1:{cls.server.port}", timeout=60)
        cls.info = cls.client.dataset("sphere")

    def session(self):
        return self.client.ws_session("sphere", timeout=60, reconnect_for=0)

    def test_bad_values_are_refused_naming_their_field_over_the_websocket(self):
        with self.session() as s:
            for what, fields, field in BAD:
                with self.subTest(what):
                    with self.assertRaises(isowave_client.IsowaveError) as caught:
                        s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, **fields)
                    self.assertEqual(caught.exception.code, "bad_request")
                    self.assertEqual(caught.exception.field, field)
                    self.assertTrue(caught.exception.message.startswith(field), caught.exception.message)
            # The session goes on: a good request with every field is rendered.
            header, jpeg = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, clip=[FAR_PLANE],
                                    crop=([-1, -1, -1], [48, 48, 48]), inside="below", color_by="value",
                                    colormap="grey", color_range=(0, 600))
            self.assertEqual((header["width"], header["height"]), (W, H))
            self.assertTrue(jpeg.startswith(b"\xff\xd8"))

    def test_bad_values_are_refused_naming_their_field_over_http(self):
        for what, fields, field in BAD:
            for call in ("render", "pick"):
                with self.subTest(what, call=call):
                    with self.assertRaises(isowave_client.IsowaveError) as caught:
                        getattr(self.client, call)("sphere", SPHERE_CAMERA, 300, W, H, **fields)
                    self.assertEqual((caught.exception.status, caught.exception.code), (400, "bad_request"))
                    self.assertEqual(caught.exception.field, field)

    def test_the_frame_header_carries_the_legend(self):
        lo, hi = self.info["value_range"]
        finest = min(self.info["spacing"])
        with self.session() as s:
            plain, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H)
            self.assertNotIn("legend", plain, "a frame without colouring or caps has the header it always had")
            # A cut that does not cap, in a fixed colour, changes no colour: no legend either.
            nocap, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, clip=[("x", 23.5, False)])
            self.assertNotIn("legend", nocap)

            by_value, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, color_by="value")
            self.assertEqual(by_value["legend"], {"by": "value", "colormap": "viridis", "range": [lo, hi],
                                                  "caps": False, "cap_colormap": "viridis", "cap_range": [lo, hi]})
            capped, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, inside="below",
                                 clip=[("-z", 23.5)])
            legend = capped["legend"]
            self.assertEqual((legend["by"], legend["caps"]), ("fixed", True))
            self.assertEqual((legend["cap_colormap"], legend["cap_range"]), ("grey", [lo, hi]))
            # Mean curvature's auto range is ±1/(4 · finest spacing); a given range is sent back as it is.
            curved, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, color_by="mean_curvature")
            self.assertEqual(curved["legend"]["colormap"], "coolwarm")
            for got, want in zip(curved["legend"]["range"], (-0.25 / finest, 0.25 / finest)):
                self.assertAlmostEqual(got, want, places=12)
            ranged, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, color_by="gaussian_curvature",
                                 color_range=(-0.01, 0.02))
            self.assertEqual(ranged["legend"]["range"], [-0.01, 0.02])

    def test_the_still_follow_up_keeps_the_cut_and_its_legend(self):
        with self.session() as s:
            fast, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=160, height=120, quality="interactive",
                               color_by="value", clip=[("-y", 10.0)])
            still, _ = s.next_frame()
            self.assertEqual((fast["quality"], still["quality"]), ("interactive", "still"))
            self.assertEqual(still["id"], fast["id"])
            for header in (fast, still):
                self.assertEqual(header["legend"]["by"], "value")
                self.assertTrue(header["legend"]["caps"])

    def test_http_render_carries_the_legend_as_a_header(self):
        self.client.render("sphere", SPHERE_CAMERA, 300, W, H, color_by="value")
        legend = json.loads(self.client.last_headers["x-isowave-legend"])
        self.assertEqual(legend["by"], "value")
        self.assertEqual(legend["range"], self.info["value_range"])
        self.client.render("sphere", SPHERE_CAMERA, 300, W, H)
        self.assertNotIn("x-isowave-legend", self.client.last_headers)

    def check_pick(self, p):
        self.assertTrue(p["hit"], p)
        self.assertIsInstance(p["cap"], bool)
        # The curvatures come together, as numbers, or not at all.
        self.assertEqual("mean_curvature" in p, "gaussian_curvature" in p, p)
        for k in ("mean_curvature", "gaussian_curvature"):
            if k in p:
                self.assertIsInstance(p[k], float)

    def test_a_pick_carries_cap(self):
        with self.session() as s:
            s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, clip=[FAR_PLANE], inside="below")
            self.check_pick(s.pick(W // 2, H // 2))
        self.check_pick(self.client.pick("sphere", SPHERE_CAMERA, 300, W, H, clip=[FAR_PLANE], inside="below"))
        # A miss says only that.
        miss = self.client.pick("sphere", SPHERE_CAMERA, 300, W, H, x=0, y=0)
        self.assertFalse(miss["hit"])
        self.assertNotIn("cap", miss)


# A second dataset on the sphere's grid (48³, spacing 1): the ramp 1·i + 0.5·j + 0.25·k (renderer/src/synthetic.cpp),
# and one on another grid (40³).
RAMP = "ramp=synth:ramp:48"
SMALL_RAMP = "small=synth:ramp:40"
# Listed but unreadable (the server starts with a warning): its load error must name second_dataset.
MISSING_FILE = "gone=/nonexistent/isowave-second-dataset.raw,dims=48,48,48"


def ramp_at(voxel):
    i, j, k = voxel
    return 1.0 * i + 0.5 * j + 0.25 * k


class SecondDatasetTest(unittest.TestCase):
    """Colouring by a second dataset on the same grid, and picks reporting it (protocol.md "Second dataset")."""

    @classmethod
    def setUpClass(cls):
        cls.server = Server(datasets=(SPHERE, RAMP, SMALL_RAMP, MISSING_FILE))
        # A class cleanup, not tearDownClass: it also runs when the rest of setUpClass fails.
        cls.addClassCleanup(cls.server.stop)
        cls.client = isowave_client.Client(f"http://127.0.0.1:{cls.server.port}", timeout=60)
        cls.ramp = cls.client.dataset("ramp")

    def session(self):
        return self.client.ws_session("sphere", timeout=60, reconnect_for=0)

    def good_frame(self, s):
        header, jpeg = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H)
        self.assertEqual((header["width"], header["height"]), (W, H))
        self.assertTrue(jpeg.startswith(b"\xff\xd8"))

    def test_a_frame_coloured_by_the_second_dataset_says_so_and_differs(self):
        lo, hi = self.ramp["value_range"]
        with self.session() as s:
            by_value, value_jpeg = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, color_by="value",
                                            second_dataset="ramp")
            second, second_jpeg = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H,
                                           color_by="second_dataset", second_dataset="ramp")
            self.assertEqual(second["legend"], {"by": "second_dataset", "colormap": "viridis", "range": [lo, hi],
                                                "caps": False, "cap_colormap": "viridis", "cap_range": [lo, hi]})
            self.assertEqual(by_value["legend"]["by"], "value")
            self.assertNotEqual(by_value["legend"]["range"], [lo, hi], "the sphere's range is not the ramp's")
            self.assertNotEqual(second_jpeg, value_jpeg, "the second field's colours are not the field's own")
            # A cut's caps show the second field through the same map and range.
            capped, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, inside="below",
                                 clip=[("-z", 23.5)], color_by="second_dataset", second_dataset="ramp")
            self.assertEqual((capped["legend"]["caps"], capped["legend"]["cap_colormap"], capped["legend"]["cap_range"]),
                             (True, "viridis", [lo, hi]))
        # Over HTTP: the same legend as a header.
        self.client.render("sphere", SPHERE_CAMERA, 300, W, H, color_by="second_dataset", second_dataset="ramp")
        legend = json.loads(self.client.last_headers["x-isowave-legend"])
        self.assertEqual((legend["by"], legend["range"]), ("second_dataset", [lo, hi]))

    def test_the_still_follow_up_keeps_the_second_dataset(self):
        with self.session() as s:
            fast, _ = s.render(camera=SPHERE_CAMERA, iso=300, width=160, height=120, quality="interactive",
                               color_by="second_dataset", second_dataset="ramp")
            still, _ = s.next_frame()
            self.assertEqual((fast["quality"], still["quality"]), ("interactive", "still"))
            for header in (fast, still):
                self.assertEqual((header["legend"]["by"], header["legend"]["range"]),
                                 ("second_dataset", self.ramp["value_range"]))

    def check_second_value(self, p):
        self.assertTrue(p["hit"], p)
        self.assertIn("second_value", p)
        self.assertAlmostEqual(p["second_value"], ramp_at(p["voxel"]), delta=1e-3)
        # The sphere's own value is there too (≈ the isovalue), and it is not the ramp's.
        self.assertAlmostEqual(p["value"], 300, delta=1.0)

    def test_a_pick_reports_the_second_value(self):
        with self.session() as s:
            # Any colouring: the pick reports the second field whenever the request names one.
            s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, second_dataset="ramp")
            self.check_second_value(s.pick(W // 2, H // 2))
            s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, color_by="second_dataset",
                     second_dataset="ramp")
            self.check_second_value(s.pick(W // 2 + 5, H // 2 - 3))
            # A request without it: no second_value.
            s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H)
            self.assertNotIn("second_value", s.pick(W // 2, H // 2))
        self.check_second_value(self.client.pick("sphere", SPHERE_CAMERA, 300, W, H, second_dataset="ramp"))
        self.assertNotIn("second_value", self.client.pick("sphere", SPHERE_CAMERA, 300, W, H))

    def test_bad_second_datasets_are_refused_naming_it_and_the_session_goes_on(self):
        cases = [
            ("another grid", {"second_dataset": "small", "color_by": "second_dataset"}, "bad_request", "its grid"),
            ("another grid, not coloured by it", {"second_dataset": "small"}, "bad_request", "its grid"),
            ("unknown", {"second_dataset": "nosuch", "color_by": "second_dataset"}, "unknown_dataset", "nosuch"),
            ("unreadable", {"second_dataset": "gone", "color_by": "second_dataset"}, "bad_request",
             "isowave-second-dataset.raw"),
            ("missing", {"color_by": "second_dataset"}, "bad_request", "is required"),
            ("not a name", {"second_dataset": "../ramp"}, "bad_request", "characters"),
        ]
        with self.session() as s:
            for what, fields, code, says in cases:
                with self.subTest(what):
                    with self.assertRaises(isowave_client.IsowaveError) as caught:
                        s.render(camera=SPHERE_CAMERA, iso=300, width=W, height=H, **fields)
                    self.assertEqual(caught.exception.code, code)
                    self.assertEqual(caught.exception.field, "second_dataset")
                    self.assertIn(says, caught.exception.message)
                    self.assertNotIn("/nonexistent", caught.exception.message, "a server path reached a client")
                    self.good_frame(s)  # none of these hurts the session
            # A pick after a refused render picks in the last good frame's view.
            self.assertNotIn("second_value", s.pick(W // 2, H // 2))
        for what, fields, code, says in cases:
            for call in ("render", "pick"):
                with self.subTest(what, call=call):
                    with self.assertRaises(isowave_client.IsowaveError) as caught:
                        getattr(self.client, call)("sphere", SPHERE_CAMERA, 300, W, H, **fields)
                    self.assertEqual(caught.exception.code, code)
                    self.assertEqual(caught.exception.status, 404 if code == "unknown_dataset" else 400)
                    self.assertEqual(caught.exception.field, "second_dataset")
                    self.assertIn(says, caught.exception.message)
                    self.assertNotIn("/nonexistent", caught.exception.message, "a server path reached a client")
        self.client.render("sphere", SPHERE_CAMERA, 300, W, H)  # the server goes on


if __name__ == "__main__":
    unittest.main()
