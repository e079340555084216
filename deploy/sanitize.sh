#!/usr/bin/env bash
# The sanitizer build: clang with AddressSanitizer + UndefinedBehaviorSanitizer (LeakSanitizer included) in
# build-asan/, with the libFuzzer targets (ISO_FUZZ=ON), so one instrumented build serves both the test suites
# and timed fuzzing. Any report fails the run: UBSan halts on its first error, ASan aborts. No suppressions.
#
#   deploy/sanitize.sh                 build, then run the unit, data and server suites (the live tests start the
#                                      sanitized `isowave serve`)
#   deploy/sanitize.sh --fuzz SECONDS  the same, then every fuzz target for SECONDS each (tests/fuzz/run.sh)
#   deploy/sanitize.sh --configure     only configure build-asan (tests/fuzz/run.sh uses this)
#
# Environment: ISO_ASAN_BUILD_DIR (default <repo>/build-asan), CXX (default clang++).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${ISO_ASAN_BUILD_DIR:-$repo/build-asan}
mode=test
fuzz_seconds=
case "${1:-}" in
  --configure) mode=configure ;;
  --fuzz) fuzz_seconds=${2:?--fuzz needs the seconds per target} ;;
  "") ;;
  *) echo "usage: deploy/sanitize.sh [--fuzz SECONDS | --configure]" >&2; exit 2 ;;
esac

source "$repo/deploy/cmake-generator.sh"
# -O1 keeps the instrumented binaries fast enough for the live tests and the stack traces readable. Portable code
# (no -march=native), no CUDA: neither changes what the sanitizers check in host code.
cmake -S "$repo" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER="${CXX:-clang++}" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DISO_SANITIZE=address,undefined -DISO_FUZZ=ON \
  -DISOWAVE_CUDA=OFF -DISOWAVE_NATIVE=OFF -DISO_BUILD_TESTS=ON >/dev/null
[[ $mode == configure ]] && exit 0

started=$(date +%s)
cmake --build "$build" -j "$(nproc)"
echo "sanitize: built in $(( $(date +%s) - started )) s"

export ASAN_OPTIONS="abort_on_error=1:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
deploy/ctest-strict.sh --test-dir "$build" -L "unit|data|server" -LE "gpu|browser|reliability" --output-on-failure -j "$(nproc)"

if [[ -n $fuzz_seconds ]]; then
  ISO_FUZZ_BUILD_DIR="$build" "$repo/tests/fuzz/run.sh" "$fuzz_seconds"
fi
