#!/bin/sh
# Prints the Debian packages that provide the shared libraries the given
# binaries load (one name a line, sorted), found with ldd and dpkg -S.
# The Dockerfile's build stage runs it so that the runtime stage installs
# exactly those libraries and nothing else; on the host it shows the list:
#   sh deploy/runtime-packages.sh build/bin/isoslice-server build/bin/isoslice
set -eu
[ $# -gt 0 ] || { echo "usage: $0 BINARY..." >&2; exit 2; }

libs=""
for b in "$@"; do
  out=$(ldd "$b") || { echo "runtime-packages: ldd $b failed" >&2; exit 1; }
  if echo "$out" | grep -q 'not found'; then
    echo "runtime-packages: $b: unresolved libraries:" >&2
    echo "$out" | grep 'not found' >&2
    exit 1
  fi
  libs="$libs $(echo "$out" | awk '$2 == "=>" && $3 ~ /^\// { print $3 }')"
done

pkgs=""
for lib in $libs; do
  # With merged /usr, dpkg may have registered the file under /lib or
  # /usr/lib, so look it up by its directory-less name as well.
  pkg=$( { dpkg -S "$lib" 2>/dev/null ||
           dpkg -S "$(readlink -f "$lib")" 2>/dev/null ||
           dpkg -S "*/$(basename "$lib")" 2>/dev/null; } | head -n 1 | cut -d: -f1)
  if [ -z "$pkg" ]; then
    echo "runtime-packages: no package owns $lib" >&2
    exit 1
  fi
  pkgs="$pkgs $pkg"
done
# shellcheck disable=SC2086 # one package a word
printf '%s\n' $pkgs | sort -u
