#!/usr/bin/env python3
"""isowave's ray-cast frame against VTK's mesh pipeline on the same CPU (issue 22's target: ≥ 6×), side by side.

VTK: vtkFlyingEdges3D extracts the isosurface of the raw samples (its normals from the samples' gradient), and
vtkPolyDataMapper draws the triangles in an 800×600 window, one sample per pixel, through Mesa's llvmpipe
(software OpenGL, in Xvfb); a frame is one Render() of an orbit step plus the read-back of its pixels (a server
would encode them). isowave: `isowave render --repeat R` at the same camera (CONVENTIONS §4: eye, target, up +z,
fovy), its frame_ms median. The two alternate for --rounds rounds; the reported ratio is the median of the
per-round ratios, with their range. The extraction (a new isovalue means a new mesh) is timed too: isowave needs
none.

Needs, beyond the project's test packages (not installed by deploy/install-deps.sh; only this benchmark uses
them): apt-get install --no-install-recommends python3-vtk9 xvfb xauth. Run it under Xvfb:

    xvfb-run -a -s "-screen 0 1024x768x24" /usr/bin/python3 bench/vtk_compare.py build/isowave [--rounds 5]
        [--repeat 9] [--degree 3] [--images DIR] [--out bench/results/vtk_compare.json]
"""
import argparse
import gzip
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FOOT = ROOT.parent / "shared/data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz"
# The orbit frame: the front view of the 256³ foot.
EYE, TARGET, FOVY, ISO, SIZE = (127.5, -725.6, 127.5), (127.5, 127.5, 127.5), 30.0, 40.0, (800, 600)


def vtk_scene(samples, frames, png=None):
    import vtk
    from vtk.util import numpy_support

    image = vtk.vtkImageData()
    image.SetDimensions(*samples.shape[::-1])  # x fastest, as the raw file and CONVENTIONS §1
    image.SetSpacing(1, 1, 1)
    image.SetOrigin(0, 0, 0)
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(samples.ravel(), deep=True))
    edges = vtk.vtkFlyingEdges3D()
    edges.SetInputData(image)
    edges.SetValue(0, ISO)
    edges.ComputeNormalsOn()
    t = time.perf_counter()
    edges.Update()
    extract_ms = (time.perf_counter() - t) * 1e3
    mesh = edges.GetOutput()

    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputData(mesh)
    mapper.ScalarVisibilityOff()
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    renderer = vtk.vtkRenderer()
    renderer.AddActor(actor)
    window = vtk.vtkRenderWindow()
    # One sample per pixel, as isowave casts one ray per pixel (VTK's default of 4 multisamples took about 3.5×
    # as long on llvmpipe).
    window.SetMultiSamples(0)
    window.SetOffScreenRendering(1)
    window.AddRenderer(renderer)
    window.SetSize(*SIZE)
    camera = renderer.GetActiveCamera()
    camera.SetPosition(*EYE)
    camera.SetFocalPoint(*TARGET)
    camera.SetViewUp(0, 0, 1)
    camera.SetViewAngle(FOVY)
    renderer.ResetCameraClippingRange()
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(window)
    grab.ReadFrontBufferOff()
    grab.ShouldRerenderOff()  # read what the timed Render() drew; by default the filter renders again
    window.Render()  # the first frame uploads the mesh: not timed
    info = window.ReportCapabilities()
    renderer_line = next((l for l in info.splitlines() if "OpenGL renderer" in l), "").strip()
    times = []
    for f in range(frames):
        camera.Azimuth(0.5 if f % 2 == 0 else -0.5)  # a new view each frame, back and forth about the front view
        t = time.perf_counter()
        window.Render()
        grab.Modified()
        grab.Update()
        times.append((time.perf_counter() - t) * 1e3)
    if png:  # the last frame, to check that both draw the same view
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(png)
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()
    return {"vtk": vtk.vtkVersion.GetVTKVersion(), "extract_ms": extract_ms, "triangles": mesh.GetNumberOfCells(), "frame_ms": statistics.median(times),
            "opengl": renderer_line}


def isowave_frame(binary, degree, repeat, tmp, png):
    stats = os.path.join(tmp, "stats.json")
    cmd = [binary, "render", str(FOOT), "--degree", str(degree), "--iso", f"{ISO:g}", "--size", f"{SIZE[0]}x{SIZE[1]}",
           "--eye", ",".join(map(str, EYE)), "--target", ",".join(map(str, TARGET)), "--fovy", f"{FOVY:g}",
           "--repeat", str(repeat), "--out", png, "--stats", stats]
    subprocess.run(cmd, check=True, capture_output=True)
    return json.load(open(stats))["frame_ms"]["median"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=9, help="frames per round, each side")
    ap.add_argument("--degree", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "bench/results/vtk_compare.json"))
    ap.add_argument("--images", help="folder for the last round's frames, vtk.png and isowave.png")
    a = ap.parse_args()
    if a.rounds < 1 or a.repeat < 1:
        sys.exit("vtk_compare.py: --rounds and --repeat must be at least 1")
    if not os.environ.get("DISPLAY"):
        sys.exit("vtk_compare.py: no DISPLAY; run it under xvfb-run (see --help)")
    samples = np.frombuffer(gzip.decompress(FOOT.read_bytes()), dtype=np.uint8).reshape(256, 256, 256)
    rounds = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            last = a.images and r == a.rounds - 1
            if last:
                os.makedirs(a.images, exist_ok=True)
            vtk_row = vtk_scene(samples, a.repeat, os.path.join(a.images, "vtk.png") if last else None)
            iso_ms = isowave_frame(a.binary, a.degree, a.repeat, tmp,
                                   os.path.join(a.images if last else tmp, "isowave.png"))
            rounds.append({"vtk": vtk_row, "isowave_ms": iso_ms, "ratio": vtk_row["frame_ms"] / iso_ms})
            print(f"round {r}: vtk {vtk_row['frame_ms']:.1f} ms (extract {vtk_row['extract_ms']:.0f} ms), "
                  f"isowave {iso_ms:.1f} ms, ratio {rounds[-1]['ratio']:.2f}", file=sys.stderr)
    ratios = [x["ratio"] for x in rounds]
    report = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "degree": a.degree, "iso": ISO,
              "size": list(SIZE), "eye": EYE, "target": TARGET, "fovy": FOVY, "repeat": a.repeat,
              "vtk": rounds[0]["vtk"]["vtk"], "opengl": rounds[0]["vtk"]["opengl"], "triangles": rounds[0]["vtk"]["triangles"],
              "vtk_frame_ms_median": statistics.median(x["vtk"]["frame_ms"] for x in rounds),
              "vtk_extract_ms_median": statistics.median(x["vtk"]["extract_ms"] for x in rounds),
              "isowave_frame_ms_median": statistics.median(x["isowave_ms"] for x in rounds),
              "ratio_median": statistics.median(ratios), "ratio_range": [min(ratios), max(ratios)], "rounds": rounds}
    Path(a.out).write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps({k: v for k, v in report.items() if k != "rounds"}, indent=1), file=sys.stderr)


if __name__ == "__main__":
    main()
