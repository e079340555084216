#!/usr/bin/env bash
# The GPU first run's script, tested here without a GPU (CI runs it after tests/gpu/stage.sh): it checks the
# script, not the device. With CUDA absent every step fails fast or is skipped, so a hang is simulated
# (--simulate-hang) to see a step cut at its timeout, and stand-ins for compute-sanitizer, ncu and cuobjdump
# (tests/gpu/fake_tools/: they run the target as the real ones would) make those steps' command lines run.
# Four runs on the staged folder:
#   1. the whole run, parity hanging: every step is recorded once, in order, with the exit code it must have
#      without a device (a sanitizer run whose tests all skipped is a failure, not a pass), parity cut at its
#      limit (124), the tests then run one process each, ncu asked to leave the clocks alone, the archive
#      holds every step's log, report.md and gpu.json are complete, $OUT holds at most the 8 files the device
#      tool brings back, the exit status is 1 and the run ends within its budget;
#   2. a run killed (SIGKILL, as a device session ending) while parity hangs: what came before is already in
#      $OUT (steps.txt, gpu-logs.tgz with their logs, report.md);
#   3. a budget too small for everything: the script ends within it and names the steps it skipped and why;
#   4. --force-loader: the binaries start through the staged glibc loader.
#
#   tests/gpu/dry_run_test.sh [STAGE]   (default <repo>/.gpu-stage)
# Prints "N passed, N failed" and exits non-zero when a check failed.
set -uo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
stage=${1:-$repo/.gpu-stage}
[[ -x "$stage/bin/iso_gpu_tests" ]] || { echo "dry_run_test: no staged folder at $stage (run tests/gpu/stage.sh)"; exit 1; }
work=$(mktemp -d /tmp/iso-gpu-dry.XXXXXX)
trap 'rm -rf "$work"' EXIT
passed=0
failed=0
check() {  # check DESCRIPTION COMMAND...
  local what=$1
  shift
  if "$@"; then
    passed=$((passed + 1))
  else
    failed=$((failed + 1))
    echo "FAILED: $what"
  fi
}
all_steps="env backends smoke parity parity_each memcheck bench ncu fmad serve racecheck initcheck"
# Without a device: smoke fails on its skips, parity hangs (124), the tests alone skip, the sanitizers' tests
# skip, the benchmark has no device (77, also under ncu), fmad's tests skip, the server cannot start on cuda.
expected_exits="env=0 backends=0 smoke=1 parity=124 parity_each=1 memcheck=1 bench=77 ncu=77 fmad=1 serve=1 \
racecheck=1 initcheck=1"
fake_path="$repo/tests/gpu/fake_tools:$PATH"
export ISO_FAKE_TOOL_LOG=$work/fake_tools.log

# ---- 1. the whole run
t0=$SECONDS
PATH=$fake_path OUT=$work/full ISO_GPU_WORK=$work/full-work timeout -k 5 300 "$repo/tests/gpu/run.sh" \
  --prebuilt "$stage" --budget 200 --step-limit 20 --simulate-hang parity >"$work/full.log" 2>&1
rc=$?
elapsed=$((SECONDS - t0))
echo "run 1: exit $rc in $elapsed s"
check "run 1 exits 1 (no device: steps fail), not $rc" test "$rc" -eq 1
check "run 1 ends within its 200 s budget ($elapsed s)" test "$elapsed" -le 200
steps_of() { awk -F'\t' 'NR > 1 {print $1}' "$1/steps.txt" | tr '\n' ' ' | sed 's/ $//'; }
check "run 1 records every step once, in order (got: $(steps_of "$work/full"))" \
  test "$(steps_of "$work/full")" = "$all_steps"
exits_of() { awk -F'\t' 'NR > 1 {printf "%s%s=%s", (NR > 2 ? " " : ""), $1, $3}' "$1/steps.txt"; }
check "each step ends with the exit code it has without a device (got: $(exits_of "$work/full"))" \
  test "$(exits_of "$work/full")" = "$(tr -s ' \n' ' ' <<<"$expected_exits" | sed 's/ $//')"
check "ncu is asked to leave the clocks alone and to profile bands 3-4 of the second frame" \
  grep -q -- "ncu .*--clock-control none .*--launch-skip 12 --launch-count 2" "$ISO_FAKE_TOOL_LOG"
check "compute-sanitizer ran memcheck, racecheck and initcheck on the staged tests" \
  bash -c "for t in memcheck racecheck initcheck; do grep -q -- \"compute-sanitizer --tool \$t .*iso_gpu_tests\" '$ISO_FAKE_TOOL_LOG' || exit 1; done"
check "\$OUT holds at most the 8 files the device tool brings back, none deeper than 2 folders" \
  bash -c "[[ \$(find '$work/full' -type f | wc -l) -le 8 && -z \$(find '$work/full' -mindepth 3 -type f) && \
            -z \$(find '$work/full' | sed 's|^$work/full||' | grep -v '^[A-Za-z0-9._/-]*\$') ]]"
check "every steps.txt line has seconds and an exit code or skip" \
  awk -F'\t' 'NR > 1 && !($2 ~ /^[0-9]+$/ && ($3 ~ /^[0-9]+$/ || $3 == "skip")) {bad = 1} END {exit bad}' \
  "$work/full/steps.txt"
parity_line=$(awk -F'\t' '$1 == "parity"' "$work/full/steps.txt")
parity_s=$(cut -f2 <<<"$parity_line")
check "the hanging parity step is cut at its 20 s limit (exit 124, 'timed out'): $parity_line" \
  bash -c "[[ '$(cut -f3 <<<"$parity_line")' == 124 && '$parity_s' -ge 19 && '$parity_s' -le 32 && \
            '$parity_line' == *'timed out'* ]]"
