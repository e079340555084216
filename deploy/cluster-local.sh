#!/usr/bin/env bash
# A 3-server isowave fleet behind one HTTPS address, on this machine's loopback: three `isowave serve`
# instances (isowave-1..3, ephemeral ports) and HAProxy (deploy/haproxy.cfg) or nginx (deploy/nginx.conf) in
# front, with a self-signed certificate made here. Ctrl-C (or SIGTERM) stops everything.
#
#   deploy/cluster-local.sh [--proxy haproxy|nginx] [--port 8443] [--dir DIR] [--cert PEM --key KEY]
#                           [-- serve options for every instance, e.g. --dataset head=/data/head.nii.gz]
#
# DIR (default out/cluster) gets the logs (isowave-N.log, proxy.log), the certificate (tls/) and
# cluster.json: the URL, the CA file to trust, and each instance's name, port, pid and command line, written
# once every instance is ready and the proxy answers; tests read it (tests/deploy). ISOWAVE_BIN picks the
# binary (default build/isowave, built when missing).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD

proxy=haproxy port=8443 dir=out/cluster cert= key=
serve_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --proxy) proxy=$2; shift 2 ;;
    --port) port=$2; shift 2 ;;
    --dir) dir=$2; shift 2 ;;
    --cert) cert=$2; shift 2 ;;
    --key) key=$2; shift 2 ;;
    --) shift; serve_args=("$@"); break ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "cluster-local: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$proxy" in haproxy|nginx) ;; *) echo "cluster-local: --proxy is haproxy or nginx, not '$proxy'" >&2; exit 2 ;; esac
if { [ -n "$cert" ] && [ -z "$key" ]; } || { [ -z "$cert" ] && [ -n "$key" ]; }; then
  echo "cluster-local: --cert and --key go together" >&2; exit 2
fi

