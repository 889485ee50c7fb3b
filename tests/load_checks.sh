# Shared by load_test.sh and replicas_test.sh (sourced): the shell tests'
# helpers (test_lib.sh) and checks on an isoslice-load JSON report. Needs PY
# (Debian's python3).

. "$(dirname "${BASH_SOURCE[0]}")/test_lib.sh"

# check NAME JSON PYTHON_EXPRESSIONS...: each expression, with d the parsed
# JSON and l its first level, must be true.
check() {
  local name=$1 json=$2
  shift 2
  local out
  if out=$("$PY" - "$json" "$@" 2>&1 <<'PYEOF'
import json, sys
d = json.load(open(sys.argv[1]))
l = d["levels"][0]
bad = [e for e in sys.argv[2:] if not eval(e)]
for e in bad:
    print("false: " + e)
if bad:
    keys = ("jobs", "ok", "errors", "shed", "mismatches", "retried", "errors_by_code",
            "error_messages", "latency_seconds")
    print("level: " + json.dumps({k: l[k] for k in keys if k in l}))
sys.exit(1 if bad else 0)
PYEOF
  ); then
    pass "$name"
  else
    fail "$name" "$out"
  fi
}
