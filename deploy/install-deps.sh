#!/usr/bin/env bash
# Installs, from Debian's archive, exactly what building and running isowave need; with --test also what the
# test suites need (Python clients, headless Chromium, Node for the browser test). Idempotent: packages already
# present are left alone, and nothing is fetched when all are there.
set -euo pipefail

packages=(
  build-essential cmake pkg-config  # toolchain
  ninja-build                       # the build's generator (deploy/build.sh; make works too)
  zlib1g-dev                        # gzip volumes, PNG output
  libturbojpeg0-dev                 # JPEG frames
  nlohmann-json3-dev                # JSON: protocol, stats, reports
  libcli11-dev                      # command-line parsing
  libboost1.81-dev                  # Beast (HTTP + WebSocket) and Asio; 1.74's asio breaks under C++20
  libspdlog-dev                     # logs (with the external fmt)
  libgtest-dev libgmock-dev         # tests (built with the project)
  libgdcm-dev                       # DICOM series (GDCM 3.0: decoders for JPEG lossless, JPEG 2000, RLE)
  libminizip-dev                    # zipped DICOM series (zlib's unzip: read in memory, sizes capped)
  mricron-data                      # the bundled default dataset: the Colin27 T1 head (ch2.nii.gz)
)
if [ "${1:-}" = "--test" ]; then
  packages+=(
    python3 python3-numpy python3-websockets  # the Python client and its tests (/usr/bin/python3)
    chromium chromium-driver                   # the browser test (playwright-core drives /usr/bin/chromium)
    clang                                      # libFuzzer for tests/fuzz (clang 14)
    haproxy nginx openssl curl                 # tests/deploy: a 3-server fleet behind each proxy, over TLS
    python3-yaml                               # deploy/k8s/check.sh reads the manifests
    python3-pydicom libgdcm-tools              # tests/dicom writes test series and re-encodes them (gdcmconv)
  )
  # Node for the browser test: Debian's, unless a node is already installed (npm ships with it then).
  command -v node >/dev/null || packages+=(nodejs npm)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "isowave: all dependencies are installed"
  exit 0
fi

echo "isowave: installing ${missing[*]}"
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "isowave: run as root or install sudo" >&2; exit 1; }
  sudo_cmd=(sudo)
fi
"${sudo_cmd[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -qq
"${sudo_cmd[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
