#!/bin/bash
# Slow clients cannot starve the metrics port (issue 14, defect 5): with 80
# connections trickling a request a byte a second, and then with more idle
# connections than the port keeps open, fresh GET /metrics and /healthz
# are still answered within 2 s, and the server closes the slow ones
# (tests/metrics_slow_clients.py has the checks).
# Usage: metrics_slow_clients_test.sh BIN_DIR SOURCE_DIR
set -euo pipefail
BIN=$1
SRC=$2
. "$SRC/tests/test_lib.sh"
WORK=$(mktemp -d)
cleanup() {
  stop_spawned_servers 30 TERM
  rm -rf "$WORK"
}
trap cleanup EXIT

spawn_server "$(basename "$0")" "$BIN/isoslice-server" "$WORK/server.log" "$WORK/ports" 300 --listen=127.0.0.1:0
SERVER_PID=$SPAWNED_PID
PORT=$(port_in "$WORK/ports" metrics)

status=0
python3 "$SRC/tests/metrics_slow_clients.py" "$PORT" || status=1
kill -0 "$SERVER_PID" 2>/dev/null || { echo "FAIL the server died"; cat "$WORK/server.log"; status=1; }
exit $status
