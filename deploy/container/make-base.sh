#!/usr/bin/env bash
# Makes the Debian 12 base image that deploy/Containerfile builds on, from Debian's archive alone (no registry):
# debootstrap --variant=minbase bookworm, trimmed like Debian's "slim" images, imported into the local container
# storage as localhost/debian:bookworm-minbase.
#
#   deploy/container/make-base.sh [--force] [IMAGE]
#
# MIRROR and SECURITY_MIRROR choose the archive (default: the first .../debian and .../debian-security URIs in this
# host's apt sources, else deb.debian.org's). Needs root, debootstrap and podman (apt-get install debootstrap
# podman). Where a registry is reachable, any Debian 12 image will do instead: build with
# --build-arg BASE=docker.io/library/debian:bookworm-slim.
set -euo pipefail

force=0
if [ "${1:-}" = "--force" ]; then force=1; shift; fi
image="${1:-localhost/debian:bookworm-minbase}"

if [ "$(id -u)" -ne 0 ]; then echo "make-base: run as root (debootstrap needs it)" >&2; exit 1; fi
for t in debootstrap podman; do
  command -v "$t" >/dev/null || { echo "make-base: $t is missing (apt-get install -y $t)" >&2; exit 1; }
done
if [ "$force" = 0 ] && podman image exists "$image"; then
  echo "make-base: $image exists (--force rebuilds it)"
  exit 0
fi

# The mirrors this host uses, from sources.list or deb822 .sources files (the first Debian ones; comments skipped).
host_uris() {
  cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources 2>/dev/null |
    grep -v '^[[:space:]]*#' | grep -oE "https?://[^ ]+/$1/?( |\$)" | head -n1 | tr -d ' ' | sed 's:/$::' || true
}
: "${MIRROR:=$(host_uris debian)}"
: "${MIRROR:=http://deb.debian.org/debian}"
: "${SECURITY_MIRROR:=$(host_uris debian-security)}"
: "${SECURITY_MIRROR:=http://deb.debian.org/debian-security}"
echo "make-base: debootstrap bookworm from $MIRROR (security: $SECURITY_MIRROR)"

root="$(mktemp -d /var/tmp/isowave-base.XXXXXX)"
cleanup() { rm -rf --one-file-system "$root"; }
trap cleanup EXIT

debootstrap --variant=minbase --keyring=/usr/share/keyrings/debian-archive-keyring.gpg \
  bookworm "$root" "$MIRROR" >"$root.log" 2>&1 || { tail -n 30 "$root.log" >&2; rm -f "$root.log"; exit 1; }
rm -f "$root.log"

# apt inside the image: the same archive, deb822 sources, no recommends, no caches or package lists kept.
rm -f "$root/etc/apt/sources.list"
cat >"$root/etc/apt/sources.list.d/debian.sources" <<EOF
Types: deb
URIs: $MIRROR
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: $SECURITY_MIRROR
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
cat >"$root/etc/apt/apt.conf.d/90container" <<'EOF'
APT::Install-Recommends "false";
APT::Install-Suggests "false";
Acquire::Languages "none";
Dpkg::Options { "--force-unsafe-io"; };
DPkg::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
APT::Update::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
Dir::Cache::pkgcache "";
Dir::Cache::srcpkgcache "";
EOF
# As Debian's slim images: no manuals, documentation (copyright files kept) or translations.
cat >"$root/etc/dpkg/dpkg.cfg.d/90container-slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/linda/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
EOF
find "$root/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete 2>/dev/null || true
find "$root/usr/share/doc" -mindepth 1 -type d -empty -delete 2>/dev/null || true
rm -rf "$root"/usr/share/man/* "$root"/usr/share/info/* "$root"/usr/share/locale/* \
       "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/* "$root"/var/cache/debconf/*-old \
       "$root"/var/log/*.log "$root"/var/log/apt/* "$root"/tmp/* "$root"/root/.bash_history 2>/dev/null || true
# Whatever the build host's are, the container resolves names at run time.
: >"$root/etc/hostname"
rm -f "$root/etc/resolv.conf"

tar --numeric-owner --xattrs -C "$root" -c . |
  podman import --quiet --change 'CMD ["/bin/bash"]' --change 'ENV LANG=C.UTF-8' - "$image" >/dev/null
echo "make-base: imported $image ($(podman image inspect --format '{{.Size}}' "$image" | numfmt --to=iec) )"
