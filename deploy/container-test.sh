#!/usr/bin/env bash
# Builds the isowave container image (deploy/Containerfile) and tests it: starts `isowave serve` inside it, waits
# for GET /api/health, renders a frame over HTTP from outside the container and checks that a JPEG came back, then
# stops the server with SIGTERM and checks that it exited 0. Prints the timings. Run by hand, as root (it takes
# minutes: the first image build compiles isowave); not part of CI.
#
#   deploy/container-test.sh [--cuda] [--rebuild-base] [--no-cache] [--keep]
#
#   --cuda          build with --build-arg CUDA=1 (tag :cuda; needs the non-free component of the Debian mirror and
#                   ~3 GB for nvcc); the test itself still serves with --backend cpu
#   --rebuild-base  re-make the debootstrapped base image even if it exists
#   --no-cache      rebuild every layer of the image (default: buildah's layer cache is used)
#   --keep          leave the working container (and its log folder) behind for inspection
#
# Environment: IMAGE (default localhost/isowave:cpu or :cuda), BASE_IMAGE (default
# localhost/debian:bookworm-minbase, made by deploy/container/make-base.sh when missing), JOBS (compile jobs,
# default: the number of cores), CUDA_ARCHITECTURES (with --cuda, e.g. 90; default the Containerfile's),
# HEALTH_TIMEOUT (seconds, default 300), CONTAINERS_CONF (default deploy/container/containers.conf). Needs buildah,
# podman, debootstrap (apt-get install buildah podman debootstrap), curl and python3.
#
# Containers run with `buildah run --isolation chroot`: it works where podman/crun cannot (cgroup v1 or hybrid
# hosts, no permission to set rlimits) and shares the host's network, so the server listens on a free port of the
# host's loopback.
set -euo pipefail

cd "$(dirname "$0")/.."
repo="$PWD"

cuda=0 rebuild_base=0 no_cache=() keep=0
for a in "$@"; do
  case "$a" in
    --cuda) cuda=1 ;;
    --rebuild-base) rebuild_base=1 ;;
    --no-cache) no_cache=(--no-cache) ;;
    --keep) keep=1 ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "container-test: unknown option '$a' (see --help)" >&2; exit 2 ;;
  esac
done

base_image="${BASE_IMAGE:-localhost/debian:bookworm-minbase}"
if [ "$cuda" = 1 ]; then image="${IMAGE:-localhost/isowave:cuda}"; else image="${IMAGE:-localhost/isowave:cpu}"; fi
jobs="${JOBS:-$(nproc)}"
health_timeout="${HEALTH_TIMEOUT:-300}"
cuda_arch=()
[ -n "${CUDA_ARCHITECTURES:-}" ] && cuda_arch=(--build-arg CUDA_ARCHITECTURES="$CUDA_ARCHITECTURES")
export CONTAINERS_CONF="${CONTAINERS_CONF:-$repo/deploy/container/containers.conf}"
export BUILDAH_ISOLATION=chroot

say() { printf 'container-test: %s\n' "$*"; }
die() { printf 'container-test: FAIL: %s\n' "$*" >&2; exit 1; }
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }

[ "$(id -u)" -eq 0 ] || die "run as root (buildah with chroot isolation and debootstrap need it)"
for t in buildah podman debootstrap curl python3; do
  command -v "$t" >/dev/null || die "$t is missing (apt-get install -y buildah podman debootstrap curl python3)"
done

