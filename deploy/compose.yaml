# isoslice server plus a load generator, for podman-compose (1.0.x, Debian 12)
# or docker compose. The image is built separately (compose here would build
# without the context excludes and the docker format the HEALTHCHECK needs):
#
#   sh deploy/build-image.sh                              # localhost/isoslice:latest
#   podman-compose -p isoslice -f deploy/compose.yaml up -d
#   podman logs -f isoslice_load_1                        # the load report
#   podman-compose -p isoslice -f deploy/compose.yaml down -t 30
#
# Give `down` a -t above --drain_seconds: podman-compose 1.0 ignores
# stop_grace_period and waits only 10 s before SIGKILL. deploy/compose-test.sh
# runs all of this and checks the result.
#
# Variables (environment or deploy/.env): ISOSLICE_IMAGE, ISOSLICE_GRPC_PORT,
# ISOSLICE_METRICS_PORT (host ports, bound to 127.0.0.1 only), LOAD_CONCURRENCY,
# LOAD_DURATION (seconds), LOAD_MESH (a file in data/meshes: sh
# deploy/fetch-meshes.sh), LOAD_FIELD, LOAD_ISO.
services:
  server:
    image: ${ISOSLICE_IMAGE:-localhost/isoslice:latest}
    # The image's entrypoint already listens on 0.0.0.0:50051 and :9090.
    command:
      - --workers=0
      - --drain_seconds=20
      - --max_connection_age_seconds=60
    ports:
      - "127.0.0.1:${ISOSLICE_GRPC_PORT:-50051}:50051"
      - "127.0.0.1:${ISOSLICE_METRICS_PORT:-9090}:9090"
    stop_signal: SIGTERM
    stop_grace_period: 30s

  load:
    image: ${ISOSLICE_IMAGE:-localhost/isoslice:latest}
    depends_on:
      - server
    volumes:
      - ../data/meshes:/meshes:ro
    # Wait until the server reports SERVING (the service name resolves on the
    # compose network), then run one bounded closed-loop load, verifying every
    # result, and exit. The report is in the container's log; the JSON figures
    # and the latency plot stay in it (podman cp isoslice_load_1:/tmp/load.json .).
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        i=0; until isoslice health --server server:50051 >/dev/null 2>&1;
        do i=$$((i+1)); [ $$i -lt 60 ] || { echo 'server not SERVING' >&2; exit 1; }; sleep 1; done;
        exec isoslice-load --target server:50051
        --concurrency ${LOAD_CONCURRENCY:-4}
        --duration ${LOAD_DURATION:-20}
        --mesh /meshes/${LOAD_MESH:-bunny00.off} --normalize
        --field ${LOAD_FIELD:-torus} --iso ${LOAD_ISO:-2,3}
        --verify --quiet --json /tmp/load.json --plot /tmp/load.png
    restart: "no"
