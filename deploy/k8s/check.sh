#!/usr/bin/env bash
# Offline check of the Kubernetes manifests in deploy/k8s (no cluster, no network, a second or two):
#   1. kubectl kustomize renders the kustomization (bad YAML, a missing resource or generator file fail here);
#   2. check_manifests.py checks the rendered objects' structure (known fields and types of the API objects
#      used), the design they depend on (StatefulSet <-> headless Service, replicas <-> HAProxy servers and ids,
#      flags <-> mounts, probes, grace period > preStop + --drain-timeout, PDB, ServiceMonitor, annotations,
#      HAProxy Deployment/Service/ConfigMap), and runs haproxy -c on the ConfigMap's haproxy.cfg.
# kubectl itself cannot validate offline: even --dry-run=client asks an API server for discovery.
# Exit 0: all good; 1: a problem (one line each on stderr); 77: a tool is missing (ctest SKIP_RETURN_CODE).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
py=/usr/bin/python3
[ -x "$py" ] || py="$(command -v python3 || true)"

missing=()
[ -n "$py" ] && "$py" -c 'import yaml' 2>/dev/null || missing+=("python3-yaml")
command -v haproxy >/dev/null || [ -x /usr/sbin/haproxy ] || missing+=("haproxy")
command -v openssl >/dev/null || missing+=("openssl")
if [ ${#missing[@]} -gt 0 ]; then
  echo "deploy/k8s/check.sh: skipped, missing: ${missing[*]}" >&2
  exit 77
fi
export PATH="$PATH:/usr/sbin"

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

if command -v kubectl >/dev/null; then
  if ! kubectl kustomize "$here" >"$tmp/rendered.yaml" 2>"$tmp/kustomize.err"; then
    echo "deploy/k8s: kubectl kustomize failed:" >&2
    cat "$tmp/kustomize.err" >&2
    exit 1
  fi
  "$py" "$here/check_manifests.py" "$tmp/rendered.yaml"
else
  # Without kubectl: the same checks over the files, kustomization.yaml read by the script itself.
  echo "deploy/k8s/check.sh: no kubectl, reading the kustomization without it" >&2
  "$py" "$here/check_manifests.py" --dir "$here"
fi
