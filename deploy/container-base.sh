#!/bin/sh
# Prepares this machine for the container scripts (deploy/container-test.sh,
# deploy/kube-test.sh, podman-compose -f deploy/compose.yaml):
#   1. installs podman, buildah, debootstrap, podman-compose and runc if any is
#      missing (as root, or through sudo);
#   2. builds the base image localhost/bookworm-base with debootstrap when
#      `podman image exists` says it is missing. There is no registry here, so
#      debian:bookworm-slim cannot be pulled; the Debian mirror is the one apt
#      already uses on this machine, read at run time (never hard-coded).
#
# Run it with sh. It uses deploy/containers.conf (runc + low ulimits, which this
# sandbox needs) through CONTAINERS_CONF; callers export the same variable.
#
# Environment: BASE_IMAGE (default localhost/bookworm-base), MIRROR (default:
# read from /etc/apt/sources.list{,.d/*}), SUITE (default bookworm).
set -eu

_cb_root=$(CDPATH='' cd -- "$(dirname -- "$0")/.." && pwd)
CONTAINERS_CONF=${CONTAINERS_CONF:-"$_cb_root/deploy/containers.conf"}
export CONTAINERS_CONF
BASE_IMAGE=${BASE_IMAGE:-localhost/bookworm-base}
SUITE=${SUITE:-bookworm}

_cb_log() { echo "container-base: $*" >&2; }

if [ "$(id -u)" -eq 0 ]; then
  _cb_sudo=""
elif command -v sudo >/dev/null 2>&1; then
  _cb_sudo="sudo"
else
  _cb_sudo="__none__"
fi

# 1. Tools.
_cb_missing=""
for _cb_p in podman buildah debootstrap podman-compose runc; do
  if ! dpkg-query -W -f='${Status}' "$_cb_p" 2>/dev/null | grep -q "install ok installed"; then
    _cb_missing="$_cb_missing $_cb_p"
  fi
done
if [ -n "$_cb_missing" ]; then
  if [ "$_cb_sudo" = "__none__" ]; then
    _cb_log "missing packages:$_cb_missing; need root or sudo to install them"
    exit 1
  fi
  _cb_log "installing:$_cb_missing"
  DEBIAN_FRONTEND=noninteractive $_cb_sudo apt-get update -qq
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive $_cb_sudo apt-get install -y -qq $_cb_missing >/dev/null
fi

# The Debian mirror that apt uses here: the first URI serving suite $1 (e.g.
# bookworm or bookworm-security), from one-line .list files or deb822 .sources.
_cb_mirror() {
  _cb_s=$1
  for _cb_f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [ -r "$_cb_f" ] || continue
    # deb [opts] URI SUITE COMPONENTS...
    sed -e 's/#.*//' -e 's/\[[^]]*\]//' "$_cb_f" |
      awk -v s="$_cb_s" '$1 == "deb" && $3 == s { print $2; exit }'
  done
  for _cb_f in /etc/apt/sources.list.d/*.sources; do
    [ -r "$_cb_f" ] || continue
    # deb822 stanzas separated by blank lines; Types must include deb.
    awk -v s="$_cb_s" '
      function flush() {
        if (deb && hit && uri != "") { print uri; found = 1; exit }
        deb = 0; hit = 0; uri = ""
      }
      /^[ \t]*#/ { next }
      /^[ \t]*$/ { flush(); next }
      tolower($1) == "types:"  { for (i = 2; i <= NF; i++) if ($i == "deb") deb = 1 }
      tolower($1) == "uris:"   { uri = $2 }
      tolower($1) == "suites:" { for (i = 2; i <= NF; i++) if ($i == s) hit = 1 }
      tolower($1) == "enabled:" && tolower($2) == "no" { deb = 0 }
      END { if (!found) flush() }' "$_cb_f"
  done
}

# 2. Base image (only a localhost/ one is built here; any other, such as
# debian:bookworm-slim, comes from a registry when podman build needs it).
if podman image exists "$BASE_IMAGE"; then
  _cb_log "$BASE_IMAGE already present"
elif [ "${BASE_IMAGE#localhost/}" = "$BASE_IMAGE" ]; then
  _cb_log "$BASE_IMAGE is not local; podman will pull it"
else
  MIRROR=${MIRROR:-$(_cb_mirror "$SUITE" | head -n 1)}
  SECURITY_MIRROR=${SECURITY_MIRROR:-$(_cb_mirror "$SUITE-security" | head -n 1)}
  if [ -z "$MIRROR" ]; then
    _cb_log "no Debian mirror for suite $SUITE found in /etc/apt/sources.list{,.d}; set MIRROR"
    exit 1
  fi
  _cb_log "building $BASE_IMAGE with debootstrap ($SUITE from $MIRROR)"
  _cb_t0=$(date +%s)
  if [ "$_cb_sudo" = "__none__" ]; then
    _cb_log "debootstrap needs root or sudo"
    exit 1
  fi
  _cb_rootfs=$(mktemp -d "${TMPDIR:-/var/tmp}/bookworm-rootfs.XXXXXX")
  # shellcheck disable=SC2064
  trap "$_cb_sudo rm -rf '$_cb_rootfs' '$_cb_rootfs.log'" EXIT INT TERM
  $_cb_sudo debootstrap --variant=minbase "$SUITE" "$_cb_rootfs" "$MIRROR" >"$_cb_rootfs.log" 2>&1 || {
    tail -n 30 "$_cb_rootfs.log" >&2; rm -f "$_cb_rootfs.log"; exit 1; }
  rm -f "$_cb_rootfs.log"
  # Like debian:bookworm-slim: the release, its updates and security suites.
  {
    echo "deb $MIRROR $SUITE main"
    echo "deb $MIRROR $SUITE-updates main"
    [ -n "$SECURITY_MIRROR" ] && echo "deb $SECURITY_MIRROR $SUITE-security main"
  } | $_cb_sudo tee "$_cb_rootfs/etc/apt/sources.list" >/dev/null
  $_cb_sudo rm -rf "$_cb_rootfs"/var/cache/apt/archives/*.deb "$_cb_rootfs"/var/lib/apt/lists/*
  $_cb_sudo tar -C "$_cb_rootfs" -c . | podman import -q \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["/bin/bash"]' - "$BASE_IMAGE" >/dev/null
  $_cb_sudo rm -rf "$_cb_rootfs"
  trap - EXIT INT TERM
  _cb_log "built $BASE_IMAGE in $(( $(date +%s) - _cb_t0 )) s"
fi
