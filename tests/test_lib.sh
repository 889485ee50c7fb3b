# Shared by the shell tests (sourced): pass/fail counters, the summary line,
# and deploy/proc-lib.sh's process helpers (bounded stops, waiting for an
# isoslice-server's --port_file, HTTP GET without curl).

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

. "$(dirname "${BASH_SOURCE[0]:-$0}")/../deploy/proc-lib.sh"
