#!/usr/bin/env bash
# Builds the GPU binaries here, where nvcc and every dependency are installed, and stages them with the shared
# libraries they need and the data the GPU tests read in one folder that travels with the checkout to a GPU
# machine (a bare image: a driver, nvcc, CMake and Python, none of the project's dependencies, no ../shared).
# There, `tests/gpu/run.sh --prebuilt .gpu-stage` runs everything without building anything.
#
#   tests/gpu/stage.sh [--out DIR]        (default <repo>/.gpu-stage; prints its size, which must stay < 64 MiB)
#
# The build: Release, sm_90 (the H100; ISO_STAGE_ARCH to change), -DISOWAVE_NATIVE=OFF (code for this CPU may
# fault on another), -lineinfo (compute-sanitizer and ncu name source lines), ptxas' resource report from the
# file each backend's compile writes (cuda/capture_ptxas.sh; the figures cuobjdump prints there), libstdc++ and
# libgcc linked into the test and benchmark binaries (compute-sanitizer's and ncu's injected libraries may need a
# newer libstdc++ than ours; isowave keeps the shared one, which libspdlog needs too), an RPATH of $ORIGIN/../lib
# (the staged libraries are found without LD_LIBRARY_PATH, also under the tools), into build-gpu-stage/
# (ISO_STAGE_BUILD). Targets:
# isowave, iso_gpu_tests, iso_gpu_tests_nofma (the same tests with --fmad=false device code) and iso_gpu_bench.
#
# The folder:
#   bin/      the four binaries
#   lib/      the shared libraries ldd lists apart from glibc's (run.sh sets LD_LIBRARY_PATH to it)
#   glibc/    this machine's loader and glibc, for an image whose glibc is older than the binaries need (run.sh
#             then starts them through glibc/ld-linux-x86-64.so.2)
#   shared/   golden/, the volumes cases.json names, the 256³ foot and embryo (ISO_SHARED_DIR for the tests)
#   stage.json  commit, the sources' hash (tests/gpu/source_hash.sh; run.sh checks it), flags, nvcc, sizes;
#   ptxas.txt   the resource report of both backend builds
# Environment: ISO_SHARED_DIR (default ../shared beside the checkout), JOBS (default nproc).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
stage=$repo/.gpu-stage
while [[ $# -gt 0 ]]; do
  case "$1" in
    --out) stage=${2:?--out needs a folder}; shift 2 ;;
    -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
    *) echo "stage.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
build=${ISO_STAGE_BUILD:-$repo/build-gpu-stage}
arch=${ISO_STAGE_ARCH:-90}
jobs=${JOBS:-$(nproc)}
shared=${ISO_SHARED_DIR:-$repo/../shared}
started=$SECONDS

command -v nvcc >/dev/null || { echo "stage.sh: nvcc is not on PATH (the GPU binaries are built here)" >&2; exit 1; }
[[ -f "$shared/golden/cases.json" && -d "$shared/data" ]] ||
  { echo "stage.sh: no shared folder with golden/cases.json and data/ at $shared (set ISO_SHARED_DIR)" >&2; exit 1; }
shared=$(cd "$shared" && pwd)

source "$repo/deploy/cmake-generator.sh"
echo "stage.sh: building sm_$arch binaries in $build"
mkdir -p "$build"
cmake -S "$repo" -B "$build" -DCMAKE_BUILD_TYPE=Release -DISOWAVE_CUDA=ON -DISO_CUDA_ARCHITECTURES="$arch" \
  -DISOWAVE_NATIVE=OFF -DISO_CUDA_LINEINFO=ON -DISO_BUILD_TESTS=ON \
  '-DCMAKE_BUILD_RPATH=$ORIGIN/../lib' -DCMAKE_EXE_LINKER_FLAGS=-Wl,--disable-new-dtags -DISO_GPU_TESTS_STATIC_LIBSTDCXX=ON \
  -DISO_SANITIZE= -DISOWAVE_DICOM=OFF \
  -DISO_SHARED_DIR="$shared" >"$build/stage-configure.log" 2>&1 || { tail -30 "$build/stage-configure.log"; exit 1; }
# DICOM is off in the staged build: no GPU test reads it, and GDCM with its codecs and libcrypto would add about
# 13 MB of staged libraries to what travels to the GPU machine.
cmake --build "$build" -j "$jobs" --target isowave iso_gpu_tests iso_gpu_tests_nofma iso_gpu_bench \
  >"$build/stage-build.log" 2>&1 || { grep -E "error|Error" "$build/stage-build.log" | head -40; exit 1; }
echo "stage.sh: built in $((SECONDS - started)) s"

rm -rf "$stage"
mkdir -p "$stage/bin" "$stage/lib" "$stage/glibc" "$stage/shared"
cp "$build/isowave" "$build/tests/gpu/iso_gpu_tests" "$build/tests/gpu/iso_gpu_tests_nofma" \
  "$build/tests/gpu/iso_gpu_bench" "$stage/bin/"
