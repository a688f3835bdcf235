#!/usr/bin/env bash
# Import and export throughput and peak RSS of the out-of-core store, for synthetic scans of
# several sizes at one fixed memory budget. Prints one row per size.
#   bench/bench_store.sh [BUILD_DIR] [SIZES...]     default sizes: 10M 50M 200M
# Environment: BUDGET (default 1G), WORK (scratch folder, default /tmp/meshpipe-bench; needs
# about 80 bytes per face of free space).
set -euo pipefail
BUILD=${1:-build}
shift || true
SIZES=("$@")
[ ${#SIZES[@]} -gt 0 ] || SIZES=(10M 50M 200M)
BUDGET=${BUDGET:-1G}
WORK=${WORK:-/tmp/meshpipe-bench}
MP="$BUILD/tools/meshpipe"
mkdir -p "$WORK"

peak_kb() { grep "Maximum resident" "$1" | awk '{print $NF}'; }
wall_s() {
  grep "Elapsed (wall clock)" "$1" | awk '{print $NF}' |
    awk -F: '{ if (NF==3) print $1*3600+$2*60+$3; else print $1*60+$2 }'
}

printf "%-8s %12s %10s %10s %10s %12s %10s %10s %10s\n" faces "input MB" "import s" "Mfaces/s" \
  "MB/s" "import RSS" "export s" "Mfaces/s" "exp. RSS"
for n in "${SIZES[@]}"; do
  in="$WORK/synth_$n.ply"
  store="$WORK/synth_$n.mps"
  out="$WORK/synth_${n}_out.ply"
  [ -f "$in" ] || "$MP" synth "$in" --faces "$n" --seed 11 > /dev/null
  rm -rf "$store" "$out"
  /usr/bin/time -v "$MP" import "$in" "$store" --memory "$BUDGET" > "$WORK/import.log" 2> "$WORK/import.time"
  /usr/bin/time -v "$MP" export "$store" "$out" --memory "$BUDGET" > "$WORK/export.log" 2> "$WORK/export.time"
  faces=$(grep -oE '[0-9]+ faces' "$WORK/import.log" | head -1 | awk '{print $1}')
  bytes=$(stat -c %s "$in")
  ti=$(wall_s "$WORK/import.time")
  te=$(wall_s "$WORK/export.time")
  awk -v n="$n" -v f="$faces" -v b="$bytes" -v ti="$ti" -v te="$te" \
    -v ri="$(peak_kb "$WORK/import.time")" -v re="$(peak_kb "$WORK/export.time")" 'BEGIN {
      printf "%-8s %12.0f %10.2f %10.2f %10.1f %9.0f MB %10.2f %10.2f %7.0f MB\n",
        n, b/1e6, ti, f/ti/1e6, b/ti/1e6, ri/1024, te, f/te/1e6, re/1024 }'
  rm -rf "$store" "$out"
done
