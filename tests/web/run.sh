#!/usr/bin/env bash
# Runs the web client's browser tests: installs playwright-core when missing, checks for Debian's Chromium,
# runs `node --test` under a timeout. Env: ISOWAVE_BIN (default ../../build/isowave), ISOWAVE_ARTIFACTS
# (default build/web-artifacts), WEB_TEST_TIMEOUT (seconds, default 900). Extra arguments go to node --test
# (e.g. ./run.sh page.test.js).
set -euo pipefail
cd "$(dirname "$0")"

if [[ ! -x /usr/bin/chromium ]]; then
  echo "tests/web: /usr/bin/chromium not found. Install it with: apt-get install -y chromium chromium-driver" >&2
  exit 2
fi
if ! command -v node >/dev/null; then
  echo "tests/web: node (>= 18, Debian 12's nodejs) not found" >&2
  exit 2
fi
want=$(node -p "require('./package-lock.json').packages['node_modules/playwright-core'].version")
have=$(node -p "try { require('./node_modules/playwright-core/package.json').version } catch { '' }")
if [[ "$want" != "$have" ]]; then
  # Only the library: its browser download (npx playwright install) is never used; we drive /usr/bin/chromium.
  if [[ -f package-lock.json ]]; then npm ci --no-audit --no-fund >/dev/null; else npm install --no-audit --no-fund >/dev/null; fi
fi

files=("$@")
if [[ ${#files[@]} -eq 0 ]]; then files=(page.test.js patient.test.js upload.test.js look.test.js second.test.js detail.test.js perf.test.js); fi
# One file at a time (node 18 has no --test-concurrency): each test starts its own server and browser, and the
# renders share the machine's cores.
status=0
for f in "${files[@]}"; do
  timeout --kill-after=10 "${WEB_TEST_TIMEOUT:-900}" node --test "$f" || status=1
done
exit $status
