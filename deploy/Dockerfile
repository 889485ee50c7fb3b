# isoslice: gRPC server image (isoslice-server, plus the isoslice CLI for the
# HEALTHCHECK and isoslice-load when the tree has it).
#
# Build from the repository root (the context must be the root):
#   podman build --format docker -f deploy/Dockerfile \
#     --ignorefile deploy/Dockerfile.dockerignore \
#     --build-arg BASE_IMAGE=localhost/bookworm-base -t localhost/isoslice .
# (--format docker keeps the HEALTHCHECK, which the OCI format has no field
# for.) With Docker/BuildKit: docker build -f deploy/Dockerfile . (BuildKit reads
# deploy/Dockerfile.dockerignore by itself). Without a registry, build the base
# first: sh deploy/container-base.sh. deploy/container-test.sh does all of it.
#
# Run: podman run -p 127.0.0.1:50051:50051 -p 127.0.0.1:9090:9090 localhost/isoslice
# Arguments after the image name go to isoslice-server (later flags override
# the defaults below, e.g. --workers=2 --drain_seconds=10).

ARG BASE_IMAGE=debian:bookworm-slim

# ---------------------------------------------------------------- build stage
FROM ${BASE_IMAGE} AS build
ENV DEBIAN_FRONTEND=noninteractive
# The package list lives in one place, deploy/install-deps.sh. Copied on its
# own so that this layer (the slow apt part) is reused when only sources change.
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN sh /tmp/install-deps.sh && apt-get clean && rm -rf /var/lib/apt/lists/*

WORKDIR /src
COPY . .
# JOBS: parallel compile jobs (empty = ninja's default).
ARG JOBS=
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DISOSLICE_BUILD_TESTS=OFF -DISOSLICE_BUILD_BENCH=OFF \
 && cmake --build /build ${JOBS:+--parallel "$JOBS"} \
 && mkdir -p /out/bin \
 && for b in isoslice-server isoslice isoslice-load; do \
      if [ -x "/build/bin/$b" ]; then strip -o "/out/bin/$b" "/build/bin/$b"; fi; \
    done \
 && test -x /out/bin/isoslice-server && test -x /out/bin/isoslice \
 && sh deploy/runtime-packages.sh /out/bin/* > /out/runtime-packages.txt \
 && echo "runtime packages:" $(cat /out/runtime-packages.txt)

# -------------------------------------------------------------- runtime stage
FROM ${BASE_IMAGE} AS runtime
# XDG_CACHE_HOME: fontconfig (cairo's pictures and plots) wants a writable
# cache; /tmp is the one writable place (an emptyDir under Kubernetes).
ENV DEBIAN_FRONTEND=noninteractive \
    PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    XDG_CACHE_HOME=/tmp/.cache
COPY --from=build /out/runtime-packages.txt /tmp/runtime-packages.txt
RUN echo "installing:" $(cat /tmp/runtime-packages.txt) \
 && apt-get update -qq \
 && xargs -a /tmp/runtime-packages.txt apt-get install -y -qq --no-install-recommends >/dev/null \
 && apt-get clean && rm -rf /var/lib/apt/lists/* /var/log/apt /var/log/dpkg.log \
 && rm /tmp/runtime-packages.txt \
 && groupadd --gid 10001 isoslice \
 && useradd --uid 10001 --gid 10001 --no-create-home --no-log-init \
      --home-dir /nonexistent --shell /usr/sbin/nologin isoslice
COPY --from=build /out/bin/ /usr/local/bin/

LABEL org.opencontainers.image.title="isoslice" \
      org.opencontainers.image.description="gRPC service that slices triangle meshes along isolines"

USER 10001:10001
WORKDIR /tmp
# 50051: gRPC (isoslice.v1.Isoslice and grpc.health.v1); 9090: Prometheus /metrics.
EXPOSE 50051 9090
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
  CMD ["/usr/local/bin/isoslice", "health", "--server", "127.0.0.1:50051"]
# On SIGTERM the server reports NOT_SERVING, refuses new jobs, drains the
# in-flight ones for up to --drain_seconds and exits 0.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/isoslice-server", "--listen=0.0.0.0:50051", "--metrics_listen=0.0.0.0:9090"]
CMD []
