#!/usr/bin/env bash
# The CUDA backend's first run on a GPU machine, in one go and within a time budget (540 s by default: a lent
# GPU comes for about 15 minutes in all, start-up included). Nothing is built there: tests/gpu/stage.sh builds
# the binaries here and stages them with their libraries and data (.gpu-stage, carried with the checkout).
#
#   tests/gpu/run.sh --prebuilt DIR [--budget SECONDS] [--step-limit SECONDS] [--simulate-hang STEP] [--force-loader]
#   tests/gpu/run.sh [--budget SECONDS]        (runs stage.sh first, for a machine that can build)
#
# Steps, in order, each under `timeout -k 10 N` (N its own limit, cut to what the budget has left; a step that
# cannot get its minimum is skipped and says so):
#   env       nvidia-smi, /etc/os-release, ldd, glibc, cuobjdump --dump-resource-usage of the render kernels,
#             the tools' versions, whether the staged binaries were built from this checkout's sources
#   backends  isowave info --backends
#   smoke     one small parity test: the first launch of the kernels
#   parity    every GPU test in one process; if it fails, times out or skips, the tests it did not see pass
#             again, each in a process of its own with its own timeout (a sticky CUDA error costs one test)
#   memcheck  compute-sanitizer --tool memcheck on 3 small cases
#   bench     iso_gpu_bench, one JSON row per configuration as it goes (the 1080p targets and a throughput row
#             with frames_in_flight() frames at once first)
#   ncu       Nsight Compute on the render kernel: 2 band launches of a 1080p float degree-3 frame, the clocks
#             left alone (--clock-control none)
#   fmad      the tests that failed, again with --fmad=false device code (iso_gpu_tests_nofma): a pass there
#             means the difference is FMA contraction, not a bug
#   serve     end-to-end 1080p stills through `isowave serve --backend cuda` (tests/gpu/serve_still.py)
#   racecheck, initcheck   compute-sanitizer's other tools on one case each, with the time that is left
# After every step $OUT (default gpu-run/ in the checkout) holds steps.txt (step, seconds, exit code, note),
# gpu-logs.tgz (every log so far), report.md and gpu.json rebuilt from them, bench.jsonl and the ncu report: at
# most 6 files, since the device tool brings back 8 (the logs themselves stay in a scratch folder,
# $ISO_GPU_WORK). A run cut short keeps everything it did. Copy report.md and gpu.json to bench/results/gpu/.
# Exit status: 0 when every step passed, 1 otherwise.
# For the dry-run test (tests/gpu/dry_run_test.sh, no GPU needed): --simulate-hang STEP makes STEP's command
# hang, --step-limit caps every step's limit, --force-loader starts the binaries through the staged loader.
set -uo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$repo"
t_start=$SECONDS
budget=540
stage=""
hang=""
step_cap=100000
force_loader=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --prebuilt) stage=${2:?--prebuilt needs the staged folder}; shift 2 ;;
    --budget) budget=${2:?--budget needs seconds}; shift 2 ;;
    --simulate-hang) hang=${2:?--simulate-hang needs a step name}; shift 2 ;;
    --step-limit) step_cap=${2:?--step-limit needs seconds}; shift 2 ;;
    --force-loader) force_loader=1; shift ;;
    -h|--help) sed -n '2,33p' "$0"; exit 0 ;;
    *) echo "run.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
if [[ -z "$stage" ]]; then
  tests/gpu/stage.sh --out "$repo/.gpu-stage" || exit 1
  stage=$repo/.gpu-stage
fi
[[ -x "$stage/bin/iso_gpu_tests" ]] || { echo "run.sh: $stage has no bin/iso_gpu_tests (run tests/gpu/stage.sh)" >&2; exit 1; }
stage=$(cd "$stage" && pwd)
out=${OUT:-$repo/gpu-run}
mkdir -p "$out"
out=$(cd "$out" && pwd)
work=${ISO_GPU_WORK:-$(mktemp -d /tmp/isowave-gpu-run.XXXXXX)}
logs=$work/logs
rm -rf "$logs"
mkdir -p "$logs"
rm -f "$out/steps.txt" "$out/gpu-logs.tgz" "$out/report.md" "$out/gpu.json" "$out/bench.jsonl" "$out/render_band.ncu-rep"
printf 'step\tseconds\texit\tnote\n' >"$out/steps.txt"
export ISO_SHARED_DIR=$stage/shared
reserve=30  # kept for the last report and what a step may overrun
grace=10    # timeout -k: a step that ignores SIGTERM is killed this long after its limit
status=0
failed_tests=()