bin=${ISOWAVE_BIN:-build/isowave}
case "$bin" in /*) ;; *) bin=$root/$bin ;; esac
need=()
command -v "$proxy" >/dev/null 2>&1 || [ -x "/usr/sbin/$proxy" ] || need+=("$proxy")
command -v openssl >/dev/null 2>&1 || need+=(openssl)
command -v curl >/dev/null 2>&1 || need+=(curl)
if [ ${#need[@]} -gt 0 ]; then
  echo "cluster-local: installing ${need[*]}"
  sudo_cmd=(); [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
export PATH="$PATH:/usr/sbin"
if [ ! -x "$bin" ]; then
  echo "cluster-local: $bin is missing; building it"
  deploy/install-deps.sh
  deploy/build.sh --target isowave
fi

mkdir -p "$dir/tls"
dir=$(cd "$dir" && pwd)
rm -f "$dir/cluster.json"
pids=()
cleanup() {
  trap - EXIT INT TERM
  # SIGINT: the servers stop at once (SIGTERM would drain them for up to --drain-timeout).
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$p" 2>/dev/null || true
  done
  # (An instance that a test restarted is the test's to stop: tests/deploy/fleet.py does.)
}
trap cleanup EXIT
trap 'exit 0' INT TERM

umask 077  # the key, and the copy HAProxy reads, are the user's alone from the start
if [ -z "$cert" ]; then
  cert=$dir/tls/cert.pem key=$dir/tls/key.pem
  if [ ! -s "$cert" ]; then
    openssl req -x509 -newkey rsa:2048 -nodes -days 30 -subj "/CN=localhost" \
      -addext "subjectAltName=IP:127.0.0.1,DNS:localhost" -keyout "$key" -out "$cert" 2>/dev/null
  fi
fi
cat "$cert" "$key" > "$dir/tls/combined.pem"  # HAProxy wants both in one file
umask 022

# The instances first: each on an ephemeral port, named, trusting the proxy's X-Forwarded-For.
names=(isowave-1 isowave-2 isowave-3)
ports=()
cmds=()
for n in "${names[@]}"; do
  rm -f "$dir/$n.port"
  cmd=("$bin" serve --listen 127.0.0.1:0 --port-file "$dir/$n.port" --instance "$n"
       --trusted-proxy 127.0.0.1 "${serve_args[@]}")
  "${cmd[@]}" > "$dir/$n.log" 2>&1 &
  pids+=($!)
  cmds+=("$(printf '%q ' "${cmd[@]}")")
done
for i in 0 1 2; do
  for _ in $(seq 600); do
    [ -s "$dir/${names[$i]}.port" ] && break
    kill -0 "${pids[$i]}" 2>/dev/null || { echo "cluster-local: ${names[$i]} exited:" >&2; tail -5 "$dir/${names[$i]}.log" >&2; exit 1; }
    sleep 0.1
  done
  ports+=("$(cat "$dir/${names[$i]}.port")")
done

if [ "$proxy" = haproxy ]; then
  ISOWAVE_PROXY_BIND="127.0.0.1:$port" ISOWAVE_TLS_CERT="$dir/tls/combined.pem" ISOWAVE_CHECK_INTER=500ms \
  ISOWAVE_PROXY_LOG=stdout ISOWAVE_SERVER_1="127.0.0.1:${ports[0]}" ISOWAVE_SERVER_2="127.0.0.1:${ports[1]}" \
  ISOWAVE_SERVER_3="127.0.0.1:${ports[2]}" haproxy -db -f "$root/deploy/haproxy.cfg" > "$dir/proxy.log" 2>&1 &
else
  mkdir -p "$dir/nginx/logs" "$dir/nginx/temp"
  sed -e "s|^\( *\)listen .*# isowave-listen|\1listen 127.0.0.1:$port ssl;  # isowave-listen|" \
      -e "s|^\( *\)ssl_certificate .*# isowave-cert|\1ssl_certificate $cert;  # isowave-cert|" \
      -e "s|^\( *\)ssl_certificate_key .*# isowave-key|\1ssl_certificate_key $key;  # isowave-key|" \
      -e "s|^\( *\)server [^ ]* \(.*# isowave-1\)$|\1server 127.0.0.1:${ports[0]} \2|" \
      -e "s|^\( *\)server [^ ]* \(.*# isowave-2\)$|\1server 127.0.0.1:${ports[1]} \2|" \
      -e "s|^\( *\)server [^ ]* \(.*# isowave-3\)$|\1server 127.0.0.1:${ports[2]} \2|" \
      "$root/deploy/nginx.conf" > "$dir/nginx.conf"
  # As root the workers run as nobody: they read nothing of ours but write the access log.
  [ "$(id -u)" -ne 0 ] || chown nobody "$dir/nginx/logs" "$dir/nginx/temp" 2>/dev/null || true
  nginx -p "$dir/nginx/" -c "$dir/nginx.conf" -g 'daemon off;' > "$dir/proxy.log" 2>&1 &
fi
pids+=($!)
proxy_pid=$!

# Ready when every instance's health is 200 through its own port and the proxy answers.
url="https://127.0.0.1:$port/"
for _ in $(seq 1200); do
  kill -0 "$proxy_pid" 2>/dev/null || { echo "cluster-local: $proxy exited:" >&2; tail -20 "$dir/proxy.log" >&2; exit 1; }
  ok=1
  for p in "${ports[@]}"; do
    curl -fs -o /dev/null -m 2 "http://127.0.0.1:$p/api/health" || { ok=0; break; }
  done
  [ $ok = 1 ] && curl -fs -o /dev/null -m 2 --cacert "$cert" "${url}api/health" && break
  sleep 0.1
done
[ $ok = 1 ] || { echo "cluster-local: not ready after 120 s (see $dir/*.log)" >&2; exit 1; }

python3 - "$dir/cluster.json" "$url" "$cert" "$proxy" "$proxy_pid" "${names[*]}" "${ports[*]}" \
  "${pids[0]} ${pids[1]} ${pids[2]}" "${cmds[@]}" <<'EOF'
import json, os, sys
out, url, cert, proxy, proxy_pid, names, ports, pids = sys.argv[1:9]
cmds = sys.argv[9:]
instances = [{"name": n, "port": int(p), "pid": int(i), "command": c.strip(), "log": os.path.join(os.path.dirname(out), n + ".log")}
             for n, p, i, c in zip(names.split(), ports.split(), pids.split(), cmds)]
doc = {"url": url, "ca": cert, "proxy": proxy, "proxy_pid": int(proxy_pid), "instances": instances}
with open(out + ".tmp", "w") as f:
    json.dump(doc, f, indent=2)
os.rename(out + ".tmp", out)
EOF
echo "isowave cluster: $url ($proxy in front of ${names[*]} on ports ${ports[*]}); trust $cert"
echo "isowave cluster: logs and cluster.json in $dir; Ctrl-C stops it"
wait "$proxy_pid"