work="$(mktemp -d /tmp/isowave-container-test.XXXXXX)"
ctr="" server_pid=""
cleanup() {
  local rc=$?
  set +e
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid" 2>/dev/null
    for _ in $(seq 50); do kill -0 "$server_pid" 2>/dev/null || break; sleep 0.2; done
    kill -KILL "$server_pid" 2>/dev/null
  fi
  if [ -n "${run_pid:-}" ] && kill -0 "$run_pid" 2>/dev/null; then
    kill -TERM "$run_pid" 2>/dev/null; sleep 1; kill -KILL "$run_pid" 2>/dev/null
  fi
  wait 2>/dev/null
  if [ "$rc" -ne 0 ] && [ -s "$work/server.log" ]; then
    echo "--- server log (last 30 lines) ---" >&2; tail -n 30 "$work/server.log" >&2
  fi
  if [ "$keep" = 1 ]; then
    say "kept container ${ctr:-none} and $work"
  else
    [ -n "$ctr" ] && buildah rm "$ctr" >/dev/null 2>&1
    rm -rf "$work"
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# --- 1. the base image (Debian 12 minbase from Debian's archive) -------------------------------------------------
t0="$(now)"
if [ "$rebuild_base" = 1 ] || ! buildah inspect --type image "$base_image" >/dev/null 2>&1; then
  say "making the base image $base_image (debootstrap)"
  force=(); [ "$rebuild_base" = 1 ] && force=(--force)
  nice -n 10 deploy/container/make-base.sh "${force[@]}" "$base_image"
  t_base="$(secs "$t0" "$(now)") s"
else
  t_base="present, skipped"
fi

# --- 2. the image ------------------------------------------------------------------------------------------------
say "building $image (log: $work/build.log)"
t1="$(now)"
if ! nice -n 10 buildah bud --isolation chroot --layers "${no_cache[@]}" --pull=never \
       --ignorefile "$repo/.containerignore" \
       --build-arg BASE="$base_image" --build-arg CUDA="$cuda" --build-arg JOBS="$jobs" "${cuda_arch[@]}" \
       -f deploy/Containerfile -t "$image" . >"$work/build.log" 2>&1; then
  tail -n 40 "$work/build.log" >&2
  die "the image build failed (full log: $work/build.log; --keep keeps it)"
fi
t_build="$(secs "$t1" "$(now)")"
size="$(buildah images --format '{{.Size}}' "$image" | head -n1)"
say "built $image in $t_build s, $size"

# --- 3. start `isowave serve` in it --------------------------------------------------------------------------------
ctr="$(buildah from --pull=never --name "isowave-test-$$" "$image")"
user="$(buildah run "$ctr" -- id -un)"
[ "$user" = isowave ] || die "the image runs as '$user', not as the isowave user"

mkdir -p "$work/run"
chmod 0777 "$work/run"   # the server (uid 10001 in the container) writes its port file here
say "starting isowave serve in $ctr (as $user)"
t2="$(now)"
# Port 0: the kernel picks a free port of the host's loopback; the server writes it to --port-file.
buildah run -v "$work/run:/run/isowave-test" "$ctr" -- \
  isowave serve --listen 127.0.0.1:0 --port-file /run/isowave-test/port --backend cpu --data-dir /data \
  >"$work/server.log" 2>&1 &
run_pid=$!

# The isowave process itself (a descendant of buildah run), so that SIGTERM goes to the server.
find_server() {
  local p queue=("$run_pid")
  while [ ${#queue[@]} -gt 0 ]; do
    p="${queue[0]}"; queue=("${queue[@]:1}")
    if [ "$(cat "/proc/$p/comm" 2>/dev/null)" = isowave ]; then echo "$p"; return 0; fi
    # shellcheck disable=SC2207
    queue+=($(cat /proc/"$p"/task/*/children 2>/dev/null))
  done
  return 1
}

port=""
deadline=$(( $(date +%s) + health_timeout ))
while :; do
  kill -0 "$run_pid" 2>/dev/null || die "the server exited before it was healthy"
  [ "$(date +%s)" -lt "$deadline" ] || die "not healthy after ${health_timeout} s"
  [ -z "$server_pid" ] && server_pid="$(find_server || true)"
  [ -z "$port" ] && [ -s "$work/run/port" ] && port="$(tr -dc 0-9 <"$work/run/port")"
  if [ -n "$port" ] && curl -fsS -m 5 "http://127.0.0.1:$port/api/health" -o "$work/health.json" 2>/dev/null; then
    break
  fi
  sleep 0.2
done
t_healthy="$(secs "$t2" "$(now)")"
[ -n "$server_pid" ] || server_pid="$(find_server || true)"
[ -n "$server_pid" ] || die "cannot find the isowave process under buildah run (pid $run_pid)"
url="http://127.0.0.1:$port"
say "healthy after $t_healthy s on $url: $(cat "$work/health.json")"

# --- 4. render a frame from outside -------------------------------------------------------------------------------
curl -fsS -m 30 "$url/api/datasets" -o "$work/datasets.json" || die "GET /api/datasets failed"
# The first dataset, looked at from a three-quarter view, far enough to see all of it (world = [0, extent]).
body="$(/usr/bin/python3 - "$work/datasets.json" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))["datasets"][0]
e = d["extent"]
c = [x / 2 for x in e]
r = max(e)
eye = [c[0] + 1.4 * r, c[1] + 1.7 * r, c[2] + 0.9 * r]
print(json.dumps({"dataset": d["name"], "camera": {"eye": eye, "target": c, "up": [0, 0, 1], "fovy": 40},
                  "width": 640, "height": 480, "quality": "still"}))
EOF
)"
dataset="$(/usr/bin/python3 -c 'import json,sys; print(json.loads(sys.argv[1])["dataset"])' "$body")"
say "rendering dataset '$dataset' (640x480)"
t3="$(now)"
code="$(curl -sS -m 300 -X POST "$url/api/render" -H 'Content-Type: application/json' -d "$body" \
          -D "$work/render.headers" -o "$work/frame.jpg" -w '%{http_code}')" || die "POST /api/render failed"
t_frame="$(secs "$t3" "$(now)")"
[ "$code" = 200 ] || die "POST /api/render answered $code: $(head -c 300 "$work/frame.jpg")"
magic="$(head -c 2 "$work/frame.jpg" | od -An -tx1 | tr -d ' \n')"
[ "$magic" = ffd8 ] || die "the answer is not a JPEG (starts with $magic)"
bytes="$(stat -c %s "$work/frame.jpg")"
# The frame header says how many pixels hit a surface: none means the camera or the dataset is wrong.
hits="$(tr -d '\r' <"$work/render.headers" | awk -F': ' 'tolower($1) == "x-isowave-hit-pixels" { print $2 }')"
[ "${hits:-1}" != 0 ] || die "the frame shows no surface (X-Isowave-Hit-Pixels: 0)"
say "JPEG frame, $bytes bytes, ${hits:-?} pixels on a surface, in $t_frame s"
# A second frame: the tree is built now, so this is the render time alone.
t4="$(now)"
curl -fsS -m 60 -X POST "$url/api/render" -H 'Content-Type: application/json' -d "$body" -o "$work/frame2.jpg" \
  || die "the second render failed"
t_frame2="$(secs "$t4" "$(now)")"
[ "$(head -c 2 "$work/frame2.jpg" | od -An -tx1 | tr -d ' \n')" = ffd8 ] || die "the second answer is not a JPEG"

# The web client is served from the image (its built-in web root).
curl -fsS -m 10 "$url/" -o "$work/index.html" || die "GET / failed"
grep -qi '<html' "$work/index.html" || die "GET / is not the web client's page"

# --- 5. stop it: SIGTERM, exit 0 ---------------------------------------------------------------------------------
t5="$(now)"
kill -TERM "$server_pid"
set +e
wait "$run_pid"
rc=$?
set -e
t_stop="$(secs "$t5" "$(now)")"
server_pid=""
[ "$rc" -eq 0 ] || die "isowave serve exited with $rc after SIGTERM"
say "stopped with SIGTERM in $t_stop s (exit 0)"

cat <<EOF

isowave container test: PASS
  image             $image ($size)
  base image        $t_base
  image build       $t_build s
  start to healthy  $t_healthy s
  first frame       $t_frame s (dataset '$dataset', 640x480, $bytes bytes JPEG, ${hits:-?} hit pixels)
  second frame      $t_frame2 s
  SIGTERM to exit   $t_stop s
EOF