left() { echo $((budget - (SECONDS - t_start) - reserve)); }

# The staged binaries find lib/ through their RPATH ($ORIGIN/../lib; libstdc++ and libgcc are linked in).
# Where the image's glibc is older than they need, they start through the staged loader instead.
use_loader=0
bin() {  # bin NAME ARGS...: the command line (quoted for bash -c) that runs a staged binary
  local b=$stage/bin/$1
  shift
  if [[ $use_loader -eq 1 ]]; then
    printf '%q ' "$stage/glibc/ld-linux-x86-64.so.2" --library-path \
      "$stage/lib:$stage/glibc${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" "$b" "$@"
  else
    printf '%q ' "$b" "$@"
  fi
}

refresh() {  # $OUT from what is there now: the archive, the bench rows, the report
  cp "$out/steps.txt" "$work/steps.txt"
  [[ -f "$logs/bench.jsonl" ]] && cp "$logs/bench.jsonl" "$out/bench.jsonl"
  tar czf "$out/gpu-logs.tgz.part" -C "$work" --exclude='*.ncu-rep' steps.txt logs 2>/dev/null &&
    mv "$out/gpu-logs.tgz.part" "$out/gpu-logs.tgz"
  if command -v python3 >/dev/null; then
    timeout -k 2 10 python3 "$repo/tests/gpu/gpu_report.py" "$out" "$stage" "$logs" >"$logs/report.log" 2>&1 || true
  fi
}

record() {  # record STEP SECONDS EXIT NOTE
  printf '%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "$4" >>"$out/steps.txt"
  echo "run.sh: $1: exit $3 in $2 s${4:+ ($4)}"
  refresh
}

# step NAME LIMIT MIN COMMAND [NOTE]: runs COMMAND (one string, through bash) with its output in logs/NAME.log
# under timeout -k, its limit cut to the budget left; skipped when less than MIN seconds are left.
step() {
  local name=$1 limit=$2 min=$3 cmd=$4 note=${5:-}
  local avail
  avail=$(($(left) - grace))
  if [[ $avail -lt $min ]]; then
    record "$name" 0 skip "skipped: $((avail > 0 ? avail : 0)) s left of the budget, the step needs $min s"
    status=1
    return 125
  fi
  [[ $limit -gt $avail ]] && limit=$avail
  [[ $limit -gt $step_cap ]] && limit=$step_cap
  [[ "$hang" == "$name" ]] && cmd="sleep 100000"
  local t0=$SECONDS rc
  timeout -k "$grace" "$limit" bash -c "$cmd" >"$logs/$name.log" 2>&1
  rc=$?
  [[ $rc -eq 124 || $rc -eq 137 ]] && note="timed out after $limit s${note:+; $note}"
  [[ $rc -eq 0 ]] || status=1
  record "$name" $((SECONDS - t0)) "$rc" "$note"
  return $rc
}

# A gtest run passed only when it ran its tests: gtest exits 0 when every test skipped.
passed_without_skips() {  # passed_without_skips LOG: the bash test for that log
  echo "! grep -q '\[  SKIPPED \]' '$1' && grep -q '\[  PASSED  \] [1-9]' '$1' && ! grep -q '\[  FAILED  \]' '$1'"
}