# ptxas: "Compiling entry function '…render_band…' for 'sm_90'", then the stack/spill and register lines, from the
# report each backend's compile left beside it (cuda/capture_ptxas.sh).
for lib in iso_cuda iso_cuda_nofma; do
  report="$build/cuda/$lib.ptxas.txt"
  [[ -f $report ]] || { echo "stage.sh: no ptxas report at $report (delete $build/cuda and stage again)" >&2; exit 1; }
  echo "== $lib"
  grep -E "Compiling entry function|bytes stack frame|Used [0-9]+ registers" "$report" | grep -A2 -E "render_band" || true
done >"$stage/ptxas.txt"

# Shared libraries: glibc's own go to glibc/ (used only when the image's glibc is too old), the rest to lib/.
glibc_re='/(ld-linux-x86-64\.so\.2|libc\.so\.6|libm\.so\.6|libdl\.so\.2|libpthread\.so\.0|librt\.so\.1)$'
for b in "$stage"/bin/*; do ldd "$b"; done | awk '/=> \// {print $3} /^\t\/lib64\// {print $1}' | sort -u |
  while read -r so; do
    if [[ $so =~ $glibc_re ]]; then cp -L "$so" "$stage/glibc/"; else cp -L "$so" "$stage/lib/"; fi
  done
# libcuda.so from the GPU machine's driver pulls these in; with the staged loader they must be its own glibc's.
for so in libdl.so.2 libpthread.so.0 librt.so.1; do
  [[ -e /lib/x86_64-linux-gnu/$so ]] && cp -L "/lib/x86_64-linux-gnu/$so" "$stage/glibc/"
done

# The data the GPU tests and the benchmark read, at their paths under shared/.
/usr/bin/python3 - "$shared" "$stage/shared" <<'EOF'
import json, os, shutil, sys
src, dst = sys.argv[1], sys.argv[2]
shutil.copytree(os.path.join(src, "golden"), os.path.join(dst, "golden"))
volumes = sorted({c["volume"] for c in json.load(open(os.path.join(src, "golden", "cases.json")))})
volumes += ["data/lossy_zfp/decoded_uint8/foot_256x256x256_uint8_zfp8lossy.raw.gz",
            "data/lossless/vtk_embryo_256x256x256_uint8.raw.gz"]
for rel in volumes:
    os.makedirs(os.path.dirname(os.path.join(dst, rel)), exist_ok=True)
    shutil.copy(os.path.join(src, rel), os.path.join(dst, rel))
EOF
chmod -R u+w "$stage/shared"

# Ignored by git (so it never lands in a commit), and carried to the GPU machine by name.
exclude=$(git -C "$repo" rev-parse --git-path info/exclude 2>/dev/null || true)
name=$(realpath --relative-to="$repo" "$stage" 2>/dev/null || echo "")
if [[ -n "$exclude" && -n "$name" && "$name" != ..* ]]; then
  [[ "$exclude" = /* ]] || exclude=$repo/$exclude
  mkdir -p "$(dirname "$exclude")"
  grep -qxF "/$name/" "$exclude" 2>/dev/null || echo "/$name/" >>"$exclude"
fi

bytes=$(du -sb "$stage" | cut -f1)
/usr/bin/python3 - "$stage" "$bytes" "$arch" "$(git -C "$repo" rev-parse HEAD 2>/dev/null || echo unknown)" \
  "$(git -C "$repo" status --porcelain 2>/dev/null | wc -l)" "$(nvcc --version | tail -1)" \
  "$("$repo/tests/gpu/source_hash.sh" "$repo")" <<'EOF'
import json, os, sys
stage, size, arch, commit, dirty, nvcc, source_hash = sys.argv[1:]
files = {os.path.relpath(os.path.join(d, f), stage): os.path.getsize(os.path.join(d, f))
         for d, _, fs in os.walk(stage) for f in fs if not d.startswith(os.path.join(stage, "shared"))}
json.dump({"commit": commit, "uncommitted_changes": int(dirty), "source_hash": source_hash, "arch": "sm_" + arch,
           "nvcc": nvcc,
           "flags": "Release, ISOWAVE_NATIVE=OFF, -lineinfo; iso_gpu_tests_nofma: --fmad=false",
           "bytes": int(size), "files": files}, open(os.path.join(stage, "stage.json"), "w"), indent=1)
EOF
limit=$((64 << 20))
echo "stage.sh: staged $(du -sh "$stage" | cut -f1) ($bytes bytes) in $stage in $((SECONDS - started)) s"
if [[ $bytes -ge $limit ]]; then
  echo "stage.sh: over the 64 MiB that may travel with the checkout" >&2
  exit 1
fi
echo "stage.sh: on the GPU machine: tests/gpu/run.sh --prebuilt ${name:-$stage}"
