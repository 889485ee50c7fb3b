# Process and HTTP helpers shared by the deploy scripts and the shell tests
# (sourced; POSIX sh). They need nothing beyond a minbase Debian system plus
# python3, which deploy/install-deps.sh installs: no curl, procps or bc.

# http_get URL [SECONDS]: prints the body of a GET (default timeout 10 s);
# fails, with the reason on stderr, on a connection error, a timeout or a
# status other than 2xx.
http_get() {
  python3 -c '
import sys, urllib.request
try:
    with urllib.request.urlopen(sys.argv[1], timeout=float(sys.argv[2])) as r:
        sys.stdout.buffer.write(r.read())
except Exception as e:
    sys.exit("http_get %s: %s" % (sys.argv[1], e))
' "$1" "${2:-10}"
}

# wait_pid PID [SECONDS]: waits at most SECONDS (default 30) for a child to
# exit, then SIGKILLs it. Its status is the child's exit status, or 137 when
# it had to be killed.
wait_pid() {
  _pid=$1
  _tries=$(( ${2:-30} * 10 ))
  while kill -0 "$_pid" 2>/dev/null && [ "$_tries" -gt 0 ]; do
    sleep 0.1
    _tries=$((_tries - 1))
  done
  if kill -0 "$_pid" 2>/dev/null; then
    echo "wait_pid: process $_pid still running after ${2:-30} s; killing it" >&2
    kill -KILL "$_pid" 2>/dev/null || true
    wait "$_pid" 2>/dev/null
    return 137
  fi
  wait "$_pid" 2>/dev/null
}

# stop_pid PID [SECONDS] [SIGNAL]: sends SIGNAL (default TERM) to a child,
# then wait_pid PID SECONDS.
stop_pid() {
  kill -"${3:-TERM}" "$1" 2>/dev/null || true
  wait_pid "$1" "${2:-30}"
}

# wait_for_ports PID FILE [TRIES]: waits, 0.1 s a try (default 300), until
# the server's port file is there (it is written whole, by a rename); fails
# if the process exits or time runs out.
wait_for_ports() {
  _pid=$1
  _tries=${3:-300}
  while [ "$_tries" -gt 0 ]; do
    if [ -s "$2" ] && grep -q '^grpc=' "$2"; then return 0; fi
    kill -0 "$_pid" 2>/dev/null || return 1
    sleep 0.1
    _tries=$((_tries - 1))
  done
  return 1
}

# port_in FILE KEY: the port a port file gives for KEY (grpc or metrics).
port_in() { sed -n "s/^$2=//p" "$1"; }
