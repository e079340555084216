#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan+UBSan) in build-asan/ when needed and runs each for SECONDS seconds
# over a copy of its seed corpus (the committed corpus never grows). Prints one line per target,
#   fuzz proto_message: 123456 execs (4115/s), 0 crashes
# and exits non-zero when any target crashed, leaked, timed out or ran out of memory. Artifacts (the inputs that
# failed) and the logs are kept in build-asan/fuzz-run/<target>/.
#
#   tests/fuzz/run.sh [SECONDS_PER_TARGET (default 30)] [TARGET ...]
# Environment: ISO_FUZZ_BUILD_DIR (default <repo>/build-asan, shared with deploy/sanitize.sh), ISO_FUZZ_JOBS
# (build jobs, default 2), ISO_FUZZ_PARALLEL (targets run at once, default nproc), CXX (default clang++).
set -euo pipefail

seconds=${1:-30}
shift || true
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
here="$repo/tests/fuzz"
build=${ISO_FUZZ_BUILD_DIR:-$repo/build-asan}
jobs=${ISO_FUZZ_JOBS:-2}
all_targets=(proto_message nrrd nifti raw_name gunzip dicom static_path)
targets=("$@")
[[ ${#targets[@]} -gt 0 ]] || targets=("${all_targets[@]}")

# The fuzz targets live in the sanitizer build (deploy/sanitize.sh configures it: clang, ASan + UBSan, ISO_FUZZ).
if [[ ! -f "$build/CMakeCache.txt" ]]; then
  ISO_ASAN_BUILD_DIR="$build" "$repo/deploy/sanitize.sh" --configure
fi
build_targets=()
for t in "${targets[@]}"; do build_targets+=("fuzz_$t"); done
cmake --build "$build" -j "$jobs" --target "${build_targets[@]}"

# UBSan reports are findings: stop at the first. Leaks are findings too (libFuzzer's -detect_leaks=1 default).
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}

out="$build/fuzz-run"
# One target per processor at a time (ISO_FUZZ_PARALLEL): each run is single-threaded, so on a 2-core CI machine
# the seven targets take about four slots of SECONDS instead of seven, each with the same time.
parallel=${ISO_FUZZ_PARALLEL:-$(nproc)}
run_one() {
  local t=$1 dir="$out/$1" rc execs rate
  rm -rf "$dir"
  mkdir -p "$dir/corpus" "$dir/artifacts"
  cp -r "$here/corpus/$t/." "$dir/corpus/"
  local args=(-max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10
              -print_final_stats=1 -artifact_prefix="$dir/artifacts/")
  [[ -f "$here/dict/$t.dict" ]] && args+=(-dict="$here/dict/$t.dict")
  set +e
  "$build/tests/fuzz/fuzz_$t" "${args[@]}" "$dir/corpus" >"$dir/log.txt" 2>&1
  rc=$?
  set -e
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$dir/log.txt" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$dir/log.txt" | tail -1)
  local found
  mapfile -t found < <(find "$dir/artifacts" -type f | sort)
  if [[ $rc -ne 0 || ${#found[@]} -gt 0 ]]; then
    {
      echo "fuzz $t: ${execs:-?} execs (${rate:-?}/s), ${#found[@]} crashes (exit $rc): ${found[*]:-see $dir/log.txt}"
      grep -m1 -E "ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)|runtime error|SUMMARY" "$dir/log.txt" || true
    } >"$dir/result.txt"
    touch "$dir/failed"
  else
    echo "fuzz $t: ${execs:-?} execs (${rate:-?}/s), 0 crashes" >"$dir/result.txt"
  fi
}
for t in "${targets[@]}"; do
  while [[ $(jobs -rp | wc -l) -ge $parallel ]]; do wait -n || true; done
  run_one "$t" &
done
wait
# The lines in the targets' order, whatever order they finished in; a target that left no result failed too.
failed=0
for t in "${targets[@]}"; do
  if [[ -f "$out/$t/result.txt" ]]; then cat "$out/$t/result.txt"; else echo "fuzz $t: no result (see $out/$t/log.txt)"; failed=1; fi
  [[ -e "$out/$t/failed" ]] && failed=1
done
exit $failed
