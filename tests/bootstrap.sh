#!/usr/bin/env bash
# Installs what AsBuilt needs on Debian 12 and builds it. Idempotent: when everything is
# present it only checks and runs an (incremental) build, which takes seconds.
#
#   bash tests/bootstrap.sh            # debug build (what the tests use)
#   bash tests/bootstrap.sh --release  # release build (what the demo uses)
#   bash tests/bootstrap.sh --no-build # install only
#
# Needs root or sudo for apt-get. Environment knobs:
#   ASBUILT_SKIP_APT=1        never call apt-get (report what is missing and fail)
#   ASBUILT_SKIP_WORKBENCH=1  do not run freecad_workbench/install.sh
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

profile=dev
build=1
for arg in "$@"; do
  case "$arg" in
    --release) profile=release ;;
    --no-build) build=0 ;;
    -h|--help) sed -n 2,12p "$0"; exit 0 ;;
    *) echo "bootstrap: unknown argument '$arg' (see --help)" >&2; exit 2 ;;
  esac
done

export DEBIAN_FRONTEND=noninteractive
# pyo3 builds against the Debian python (not a pyenv one that may come first on PATH): the one
# FreeCAD uses. PYO3_ENVIRONMENT_SIGNATURE is what maturin sets; setting it for plain cargo too
# keeps pyo3 from being rebuilt at every switch between cargo and maturin (PyO3 issue 1708).
pyo3_env() { # the environment maturin gives pyo3; the same for every cargo call, or pyo3 rebuilds
  export PYO3_PYTHON=/usr/bin/python3
  [ -x /usr/bin/python3 ] && PYO3_ENVIRONMENT_SIGNATURE=$(/usr/bin/python3 -c \
    'import sys; v = sys.version_info; print(f"{sys.implementation.name}-{v[0]}.{v[1]}-{64 if sys.maxsize > 2**32 else 32}bit")') \
    && export PYO3_ENVIRONMENT_SIGNATURE
  return 0
}
pyo3_env
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"

# ---------------------------------------------------------------------------------------------
# Timing helpers: every step prints its duration, and a table at the end.
timing_names=()
timing_secs=()
now() { date +%s.%N; }
step() { # step NAME CMD... : run CMD, record its wall time under NAME
  local name=$1; shift
  local t0 t1 rc=0
  echo "==> [bootstrap] $name"
  t0=$(now)
  # A subshell outside any `||` context, so `set -e` holds inside functions run as steps.
  set +e
  ( set -e; "$@" )
  rc=$?
  set -e
  t1=$(now)
  local dt
  dt=$(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}')
  timing_names+=("$name")
  timing_secs+=("$dt")
  if [ "$rc" -ne 0 ]; then
    echo "!!! [bootstrap] step '$name' failed (exit $rc) after ${dt}s" >&2
    print_timings >&2
    exit "$rc"
  fi
  echo "    [bootstrap] $name: ${dt}s"
}
print_timings() {
  echo "---- bootstrap timings (s) ----"
  local i
  for i in "${!timing_names[@]}"; do
    printf '  %-56s %8s\n' "${timing_names[$i]}" "${timing_secs[$i]}"
  done
}

die() { echo "bootstrap: error: $*" >&2; exit 1; }

# ---------------------------------------------------------------------------------------------
# Privilege for apt-get
as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1; then sudo -E "$@"
  else die "need root or sudo to run: $*"
  fi
}

is_installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'; }

APT_PACKAGES=(
  freecad
  libocct-foundation-dev libocct-modeling-data-dev libocct-modeling-algorithms-dev
  libocct-data-exchange-dev libocct-ocaf-dev
  xvfb xauth xdotool
  python3-venv python3-numpy python3-pytest
  g++ pkg-config
  curl ca-certificates git
)

