#!/usr/bin/env bash
# Offline check of deploy/systemd/isowave.service (no running systemd needed, about a second):
#   1. systemd-analyze verify, in a throwaway root holding a stub /usr/local/bin/isowave and the host's unit
#      files (verify refuses an ExecStart binary that does not exist), for the unit as shipped and for its
#      CUDA variant (the commented GPU block switched on), failing on any warning about the unit;
#   2. systemd-analyze security --offline=yes: exposure must stay at or under 1.5 (--threshold=15, in tenths;
#      it is 0.9 as shipped);
#   3. TimeoutStopSec leaves at least 10 s after --drain-timeout, the settings issue 19 asks for are there, and
#      every ExecStart flag is an option in tools/isowave/cmd_serve.cpp.
# Exit 0: all good; 1: a problem; 77: systemd-analyze missing (ctest SKIP_RETURN_CODE).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
unit="$here/isowave.service"
command -v systemd-analyze >/dev/null || { echo "deploy/systemd/check.sh: skipped, no systemd-analyze" >&2; exit 77; }

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail=0
problem() { echo "deploy/systemd: $*" >&2; fail=1; }

mkdir -p "$tmp/root/usr/local/bin" "$tmp/root/etc/systemd/system" "$tmp/root/usr/lib/systemd"
printf '#!/bin/sh\nexit 0\n' >"$tmp/root/usr/local/bin/isowave"
chmod +x "$tmp/root/usr/local/bin/isowave"
cp -r /usr/lib/systemd/system "$tmp/root/usr/lib/systemd/"
cp "$unit" "$tmp/root/etc/systemd/system/isowave.service"
# The CUDA variant: the commented GPU block on, the CPU-only lines off.
sed -e 's/^PrivateDevices=yes$/#&/; s/^MemoryDenyWriteExecute=yes$/#&/; s/^ProcSubset=pid$/#&/' \
    -e 's/^#\(PrivateDevices=no\|DevicePolicy=closed\|DeviceAllow=.*\|MemoryDenyWriteExecute=no\|ProcSubset=all\|CacheDirectory=isowave\|Environment=CUDA_CACHE_PATH=.*\)$/\1/' \
    "$unit" >"$tmp/root/etc/systemd/system/isowave-gpu.service"
grep -q '^DeviceAllow=char-nvidia' "$tmp/root/etc/systemd/system/isowave-gpu.service" ||
  problem "the CUDA block (#DeviceAllow=char-nvidia...) is gone"

for u in isowave.service isowave-gpu.service; do
  if ! systemd-analyze verify --root="$tmp/root" "$u" >"$tmp/verify.out" 2>&1 || grep -q "$u" "$tmp/verify.out"; then
    problem "systemd-analyze verify $u:"
    cat "$tmp/verify.out" >&2
  fi
done

if ! systemd-analyze security --offline=yes --threshold=15 "$unit" >"$tmp/security.out" 2>&1; then
  problem "systemd-analyze security over 1.5:"
  grep -E '✗|Overall' "$tmp/security.out" >&2 || cat "$tmp/security.out" >&2
fi
score="$(grep -o 'Overall exposure level for isowave.service: [0-9.]*' "$tmp/security.out" | grep -o '[0-9.]*$' || true)"

# The settings issue 19 asks for (uncommented).
for s in 'DynamicUser=yes' 'ProtectSystem=strict' 'ProtectHome=yes' 'PrivateTmp=yes' 'NoNewPrivileges=yes' \
         'CapabilityBoundingSet=' 'RestrictAddressFamilies=AF_INET AF_INET6 AF_UNIX' \
         'SystemCallFilter=@system-service' 'MemoryDenyWriteExecute=yes' 'ReadOnlyPaths=/srv/isowave/data' \
         'LoadCredential=token:/etc/isowave/token' 'LoadCredential=admin-token:/etc/isowave/admin-token' \
         'KillSignal=SIGTERM' 'Restart=on-failure'; do
  grep -qxF "$s" "$unit" || problem "missing '$s'"
done
grep -q '^LimitNOFILE=[0-9]' "$unit" || problem "missing LimitNOFILE"
for f in '--token-file ${CREDENTIALS_DIRECTORY}/token' '--admin-token-file ${CREDENTIALS_DIRECTORY}/admin-token' \
         '--listen 127.0.0.1:8080' '--trusted-proxy 127.0.0.1' '--web-root /usr/local/share/isowave/web'; do
  grep -qF -- "$f" "$unit" || problem "ExecStart lacks '$f'"
done
grep -q '^ExecStart=/usr/local/bin/isowave serve' "$unit" || problem "ExecStart is not /usr/local/bin/isowave serve"
# Every flag in ExecStart is one `isowave serve` has (read from the source, when this is a checkout).
src="$here/../../tools/isowave/cmd_serve.cpp"
if [ -f "$src" ]; then
  for f in $(sed -n '/^ExecStart=/,/^[^ ]/p' "$unit" | grep -o -- ' --[a-z0-9-]*' | sort -u); do
    grep -q "add_\(option\|flag\)(\"$f\"" "$src" || problem "ExecStart: $f is not an option of isowave serve"
  done
fi
drain="$(grep -E '^\s+--drain-timeout [0-9]+' "$unit" | grep -o '[0-9]*' | head -1 || true)"
[ -n "$drain" ] || { problem "ExecStart lacks --drain-timeout N"; drain=30; }
stop="$(sed -n 's/^TimeoutStopSec=\([0-9]*\)s\?$/\1/p' "$unit")"
if [ -z "$stop" ] || [ "$stop" -lt $((drain + 10)) ]; then
  problem "TimeoutStopSec=${stop:-unset} must be at least --drain-timeout ($drain) + 10 s"
fi

[ "$fail" -eq 0 ] || exit 1
echo "deploy/systemd: verify OK (unit and its CUDA variant), exposure $score, TimeoutStopSec $stop > drain $drain"
