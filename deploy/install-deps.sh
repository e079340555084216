#!/usr/bin/env bash
# Installs, from Debian's archive, exactly what building, running and testing isowave need. Idempotent: packages
# already present are left alone, and nothing is fetched when all are there.
set -euo pipefail

packages=(
  build-essential cmake pkg-config  # toolchain
  zlib1g-dev                        # gzip volumes, PNG output
  libturbojpeg0-dev                 # JPEG frames
  nlohmann-json3-dev                # JSON stats and reports
  libcli11-dev                      # command-line parsing
  libgtest-dev libgmock-dev         # tests
  mricron-data                      # the bundled default dataset: the Colin27 T1 head (ch2.nii.gz)
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "isowave: all build and test dependencies are installed"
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
