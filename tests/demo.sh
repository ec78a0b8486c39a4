#!/usr/bin/env bash
# The AsBuilt demo, from a fresh Debian 12 machine (root or sudo) to result files:
# installs what is missing (tests/bootstrap.sh --release), then runs `asbuilt demo`, which
# generates a sample design and a scan of a deformed copy, imports both, runs the round trip
# and writes the as-built STEP and a short summary.
#
#   bash tests/demo.sh            # results in out/demo/ (under the repository, gitignored)
#   bash tests/demo.sh DIR        # results in DIR
#   bash tests/demo.sh DIR ARGS.. # extra ARGS go to `asbuilt demo`
set -euo pipefail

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

out=${1:-out/demo}
[ "$#" -gt 0 ] && shift

now() { date +%s.%N; }
t0=$(now)
bash tests/bootstrap.sh --release
pyo3_env
t1=$(now)

mkdir -p "$out"
echo
echo "==> asbuilt demo --out $out $*"
# The binary bootstrap built with the whole workspace (`cargo run -p` would rebuild it with
# other feature unification).
if ! "$root/target/release/asbuilt" demo --out "$out" "$@"; then
  echo >&2
  echo "demo: 'asbuilt demo' failed (see above)." >&2
  exit 1
fi
t2=$(now)

echo
echo "==> outputs in $out"
find "$out" -type f -printf '  %10s bytes  %P\n' | sort -k3
for f in "$out"/summary.txt "$out"/summary.md "$out"/SUMMARY.txt; do
  if [ -f "$f" ]; then echo; echo "==> $f"; cat "$f"; fi
done
echo
awk -v a="$t0" -v b="$t1" -v c="$t2" \
  'BEGIN{printf "demo timings: bootstrap %.1f s, asbuilt demo %.1f s, total %.1f s\n", b-a, c-b, c-a}'