listed=$(wc -l <"$work/full-work/logs/parity_list.txt" 2>/dev/null || echo 0)
check "the test list has the parity tests ($listed)" test "$listed" -ge 40
check "after the timeout each test ran in its own process: one 'NAME skip' line and one log per test" \
  bash -c "[[ \$(grep -cE '^[^ ]+ skip$' '$work/full-work/logs/parity_each.log') -eq $listed && \
            \$(ls '$work/full-work/logs/parity_each' | wc -l) -eq $listed ]] && \
           grep -q 'skipped: no CUDA device' '$work/full-work/logs/parity_each/Cases_GpuGolden.MatchesTheCpuBackend_bucky_d3_c0.log'"
check "parity_each fails when its tests do not pass" \
  bash -c "awk -F'\t' '\$1 == \"parity_each\" && \$3 == 1' '$work/full/steps.txt' | grep -q ."

check "the skips are failures, and fmad runs the $listed failed tests with --fmad=false (and fails on skips)" \
  bash -c "awk -F'\t' '\$1 == \"fmad\" && \$3 == 1 && \$4 ~ /^$listed failed test/' '$work/full/steps.txt' | grep -q . && \
           grep -q '$listed tests, listed below' '$work/full-work/logs/fmad.log'"
tar tzf "$work/full/gpu-logs.tgz" >"$work/full.list" 2>/dev/null
for s in $all_steps; do
  if awk -F'\t' -v s="$s" '$1 == s && $3 != "skip" {found = 1} END {exit !found}' "$work/full/steps.txt"; then
    check "the archive holds logs/$s.log" grep -qx "logs/$s.log" "$work/full.list"
  fi
done
check "the archive holds steps.txt" grep -qx "steps.txt" "$work/full.list"
check "report.md names every step and the device's absence" \
  bash -c "for s in $all_steps; do grep -q \"^| \$s |\" '$work/full/report.md' || exit 1; done; \
           grep -qi 'no CUDA device' '$work/full/report.md'"
check "gpu.json parses and lists parity among the failed steps" \
  python3 -c "import json,sys; g=json.load(open('$work/full/gpu.json')); sys.exit(0 if 'parity' in g['failed'] and g['steps'] else 1)"
check "no step's process is left behind" bash -c "! pgrep -f 'slee[p] 100000' >/dev/null"

# ---- 2. killed while parity hangs
mkdir -p "$work/killed"
OUT=$work/killed ISO_GPU_WORK=$work/killed-work setsid "$repo/tests/gpu/run.sh" --prebuilt "$stage" --budget 300 --step-limit 200 \
  --simulate-hang parity >"$work/killed.log" 2>&1 &
pid=$!
for _ in $(seq 1 600); do  # up to 60 s for the steps before parity
  awk -F'\t' '$1 == "smoke"' "$work/killed/steps.txt" 2>/dev/null | grep -q . && pgrep -f 'slee[p] 100000' >/dev/null && break
  sleep 0.1
done
sleep 1
{ kill -KILL -- "-$pid"; wait "$pid"; } 2>/dev/null
pkill -KILL -f 'slee[p] 100000' 2>/dev/null
check "run 2: steps.txt already holds env, backends and smoke (got: $(steps_of "$work/killed"))" \
  test "$(steps_of "$work/killed")" = "env backends smoke"
tar tzf "$work/killed/gpu-logs.tgz" >"$work/killed.list" 2>/dev/null
check "run 2: the archive already holds the smoke step's log" grep -qx "logs/smoke.log" "$work/killed.list"
check "run 2: report.md is there" grep -q "^| smoke |" "$work/killed/report.md"

# ---- 3. a budget too small for every step
t0=$SECONDS
OUT=$work/short timeout -k 5 120 "$repo/tests/gpu/run.sh" --prebuilt "$stage" --budget 45 --step-limit 20 \
  --simulate-hang parity >"$work/short.log" 2>&1
rc=$?
elapsed=$((SECONDS - t0))
echo "run 3: exit $rc in $elapsed s"
check "run 3 ends within its 45 s budget ($elapsed s)" test "$elapsed" -le 45
check "run 3 still records every step (got: $(steps_of "$work/short"))" test "$(steps_of "$work/short")" = "$all_steps"
check "run 3 says which steps it skipped for want of time" \
  bash -c "awk -F'\t' '\$3 == \"skip\" && \$4 ~ /left of the budget/' '$work/short/steps.txt' | grep -q . && \
           grep -q 'left of the budget' '$work/short/report.md'"

# ---- 4. the staged loader
OUT=$work/loader ISO_GPU_WORK=$work/loader-work timeout -k 5 120 "$repo/tests/gpu/run.sh" --prebuilt "$stage" \
  --budget 60 --step-limit 10 --force-loader >"$work/loader.log" 2>&1
check "run 4: through the staged loader the binaries start and report (backends: exit 0, 'cuda unavailable')" \
  bash -c "awk -F'\t' '\$1 == \"backends\" && \$3 == 0' '$work/loader/steps.txt' | grep -q . && \
           grep -q 'cuda   unavailable' '$work/loader-work/logs/backends.log' && \
           grep -q 'staged loader' '$work/loader-work/logs/start.log'"

if [[ $failed -gt 0 ]]; then
  for f in full killed short loader; do echo "---- $f"; tail -25 "$work/$f.log" 2>/dev/null; cat "$work/$f/steps.txt" 2>/dev/null; done
fi
echo "dry run: $passed passed, $failed failed"
[[ $failed -eq 0 ]]
