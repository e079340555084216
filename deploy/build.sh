#!/usr/bin/env bash
# Configures and builds isowave (Release) into build/. `--target T` builds only that target (and what it needs),
# e.g. `--target isowave` for the server alone; other arguments go to CMake's configure step.
set -euo pipefail
cd "$(dirname "$0")/.."
source deploy/cmake-generator.sh
target=()
if [ "${1:-}" = "--target" ]; then
  target=(--target "$2")
  shift 2
fi
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build build -j "$(nproc)" "${target[@]}"
