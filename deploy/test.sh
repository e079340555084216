#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to a green test run: installs what is missing, builds, and runs
# every test that needs no GPU (ctest -LE gpu). Tests labelled "data" read ../shared beside the checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh
deploy/build.sh
ctest --test-dir build -LE gpu --output-on-failure -j "$(nproc)"
