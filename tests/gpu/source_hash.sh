#!/usr/bin/env bash
# A short hash of the sources the staged GPU binaries are built from: stage.sh records it in stage.json and
# run.sh compares it with the checkout it runs in. File names and contents only, no git (the checkout that
# travels to a GPU machine may have no .git).
#   tests/gpu/source_hash.sh [REPO]
set -euo pipefail
cd "${1:-.}"
find CMakeLists.txt cmake renderer cuda server proto/include proto/src tools tests/CMakeLists.txt tests/support \
  tests/gpu -type f \( -name '*.cpp' -o -name '*.h' -o -name '*.cu' -o -name '*.cmake' -o -name CMakeLists.txt \) \
  -print0 | LC_ALL=C sort -z | xargs -0 sha256sum | sha256sum | cut -c1-16
