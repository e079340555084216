#!/usr/bin/env bash
# The CUDA backend on a GPU machine, in one go (about five minutes on one H100): builds for the GPU present, then
#   1. isowave info --backends
#   2. parity: the CUDA backend against the CPU backend on every golden case and the synthetic hard cases, float and
#      double (iso_gpu_tests, label gpu)
#   3. frame benchmarks: the 256³ foot and embryo, 1920×1080 and 800×600, degrees 1–3, fixed and auto level, tree
#      upload and resident device bytes (iso_gpu_bench)
#   4. the service on the GPU: still frames end to end (render, readback, JPEG) and 16 concurrent sessions
#      (bench/serve_bench.py with --backend cuda)
# Every log and result goes to $ISO_GPU_BUILD/results; $OUT gets three files: gpu.json (everything), report.md and
# gpu-logs.tgz (all the logs). Copy the first two to bench/results/gpu/ and quote the report in the README. Each
# step's exit status is recorded; the script exits non-zero when any step failed.
#
#   OUT=/tmp/gpu tests/gpu/run.sh [--quick]
# Environment: OUT (default $ISO_GPU_BUILD/results), ISO_GPU_BUILD (default build-gpu), JOBS (default nproc),
# ISO_SHARED_DIR (the shared data and golden folder; default: shared/ in the checkout, else ../shared).
set -uo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$repo"
quick=""
[[ "${1:-}" == "--quick" ]] && quick="--quick"
build=${ISO_GPU_BUILD:-$repo/build-gpu}
out=$build/results
deliver=${OUT:-$out}
jobs=${JOBS:-$(nproc)}
rm -rf "$out"
mkdir -p "$out" "$deliver"
status=0

# The data and the golden references: the parity test, the frame benchmarks and the service benchmarks read them.
shared=""
for d in "${ISO_SHARED_DIR:-}" "$repo/shared" "$repo/../shared"; do
  if [[ -n "$d" && -d "$d/golden" && -d "$d/data" ]]; then shared=$(cd "$d" && pwd); break; fi
done
if [[ -z "$shared" ]]; then
  echo "run.sh: no shared folder with data/ and golden/ (set ISO_SHARED_DIR)" | tee "$deliver/report.md"
  exit 1
fi
export ISO_SHARED_DIR=$shared

# What the build and the scripts need, checked first so that a missing piece is named rather than failing late.
missing=()
for tool in cmake nvcc /usr/bin/python3 pkg-config; do command -v "$tool" >/dev/null || missing+=("$tool"); done
pkg-config --exists libturbojpeg 2>/dev/null || missing+=("libturbojpeg (pkg-config)")
for hdr in boost/beast.hpp spdlog/spdlog.h CLI/CLI.hpp gtest/gtest.h nlohmann/json.hpp; do
  [[ -e /usr/include/$hdr ]] || missing+=("/usr/include/$hdr")
