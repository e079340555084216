#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to a green test run: installs what is missing (test tools
# included), builds, and runs every test that needs no GPU (ctest -LE gpu): unit, data (../shared beside the
# checkout), server (real servers on ephemeral ports) and browser (headless Chromium).
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh --test
deploy/build.sh
deploy/ctest-strict.sh --test-dir build -LE gpu --output-on-failure -j "$(nproc)"
