#!/usr/bin/env bash
# Fuzz the point-cloud readers, one cargo-fuzz target per format.
#
#   rust/core/fuzz/run.sh [SECONDS_PER_TARGET] [TARGET...]     (default 600 s, all targets)
#
# Seed corpora are built at run time from ../shared/data/real (nothing from shared/ is copied
# into the repository): each target's corpus lives in target/fuzz-corpus/<target>/ (ignored).
# Crashers land in rust/core/fuzz/artifacts/<target>/; turn each into a regression test in
# rust/core/tests/ (io_<format>.rs) before fixing it.
# Needs `cargo install cargo-fuzz`. Without nightly, RUSTC_BOOTSTRAP=1 lets the stable
# toolchain accept the -Z flags cargo-fuzz passes.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
data="$(cd "$here/../../../.." && pwd)/shared/data/real"
secs="${1:-600}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(e57 pcd las ptx pts ply xyz)
export RUSTC_BOOTSTRAP=1
declare -A globs=(
  [e57]="e57/*.e57" [pcd]="pcl/*.pcd" [las]="las/*.las las/*.laz" [ptx]="ptx_pts/*.ptx"
  [pts]="ptx_pts/*.pts" [ply]="stanford_bunny/bun000.ply scanner_sim_pawn/pawn_ring.ply" [xyz]="ptx_pts/*.pts"
)
cd "$here"
for t in "${targets[@]}"; do
  corpus="$here/target/fuzz-corpus/$t"
  mkdir -p "$corpus"
  for g in ${globs[$t]}; do
    for f in $data/$g; do
      # Large seeds slow libFuzzer down: files up to 256 KiB whole, the first 64 KiB of the rest.
      [ -f "$f" ] || continue
      if [ "$(stat -c %s "$f")" -le 262144 ]; then cp "$f" "$corpus/seed_$(basename "$f")"
      else head -c 65536 "$f" > "$corpus/seed_head_$(basename "$f")"; fi
    done
  done
  echo "== $t: ${secs}s, corpus $(ls "$corpus" | wc -l) files"
  cargo fuzz run "$t" "$corpus" -- -max_total_time="$secs" -max_len=262144 -rss_limit_mb=2048 \
    -malloc_limit_mb=1024 -timeout=10 -print_final_stats=1 2>&1 | tail -n 25 || echo "== $t: finding (see artifacts/$t)"
done
