#!/usr/bin/env bash
# Builds the AsBuilt Python module and installs the FreeCAD workbench for the current user.
#
#   freecad_workbench/install.sh            # release build (default)
#   ASBUILT_PROFILE=debug freecad_workbench/install.sh
#
# 1. a venv at <repo>/.venv made from Debian's /usr/bin/python3 (FreeCAD's python) with
#    --system-site-packages, holding maturin (Debian's python is externally managed, PEP 668);
# 2. `maturin build -m rust/py/Cargo.toml --auditwheel skip`: never repair the wheel, which
#    would copy OCCT's libTK*.so into it and put a second OCCT into FreeCAD's process;
# 3. asbuilt/_native.abi3.so extracted from the wheel next to the package in
#    freecad_workbench/AsBuilt/asbuilt/;
# 4. freecad_workbench/AsBuilt linked into FreeCAD's user Mod folder
#    (FreeCAD.getUserAppDataDir() + "Mod", e.g. ~/.local/share/FreeCAD/Mod/AsBuilt).
# Idempotent, and fast when nothing changed (cargo's incremental build, venv reused).
# No apt here: system packages come from tests/bootstrap.sh.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
REPO="$(cd "$HERE/.." && pwd)"
PY=/usr/bin/python3
VENV="$REPO/.venv"
PROFILE="${ASBUILT_PROFILE:-release}"
PKG="$HERE/AsBuilt/asbuilt"
WHEELS="$REPO/target/wheels-asbuilt"

log() { echo "install.sh: $*" >&2; }

# 1. venv with maturin
if [ ! -x "$VENV/bin/maturin" ]; then
    log "creating $VENV with maturin"
    [ -x "$VENV/bin/python" ] || "$PY" -m venv --system-site-packages "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "maturin>=1.5,<2"
fi

# 2. build the wheel (abi3, against Debian's python; links the system OCCT dynamically)
export PYO3_PYTHON="$PY"
args=(build -m "$REPO/rust/py/Cargo.toml" --auditwheel skip --interpreter "$PY" --out "$WHEELS")
[ "$PROFILE" = release ] && args+=(--release)
rm -rf "$WHEELS"
log "maturin ${args[*]}"
"$VENV/bin/maturin" "${args[@]}" >&2

# 3. extract the module next to the package (atomically: FreeCAD may have the old one loaded)
WHEEL="$(ls -t "$WHEELS"/asbuilt-*.whl | head -1)"
"$PY" - "$WHEEL" "$PKG" <<'PYEOF'
import os, sys, tempfile, zipfile
wheel, pkg = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    names = [n for n in z.namelist() if n.startswith("asbuilt/_native") and n.endswith(".so")]
    if len(names) != 1:
        sys.exit(f"install.sh: expected one asbuilt/_native*.so in {wheel}, found {names}")
    libs = [n for n in z.namelist() if "libTK" in n]
    if libs:
        sys.exit(f"install.sh: the wheel bundles OCCT libraries {libs}: refusing (two OCCTs in FreeCAD)")
    data = z.read(names[0])
target = os.path.join(pkg, "_native.abi3.so")
if os.path.exists(target) and open(target, "rb").read() == data:
    print("install.sh: asbuilt/_native.abi3.so unchanged", file=sys.stderr)
else:
    fd, tmp = tempfile.mkstemp(dir=pkg, prefix="._native", suffix=".so.tmp")
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(tmp, 0o755)
    os.replace(tmp, target)
    print(f"install.sh: installed {target} ({len(data)} bytes)", file=sys.stderr)
PYEOF

# 4. link the workbench into FreeCAD's user Mod folder
MOD="$("$PY" - <<'PYEOF'
import sys
sys.path.append("/usr/lib/freecad-python3/lib")
try:
    import FreeCAD
    print(FreeCAD.getUserAppDataDir() + "Mod")
except Exception:
    import os
    print(os.path.expanduser("~/.local/share/FreeCAD/Mod"))
PYEOF
)"
MOD="${MOD%/}"
mkdir -p "$MOD"
LINK="$MOD/AsBuilt"
if [ -L "$LINK" ] && [ "$(readlink -f "$LINK")" = "$(readlink -f "$HERE/AsBuilt")" ]; then
    :
else
    if [ -e "$LINK" ] && [ ! -L "$LINK" ]; then
        log "$LINK exists and is not a link: moving it to $LINK.bak"
        rm -rf "$LINK.bak"
        mv "$LINK" "$LINK.bak"
    fi
    ln -sfn "$HERE/AsBuilt" "$LINK"
    log "linked $LINK -> $HERE/AsBuilt"
fi

# smoke check: the module loads in FreeCAD's python after FreeCAD (one OCCT in the process)
"$PY" - "$HERE/AsBuilt" <<'PYEOF'
import sys
sys.path.insert(0, sys.argv[1])
sys.path.append("/usr/lib/freecad-python3/lib")
import FreeCAD, Part  # noqa: F401  (loads FreeCAD's OCCT first, as in the GUI)
import asbuilt
print(f"install.sh: asbuilt {asbuilt.__version__} loads in FreeCAD's python", file=sys.stderr)
PYEOF