# ---- env: what the machine is, and whether the binaries were built from these sources
env_cmd="set -x
date -u; uname -a; nproc; free -g
cat /etc/os-release
ldd --version | head -1
nvidia-smi
nvidia-smi --query-gpu=name,memory.total,driver_version,compute_cap,clocks.max.sm --format=csv
for b in '$stage'/bin/*; do ldd \"\$b\"; done
nvcc --version; cmake --version | head -1; python3 --version
command -v compute-sanitizer ncu cuobjdump
timeout --foreground 30 cuobjdump --dump-resource-usage '$stage/bin/iso_gpu_tests' | grep -A1 render_band
cat '$stage/stage.json'
echo \"sources here: \$(bash '$repo/tests/gpu/source_hash.sh' '$repo')\""
step env 30 5 "$env_cmd"
staged_hash=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1])).get('source_hash', ''))" \
  "$stage/stage.json" 2>/dev/null)
here_hash=$(bash "$repo/tests/gpu/source_hash.sh" "$repo" 2>/dev/null)
if [[ -n "$staged_hash" && "$staged_hash" != "$here_hash" ]]; then
  echo "run.sh: the staged binaries were built from other sources than this checkout's (run tests/gpu/stage.sh)" |
    tee -a "$logs/env.log"
  record sources 0 1 "the staged binaries do not match this checkout's sources"
fi
# The binaries' own start: a glibc older than they need shows up here, and the staged loader takes over.
if [[ $force_loader -eq 1 ]]; then
  use_loader=1
  echo "--force-loader: the binaries run through the staged loader" >"$logs/start.log"
elif ! timeout --foreground 20 bash -c "$(bin isowave --version)" >"$logs/start.log" 2>&1; then
  if grep -q "GLIBC" "$logs/start.log" &&
     timeout --foreground 20 bash -c "$(use_loader=1 bin isowave --version)" >>"$logs/start.log" 2>&1; then
    use_loader=1
    echo "the image's glibc is older than the binaries need: they run through the staged loader" >>"$logs/start.log"
  fi
fi
# serve_still.py starts the server itself, through a wrapper that knows about the loader.
printf '#!/usr/bin/env bash\nexec %s "$@"\n' "$(bin isowave)" >"$work/isowave"
chmod +x "$work/isowave"
step backends 20 5 "$(bin isowave info --backends) && $(bin isowave info --backends --json) > '$logs/backends.json'"

# ---- smoke: the first kernel launches, on a small case
smoke_filter='GpuBackend.ReportsItselfOrWhyNot:Hard/GpuSynthetic.MatchesTheCpuBackend/sphere_d1_l0_bernstein'
step smoke 45 10 "$(bin iso_gpu_tests) --gtest_filter='$smoke_filter' --gtest_output=json:'$logs/smoke.json' \
  && $(passed_without_skips "$logs/smoke.log")" "a skip is a failure here"
smoke_rc=$?

# ---- parity: all tests in one process; on any failure, the tests it did not see pass, each alone
parity_cmd="$(bin iso_gpu_tests) --gtest_output=json:'$logs/parity.json'; rc=\$?; \
  if grep -q '\[  SKIPPED \]' '$logs/parity.log'; then echo 'run.sh: tests were skipped'; exit 3; fi; exit \$rc"
if [[ $smoke_rc -eq 124 || $smoke_rc -eq 137 ]]; then
  record parity 0 skip "skipped: the smoke test hung, so the whole run would too; each test alone instead"
  parity_rc=125
else
  step parity 90 20 "$parity_cmd" "exit 3: tests skipped"
  parity_rc=$?
fi
if [[ $parity_rc -ne 0 ]]; then
  timeout --foreground 20 bash -c "$(bin iso_gpu_tests) --gtest_list_tests" 2>/dev/null |
    awk '/^[^ ]/ {suite=$1} /^  / {print suite $1}' >"$logs/parity_all.txt"
  while read -r t; do
    grep -qF "[       OK ] $t " "$logs/parity.log" 2>/dev/null || echo "$t"
  done <"$logs/parity_all.txt" >"$logs/parity_list.txt"
  each_cmd="bad=0; while read -r t; do
      log=\"$logs/parity_each/\${t//\//_}.log\"
      timeout --foreground -k 5 10 $(bin iso_gpu_tests) --gtest_filter=\"\$t\" >\"\$log\" 2>&1; rc=\$?
      grep -q '\[  SKIPPED \]' \"\$log\" && rc=skip
      [[ \$rc == 0 ]] || bad=\$((bad + 1))
      echo \"\$t \$rc\"
    done < '$logs/parity_list.txt'; echo \"\$bad not passed\" >&2; [[ \$bad -eq 0 ]]"
  mkdir -p "$logs/parity_each"
  step parity_each 90 20 "$each_cmd" \
    "$(wc -l <"$logs/parity_list.txt") tests not seen passing, each in its own process, 10 s each"
  # Failed, skipped, and never reached (a loop cut short).
  {
    awk 'NF == 2 && $2 != "0" {print $1}' "$logs/parity_each.log" 2>/dev/null
    comm -23 <(sort "$logs/parity_list.txt") <(awk 'NF == 2 {print $1}' "$logs/parity_each.log" 2>/dev/null | sort)
  } >"$logs/parity_failed.txt"
  mapfile -t failed_tests <"$logs/parity_failed.txt"
fi

# ---- compute-sanitizer on small cases
small='Hard/GpuSynthetic.MatchesTheCpuBackend/sphere_d1_l0_bernstein:Hard/GpuSynthetic.MatchesTheCpuBackend/torus_d3_l1_bernstein:Cases/GpuGolden.MatchesTheCpuBackend/bucky_d3_c0'
one='Hard/GpuSynthetic.MatchesTheCpuBackend/sphere_d1_l0_bernstein'
have_sanitizer=0
command -v compute-sanitizer >/dev/null && have_sanitizer=1
sanitize() {  # sanitize TOOL FILTER: passes only when the tool found nothing and the tests really ran
  echo "compute-sanitizer --tool $1 --target-processes all --error-exitcode 86 --print-limit 50 \
    $(bin iso_gpu_tests) --gtest_filter='$2' && $(passed_without_skips "$logs/$1.log")"
}
if [[ $have_sanitizer -eq 1 ]]; then
  step memcheck 120 30 "$(sanitize memcheck "$small")" "3 small cases; exit 86: errors found; a skip is a failure"
else
  record memcheck 0 skip "skipped: no compute-sanitizer on PATH"
  status=1
fi

# ---- the frame benchmarks, row by row
step bench 150 30 "$(bin iso_gpu_bench) --frames 15 --out '$logs/bench.jsonl' --shared '$stage/shared'" \
  "exit 77: no CUDA device"

# ---- Nsight Compute: bands 3 and 4 of the second frame (the first frame uploads the tree; a 1080p frame is 9
# bands of 8 tile rows, and the foot fills the middle ones). The clocks are left as they are.
if command -v ncu >/dev/null; then
  step ncu 75 30 "ncu --target-processes all --clock-control none --kernel-name regex:render_band \
    --launch-skip 12 --launch-count 2 --section SpeedOfLight --section LaunchStats --section Occupancy \
    --section MemoryWorkloadAnalysis --section WarpStateStats --section SchedulerStats --print-summary per-kernel \
    --export '$logs/render_band' --force-overwrite $(bin iso_gpu_bench) --profile-frame --shared '$stage/shared' \
    && cp '$logs/render_band.ncu-rep' '$out/' \
    && ncu --import '$logs/render_band.ncu-rep' --page details > '$logs/ncu_details.txt'" \
    "1080p, float, degree 3, the foot"
else
  record ncu 0 skip "skipped: no ncu on PATH"
  status=1
fi

# ---- the failed tests with --fmad=false device code (from parity_each, else from the whole run's JSON)
if [[ ${#failed_tests[@]} -eq 0 && $parity_rc -ne 0 && -f "$logs/parity.json" ]]; then
  mapfile -t failed_tests < <(python3 -c "import json, sys
for s in json.load(open(sys.argv[1])).get('testsuites', []):
    for t in s.get('testsuite', []):
        if t.get('failures'): print(s['name'] + '.' + t['name'])" "$logs/parity.json" 2>/dev/null)
fi
if [[ ${#failed_tests[@]} -gt 0 ]]; then
  filter=$(IFS=:; echo "${failed_tests[*]}")
  step fmad 60 20 "$(bin iso_gpu_tests_nofma) --gtest_filter='$filter' && $(passed_without_skips "$logs/fmad.log")" \
    "${#failed_tests[@]} failed test(s) again; a skip is a failure here"
else
  record fmad 0 skip "skipped: no parity test failed"
fi

# ---- the service: 1080p stills end to end
step serve 60 30 "python3 '$repo/tests/gpu/serve_still.py' --bin '$work/isowave' --shared '$stage/shared' \
  --web-root '$repo/web' --log '$logs/serve_server.log' > '$logs/serve.json'"

# ---- compute-sanitizer's other tools, with what is left
for tool in racecheck initcheck; do
  if [[ $have_sanitizer -eq 1 ]]; then
    step "$tool" 60 30 "$(sanitize "$tool" "$one")" "one case; a skip is a failure"
  else
    record "$tool" 0 skip "skipped: no compute-sanitizer on PATH"
  fi
done

echo "run.sh: done in $((SECONDS - t_start)) s of a $budget s budget; exit $status"
refresh
[[ -z "${ISO_GPU_WORK:-}" ]] && rm -rf "$work"
exit $status
