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
WORK=$(mktemp -d)
SERVER_PID=
cleanup() {
  if [ -n "$SERVER_PID" ]; then stop_pid "$SERVER_PID" 30 || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT
. "$SRC/tests/test_lib.sh"

"$BIN/isoslice-server" --listen=127.0.0.1:0 --metrics_listen=127.0.0.1:0 --port_file="$WORK/ports" \
  >"$WORK/server.log" 2>&1 &
SERVER_PID=$!
wait_for_ports "$SERVER_PID" "$WORK/ports" 300 ||
  { echo "server did not report its ports"; cat "$WORK/server.log"; exit 1; }
PORT=$(port_in "$WORK/ports" metrics)

status=0
python3 "$SRC/tests/metrics_slow_clients.py" "$PORT" || status=1
kill -0 "$SERVER_PID" 2>/dev/null || { echo "FAIL the server died"; cat "$WORK/server.log"; status=1; }
exit $status
