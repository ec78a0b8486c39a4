#!/usr/bin/env bash
# Benchmark (not a test): installs the peers (Open3D, pye57 in a venv made from Debian's python
# with numpy pinned to Debian's; CloudCompare from Debian's packages), builds `asbuilt-bench` in release mode and runs it. Prints one
# JSON document (also written to target/bench.json). Extra arguments go to asbuilt-bench
# (e.g. `bash tests/bench.sh --big` for the 10M sizes).
# Environment: BENCH_VENV (default target/.venv-bench), BENCH_NO_INSTALL=1 to skip pip.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="${BENCH_VENV:-$ROOT/target/.venv-bench}"
SYSPY=/usr/bin/python3

log() { echo "bench.sh: $*" >&2; }

if [[ "${BENCH_NO_INSTALL:-0}" != 1 ]]; then
    if [[ ! -x "$VENV/bin/python" ]]; then
        log "creating venv $VENV"
        mkdir -p "$(dirname "$VENV")"
        "$SYSPY" -m venv --system-site-packages "$VENV" || log "venv creation failed; peers will be skipped"
    fi
    if [[ -x "$VENV/bin/python" ]]; then
        NUMPY_VER="$("$SYSPY" -c 'import numpy; print(numpy.__version__)' 2>/dev/null || true)"
        CONS="$VENV/constraints.txt"
        : > "$CONS"
        [[ -n "$NUMPY_VER" ]] && echo "numpy==$NUMPY_VER" > "$CONS"
        PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
        if ! "$VENV/bin/python" -c 'import open3d' 2>/dev/null; then
            log "installing open3d-cpu==0.20.0 (numpy held at ${NUMPY_VER:-?})"
            "${PIP[@]}" install -c "$CONS" open3d-cpu==0.20.0 >&2 \
                || { log "open3d with deps failed; trying --no-deps"; "${PIP[@]}" install --no-deps open3d-cpu==0.20.0 >&2; } \
                || log "open3d install failed; it will be skipped"
        fi
        if ! "$VENV/bin/python" -c 'import pye57' 2>/dev/null; then
            log "installing pye57"
            "${PIP[@]}" install -c "$CONS" pye57 >&2 || log "pye57 install failed; it will be skipped"
        fi
    fi
fi

if [[ "${BENCH_NO_INSTALL:-0}" != 1 ]] && ! command -v CloudCompare >/dev/null 2>&1; then
    # CloudCompare's command line (the -C2M_DIST peer of the deviation job), from Debian.
    SUDO=""; [[ "$(id -u)" -ne 0 ]] && SUDO="sudo"
    log "installing cloudcompare (apt)"
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q cloudcompare >&2 \
        || log "cloudcompare install failed; it will be skipped"
fi

PY="$SYSPY"
[[ -x "$VENV/bin/python" ]] && PY="$VENV/bin/python"

log "building asbuilt-bench (release)"
cargo build --release -p asbuilt-bench >&2
log "load before run: $(cat /proc/loadavg)"
exec "$ROOT/target/release/asbuilt-bench" --python "$PY" --scripts "$ROOT/tests/bench" \
    --out "$ROOT/target/bench.json" "$@"
