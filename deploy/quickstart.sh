#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to a running service: installs what is missing, builds, renders the
# bundled default dataset (the Colin27 T1 MRI head from Debian's mricron-data) once to out/head.png, then starts
# `isowave serve` on it and prints the URL to open. Ctrl-C stops the server. Extra arguments go to `serve`
# (for example --listen 0.0.0.0:8080 --token-file token.txt).
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh
deploy/build.sh --target isowave  # only what it runs: the tests, fuzzers and GPU tests are deploy/test.sh's
head=/usr/share/mricron/templates/ch2.nii.gz
mkdir -p out
./build/isowave render "$head" --degree 3 --iso 60:0.95,0.8,0.7 --size 800x600 --out out/head.png \
  --depth out/head_depth.npy --stats out/head_stats.json --repeat 3
echo "isowave: wrote out/head.png (depth in out/head_depth.npy, timings in out/head_stats.json)"
echo "isowave: starting the server; open the URL below in a browser (Ctrl-C stops it)"
exec ./build/isowave serve "$@"
