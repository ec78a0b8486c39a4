#!/usr/bin/env bash
# The whole AsBuilt test suite, from a fresh Debian 12 machine (root or sudo) to a summary:
#   1. tests/bootstrap.sh   installs what is missing, builds the workspace and the workbench
#   2. Rust tests           cargo nextest run --workspace (or cargo test --workspace)
#   3. Rust doc tests       cargo test --workspace --doc (only with nextest, which skips them)
#   4. Python tests         /usr/bin/python3 -m pytest tests/python tests/gui
#                           (FreeCAD headless; the GUI tests start xvfb-run themselves)
# Every suite runs even if an earlier one failed; the exit status is non-zero if any failed.
# Extra arguments are passed to pytest (e.g. `-k roundtrip`).
set -uo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
# Same pyo3 environment as tests/bootstrap.sh and maturin (else pyo3 is rebuilt).
pyo3_env() { # the environment maturin gives pyo3; the same for every cargo call, or pyo3 rebuilds
  export PYO3_PYTHON=/usr/bin/python3
  [ -x /usr/bin/python3 ] && PYO3_ENVIRONMENT_SIGNATURE=$(/usr/bin/python3 -c \
    'import sys; v = sys.version_info; print(f"{sys.implementation.name}-{v[0]}.{v[1]}-{64 if sys.maxsize > 2**32 else 32}bit")') \
    && export PYO3_ENVIRONMENT_SIGNATURE
  return 0
}
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"
# Root in a container: FreeCAD's Qt WebEngine refuses to start sandboxed.
[ "$(id -u)" -eq 0 ] && export QTWEBENGINE_CHROMIUM_FLAGS="${QTWEBENGINE_CHROMIUM_FLAGS:---no-sandbox}"

names=()
results=()
secs=()
now() { date +%s.%N; }
record() { # record NAME STATUS T0
  names+=("$1"); results+=("$2")
  secs+=("$(awk -v a="$3" -v b="$(now)" 'BEGIN{printf "%.1f", b-a}')")
}
suite() { # suite NAME CMD... : run CMD, record PASS/FAIL and its time
  local name=$1; shift
  local t0 rc
  echo
  echo "=================== $name ==================="
  echo "\$ $*"
  t0=$(now)
  "$@"
  rc=$?
  if [ "$rc" -eq 0 ]; then record "$name" PASS "$t0"; else record "$name" "FAIL (exit $rc)" "$t0"; fi
  return 0
}
cargo_test_with_totals() { # cargo test, then one line adding up its per-binary "test result:" lines
  local log rc
  log=$(mktemp)
  cargo test --workspace --no-fail-fast 2>&1 | tee "$log"
  rc=${PIPESTATUS[0]}
  awk '/^test result:/ { n++; for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i;
         if ($(i+1) ~ /^failed/) f += $i; if ($(i+1) ~ /^ignored/) g += $i } }
       END { printf "cargo test totals: %d passed, %d failed, %d ignored (%d test binaries)\n", p, f, g, n }' "$log"
  rm -f "$log"
  return "$rc"
}
skip() { names+=("$1"); results+=("SKIP ($2)"); secs+=("-"); }

t_start=$(now)

# 1. Bootstrap. Without it nothing else can run, so a failure here ends the run.
suite "bootstrap" bash tests/bootstrap.sh
if [ "${results[0]}" != PASS ]; then
  echo
  echo "bootstrap failed: see the messages above. Nothing else was run." >&2
  exit 1
fi
pyo3_env

# 2. Rust tests: the runner's own summary is printed as is.
if cargo nextest --version >/dev/null 2>&1; then
  suite "rust tests (cargo nextest)" cargo nextest run --workspace --no-fail-fast --no-tests=warn
  suite "rust doc tests (cargo test --doc)" cargo test --workspace --doc --no-fail-fast
else
  suite "rust tests (cargo test)" cargo_test_with_totals
fi

# 3. Python tests with Debian's python (the one FreeCAD is built for).
py_dirs=()
for d in tests/python tests/gui; do
  if [ -d "$d" ] && find "$d" -name 'test_*.py' -o -name '*_test.py' | grep -q .; then
    py_dirs+=("$d")
  fi
done
if [ "${#py_dirs[@]}" -gt 0 ]; then
  # pytest exits 5 when it collects nothing: with test files present, that is a failure too.
  suite "python tests (pytest ${py_dirs[*]})" \
    /usr/bin/python3 -m pytest -q -p no:cacheprovider -rfEs "${py_dirs[@]}" "$@"
else
  skip "python tests" "no test files in tests/python or tests/gui"
fi

# Summary
total=$(awk -v a="$t_start" -v b="$(now)" 'BEGIN{printf "%.1f", b-a}')
echo
echo "=================== summary ==================="
failed=0
for i in "${!names[@]}"; do
  printf '  %-50s %-16s %8s s\n' "${names[$i]}" "${results[$i]}" "${secs[$i]}"
  case "${results[$i]}" in FAIL*) failed=1 ;; esac
done
printf '  %-50s %-16s %8s s\n' "total" "" "$total"
if [ "$failed" -ne 0 ]; then
  echo "SOME SUITES FAILED"
  exit 1
fi
echo "ALL SUITES PASSED"