apt_updated=0
apt_install() { # apt_install PKG... : install those not yet installed
  local missing=() p
  for p in "$@"; do is_installed "$p" || missing+=("$p"); done
  if [ "${#missing[@]}" -eq 0 ]; then
    echo "    all ${#} apt packages present"
    return 0
  fi
  echo "    missing apt packages: ${missing[*]}"
  command -v apt-get >/dev/null 2>&1 || die "apt-get not found: this script targets Debian 12"
  [ "${ASBUILT_SKIP_APT:-0}" = 1 ] && die "ASBUILT_SKIP_APT=1 but packages are missing: ${missing[*]}"
  if [ "$apt_updated" = 0 ]; then
    as_root apt-get update -q
    apt_updated=1
  fi
  as_root apt-get install -y -q "${missing[@]}" </dev/null
}

# ---------------------------------------------------------------------------------------------
# Rust toolchain: Debian 12's cargo (1.63-era) is older than the workspace's rust-version,
# so the toolchain comes from rustup (into ~/.cargo), installed if absent.
required_rust() {
  sed -n 's/^rust-version *= *"\([0-9.]*\)".*/\1/p' Cargo.toml | head -n 1
}
version_ge() { # version_ge A B : A >= B (dotted versions)
  [ "$(printf '%s\n%s\n' "$2" "$1" | sort -V | head -n 1)" = "$2" ]
}
ensure_rust() {
  local need have
  need=$(required_rust); need=${need:-1.85}
  if ! command -v cargo >/dev/null 2>&1 || ! command -v rustc >/dev/null 2>&1; then
    if ! command -v rustup >/dev/null 2>&1; then
      echo "    no cargo found: installing rustup (stable, minimal profile) into ${CARGO_HOME:-$HOME/.cargo}"
      curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs \
        | sh -s -- -y --no-modify-path --profile minimal --default-toolchain stable </dev/null
    else
      rustup toolchain install stable --profile minimal </dev/null
      rustup default stable
    fi
    hash -r
  fi
  have=$(rustc --version | awk '{print $2}')
  if ! version_ge "$have" "$need"; then
    command -v rustup >/dev/null 2>&1 \
      || die "rustc $have is older than the required $need and rustup is not available ($(command -v rustc))"
    echo "    rustc $have < $need: updating the stable toolchain"
    rustup toolchain install stable --profile minimal </dev/null
    rustup default stable
    have=$(rustc --version | awk '{print $2}')
  fi
  echo "    $(cargo --version); rustc $have (need >= $need)"
  if cargo nextest --version >/dev/null 2>&1; then
    echo "    $(cargo nextest --version | head -n 1)"
  else
    echo "    cargo-nextest not installed: the tests will use plain 'cargo test'"
  fi
}

# ---------------------------------------------------------------------------------------------
# Build, one layer after the other so each layer's (incremental) build time shows.
workspace_members() {
  # members = ["rust/core", ...] in the root Cargo.toml (one line or several)
  tr '\n' ' ' < Cargo.toml | sed -n 's/.*members *= *\[\([^]]*\)\].*/\1/p' | tr -d '",' | tr -s ' ' '\n' | sed '/^$/d'
}
package_name() { # package_name DIR : the [package] name of DIR/Cargo.toml
  awk '/^\[package\]/{p=1;next} /^\[/{p=0} p && /^name *=/{gsub(/.*= *"|".*/,""); print; exit}' "$1/Cargo.toml"
}
check_workspace() {
  local m missing=()
  [ -f Cargo.toml ] || die "no Cargo.toml at $root"
  for m in $(workspace_members); do
    [ -f "$m/Cargo.toml" ] || missing+=("$m")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    die "workspace members without a Cargo.toml: ${missing[*]} (cargo cannot load the workspace until they exist)"
  fi
}

