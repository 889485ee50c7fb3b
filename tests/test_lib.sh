# Shared by the shell tests (sourced): pass/fail counters, the summary line,
# and waiting for an isoslice-server's --port_file.

passed=0
failed=0
pass() { passed=$((passed + 1)); echo "ok   $1"; }
fail() {
  failed=$((failed + 1))
  echo "FAIL $1"
  shift
  for line in "$@"; do echo "       $line"; done
}

# summary [PREFIX]: prints the counts; succeeds only if nothing failed.
summary() {
  echo "${1:+$1: }$passed passed, $failed failed"
  [ "$failed" -eq 0 ]
}

# wait_for_ports PID FILE [TRIES]: waits, 0.1 s a try (default 300), until
# the server's port file is there (it is written whole, by a rename); fails
# if the process exits or time runs out.
wait_for_ports() {
  local pid=$1 ports=$2 tries=${3:-300}
  for _ in $(seq 1 "$tries"); do
    if [ -s "$ports" ] && grep -q '^grpc=' "$ports"; then return 0; fi
    kill -0 "$pid" 2>/dev/null || return 1
    sleep 0.1
  done
  return 1
}

# port_in FILE KEY: the port a port file gives for KEY (grpc or metrics).
port_in() { sed -n "s/^$2=//p" "$1"; }
