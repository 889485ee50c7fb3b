#!/bin/sh
# Builds the isoslice image from deploy/Dockerfile with podman, from a locally
# built base (no registry here): installs podman & co. and the base image first
# if missing (deploy/container-base.sh). Context = the repository root, minus
# what deploy/Dockerfile.dockerignore lists (build dirs, data/, out/, .git).
#
# Usage: sh deploy/build-image.sh [extra podman build args...]
# Environment: IMAGE (default localhost/isoslice:latest), BASE_IMAGE (default
# localhost/bookworm-base; debian:bookworm-slim where a registry is reachable).
set -eu
SCRIPT=build-image
. "$(dirname -- "$0")/container-lib.sh"

sh deploy/container-base.sh

t0=$(date +%s)
# --format docker: the OCI image format has no HEALTHCHECK field.
podman build --format docker -f deploy/Dockerfile \
  --ignorefile deploy/Dockerfile.dockerignore \
  --build-arg BASE_IMAGE="$BASE_IMAGE" -t "$IMAGE" "$@" .
echo "build-image: built $IMAGE in $(( $(date +%s) - t0 )) s:" \
  "$(podman image ls --format '{{.Size}}' "$IMAGE" | head -n 1)"