# Per-layer build times from cargo's --timings report (an HTML page with a JSON UNIT_DATA
# table). "sum of units" adds the wall times of that layer's compile units (they overlap on
# several cores; a build-script run of asbuilt-occt is the C++ compile of cpp/); "done at" is
# when its last unit finished, counted from the start of the build.
print_layer_times() {
  local dir=${CARGO_TARGET_DIR:-target}/cargo-timings
  [ -f "$dir/cargo-timing.html" ] || return 1
  /usr/bin/python3 - "$dir/cargo-timing.html" <<'PY'
import json, re, sys
html = open(sys.argv[1], encoding="utf-8").read()
m = re.search(r"const UNIT_DATA = (\[.*?\]);\s*\n", html, re.S)
units = [u for u in json.loads(m.group(1)) if u.get("duration", 0) > 0]
layers = {}
for u in units:
    name = u["name"]
    key = name if name.startswith("asbuilt") else "third-party crates"
    part = "build script" if "build-script" in u.get("target", "") else "rust"
    L = layers.setdefault(key, {"cpu": 0.0, "script": 0.0, "end": 0.0, "n": 0})
    L["cpu"] += u["duration"]
    if part == "build script" and key != "third-party crates":
        L["script"] += u["duration"]
    L["end"] = max(L["end"], u["start"] + u["duration"])
    L["n"] += 1
if not layers:
    print("    per-layer build times: nothing was compiled (everything up to date)")
    sys.exit(0)
order = ["third-party crates", "asbuilt-core", "asbuilt-occt", "asbuilt-synth", "asbuilt-py", "asbuilt-cli"]
keys = [k for k in order if k in layers] + sorted(k for k in layers if k not in order)
print("    per-layer build times (s; from cargo --timings):")
print("      %-20s %6s %13s %13s %8s" % ("layer", "units", "sum of units", "build script", "done at"))
for k in keys:
    L = layers[k]
    print("      %-20s %6d %13.1f %13s %8.1f" % (k, L["n"], L["cpu"],
          ("%.1f" % L["script"]) if L["script"] else "-", L["end"]))
PY
}

cargo_profile_flag=()
[ "$profile" = release ] && cargo_profile_flag=(--release)

# ---------------------------------------------------------------------------------------------
echo "AsBuilt bootstrap in $root (profile: $profile)"
t_all0=$(now)

step "apt packages" apt_install "${APT_PACKAGES[@]}"
step "rust toolchain" ensure_rust
pyo3_env  # now that /usr/bin/python3 is surely there

data="$root/../shared/data/real"
if [ -f "$data/SOURCES.md" ]; then
  echo "    test data: $(cd "$data" && pwd)"
else
  echo "    warning: shared test data not found at $data (tests that need it will skip or fail)" >&2
fi

if [ "$build" = 1 ]; then
  step "workspace check" check_workspace
  # One build of the whole workspace (building layer by layer with `-p` would compile the
  # shared dependencies again with other feature sets). For the tests it includes the test
  # targets, so the test suite afterwards only runs them. The per-layer times come from
  # cargo's --timings report (see print_layer_times).
  targets=(--workspace)
  [ "$profile" = dev ] && targets+=(--lib --bins --tests)
  step "cargo build ($profile) ${targets[*]}" cargo build "${cargo_profile_flag[@]}" --timings "${targets[@]}"
  print_layer_times || echo "    (no per-layer times: could not read target/cargo-timings/cargo-timing.html)"

  if [ "${ASBUILT_SKIP_WORKBENCH:-0}" != 1 ] && [ -f freecad_workbench/install.sh ]; then
    # The module is built with the same profile as the rest (debug for the tests, release
    # for the demo), unless ASBUILT_PROFILE says otherwise.
    wb_profile=${ASBUILT_PROFILE:-$([ "$profile" = release ] && echo release || echo debug)}
    step "freecad_workbench/install.sh ($wb_profile)" env ASBUILT_PROFILE="$wb_profile" bash freecad_workbench/install.sh
  elif [ ! -f freecad_workbench/install.sh ]; then
    echo "    note: freecad_workbench/install.sh not present yet: workbench not installed"
  fi
fi

t_all1=$(now)
timing_names+=("bootstrap total")
timing_secs+=("$(awk -v a="$t_all0" -v b="$t_all1" 'BEGIN{printf "%.1f", b-a}')")
print_timings
