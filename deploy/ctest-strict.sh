#!/usr/bin/env bash
# ctest with its arguments, then a check that no test was skipped where nothing should skip: with ../shared
# beside the checkout every selected test can run, so a skip there means a test that did not check anything
# (and ctest counts skips as passes). ISOWAVE_ALLOW_SKIPS=1 accepts them, e.g. on a machine without ../shared.
set -euo pipefail
cd "$(dirname "$0")/.."
log=$(mktemp)
trap 'rm -f "$log"' EXIT
ctest "$@" 2>&1 | tee "$log"
skipped=$(grep -E '^[[:space:]]*[0-9]+ - .*\(Skipped\)' "$log" || true)
if [[ -n "$skipped" ]]; then
  if [[ -d ../shared/data && "${ISOWAVE_ALLOW_SKIPS:-0}" != 1 ]]; then
    echo "ctest-strict: these tests were skipped although ../shared is here (ISOWAVE_ALLOW_SKIPS=1 to accept):" >&2
    echo "$skipped" >&2
    exit 1
  fi
  echo "ctest-strict: $(echo "$skipped" | wc -l) test(s) skipped (accepted: no ../shared, or ISOWAVE_ALLOW_SKIPS=1)" >&2
fi