done
if [[ ${#missing[@]} -gt 0 ]]; then
  echo "run.sh: missing on this machine: ${missing[*]} (deploy/install-deps.sh --test installs them)" | tee "$deliver/report.md"
  exit 1
fi
serve_ok=1
/usr/bin/python3 -c "import numpy, websockets" 2>/dev/null || serve_ok=0
step() {  # step NAME COMMAND...: runs it with its output in $out/NAME.log, records the exit status
  local name=$1
  shift
  local t0=$SECONDS
  "$@" >"$out/$name.log" 2>&1
  local rc=$?
  echo "$name: exit $rc in $((SECONDS - t0)) s" | tee -a "$out/steps.txt"
  [[ $rc -eq 0 ]] || status=1
  return $rc
}
: >"$out/steps.txt"

# The GPU present decides the architecture (sm_90 on an H100).
arch=90
if command -v nvidia-smi >/dev/null; then
  cap=$(nvidia-smi --query-gpu=compute_cap --format=csv,noheader 2>/dev/null | head -1 | tr -d ' .')
  [[ -n "$cap" ]] && arch=$cap
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >"$out/nvidia-smi.txt" 2>&1
fi
echo "building for sm_$arch in $build" | tee -a "$out/steps.txt"
step configure cmake -S "$repo" -B "$build" -DCMAKE_BUILD_TYPE=Release -DISOWAVE_CUDA=ON \
  -DISO_CUDA_ARCHITECTURES="$arch" -DISOWAVE_NATIVE=ON -DISO_SHARED_DIR="$shared"
step build cmake --build "$build" -j "$jobs" --target isowave iso_gpu_tests iso_gpu_bench iso_cuda_resource_check \
  || { tail -60 "$out/build.log" | tee "$deliver/report.md"; exit 1; }
grep -h "render_band<" "$out/build.log" >"$out/ptxas.txt" || true

step backends "$build/isowave" info --backends
"$build/isowave" info --backends --json >"$out/backends.json" 2>/dev/null
step parity "$build/tests/gpu/iso_gpu_tests" --gtest_output="json:$out/parity.json"
grep -h "^parity " "$out/parity.log" >"$out/parity.txt" || true
# On a GPU machine nothing may skip: a skip means the device (or ../shared) was not usable.
if grep -q "\[  SKIPPED \]" "$out/parity.log"; then
  echo "parity: $(grep -m1 -oE '[0-9]+ tests?, listed below' "$out/parity.log" | cut -d' ' -f1) test(s) skipped; the first says" \
    "$(grep -m1 'skipped: ' "$out/parity.log")" \
    | tee -a "$out/steps.txt"
  status=1
fi
frames=15
[[ -n "$quick" ]] && frames=5
step bench "$build/tests/gpu/iso_gpu_bench" --frames "$frames" --out "$out/bench.json" --shared "$shared" $quick
if [[ $serve_ok -eq 1 ]]; then
  step serve /usr/bin/python3 bench/serve_bench.py --bin "$build/isowave" --out "$out" --only roundtrip,jpeg,sessions16 \
    --serve-arg=--backend --serve-arg=cuda $quick
else
  echo "serve: skipped (/usr/bin/python3 lacks numpy or websockets: apt-get install python3-numpy python3-websockets)" \
    | tee -a "$out/steps.txt"
  status=1
fi

/usr/bin/python3 - "$out" <<'EOF'
import json, os, sys
out = sys.argv[1]
def load(name, default):
    try:
        with open(os.path.join(out, name)) as f:
            return json.load(f)
    except Exception:
        return default
parity = load("parity.json", {})
bench = load("bench.json", [])
serve = load("serve.json", load("serve_quick.json", {}))
backends = load("backends.json", [])
steps = open(os.path.join(out, "steps.txt")).read()
# gtest's JSON counts a skipped test as run and not failed: counted here, so a report of skips is not a pass.
skipped = sum(1 for suite in parity.get("testsuites", []) for t in suite.get("testsuite", [])
              if t.get("result") == "SKIPPED")
gpu = {"backends": backends, "parity": {"tests": parity.get("tests"), "failures": parity.get("failures"),
       "skipped": skipped, "disabled": parity.get("disabled"), "lines": open(os.path.join(out, "parity.txt")).read().splitlines()
       if os.path.exists(os.path.join(out, "parity.txt")) else []},
       "bench": bench, "serve": serve, "steps": steps.splitlines(),
       "ptxas": open(os.path.join(out, "ptxas.txt")).read().splitlines() if os.path.exists(os.path.join(out, "ptxas.txt")) else []}
with open(os.path.join(out, "gpu.json"), "w") as f:
    json.dump(gpu, f, indent=1)
lines = ["# GPU report", "", "Device: " + ", ".join(b.get("device", b.get("why", "")) for b in backends if b.get("name") == "cuda"), ""]
lines += ["## Steps", "", "```", steps.strip(), "```", ""]
lines += ["## Parity with the CPU backend", "",
          f"{parity.get('tests', '?')} tests, {parity.get('failures', '?')} failures, {skipped} skipped.", "", "```"]
lines += gpu["parity"]["lines"] + ["```", ""]
lines += ["## Frames (render only, median over the frames, p10–p90)", "",
          "| backend | dataset | degree | size | level | precision | median ms | p10–p90 | fps | first frame ms (upload) | resident / f32 volume |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
for r in bench:
    lines.append(f"| {r.get('backend')} | {r.get('dataset')} | {r.get('degree')} | {r.get('size')} | {r.get('level')} | "
                 f"{r.get('precision')} | {r.get('median_ms', 0):.2f} | {r.get('p10_ms', 0):.2f}–{r.get('p90_ms', 0):.2f} | "
                 f"{r.get('fps', 0):.1f} | {r.get('first_frame_ms', 0):.1f} | {r.get('resident_over_f32_volume', 0):.2f} |")
lines += ["", "## The service on the GPU", "", "```", json.dumps(serve, indent=1)[:4000], "```", "",
          "## ptxas (registers, stack, spills per kernel)", "", "```"] + gpu["ptxas"] + ["```", ""]
with open(os.path.join(out, "report.md"), "w") as f:
    f.write("\n".join(lines))
print("\n".join(lines[:40]))
EOF
if [[ "$deliver" != "$out" ]]; then
  tar czf "$deliver/gpu-logs.tgz" -C "$out" .
  cp "$out/gpu.json" "$out/report.md" "$deliver/"
fi
exit $status
