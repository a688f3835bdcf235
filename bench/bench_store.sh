#!/usr/bin/env bash
# Import and export throughput and peak RSS of the out-of-core store, for synthetic scans of
# several sizes at one fixed memory budget. Prints one row per size (RSS in MiB, and how far
# above the budget it went, which should stay a small constant), then the seconds of each
# import pass per size.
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
# The budget in KiB, as meshpipe reads it (powers of 1024).
budget_kb=$(awk -v b="$BUDGET" 'BEGIN {
  n = b + 0; u = toupper(substr(b, length(b)));
  if (u == "B") u = toupper(substr(b, length(b) - 1, 1));
  f = (u == "K") ? 1 : (u == "M") ? 1024 : (u == "G") ? 1048576 : (u == "T") ? 1073741824 : 1 / 1024;
  printf "%.0f", n * f }')

echo "budget $BUDGET"
printf "%-6s %9s %9s %9s %8s %11s %9s %9s %9s %11s %8s\n" faces "input MB" "import s" "Mfaces/s" \
  "MB/s" "import RSS" "-budget" "export s" "Mfaces/s" "export RSS" "-budget"
passes=()
for n in "${SIZES[@]}"; do
  in="$WORK/synth_$n.ply"
  store="$WORK/synth_$n.mps"
  out="$WORK/synth_${n}_out.ply"
  [ -f "$in" ] || "$MP" synth "$in" --faces "$n" --seed 11 > /dev/null
  rm -rf "$store" "$out"
  /usr/bin/time -v "$MP" import "$in" "$store" --memory "$BUDGET" --stats > "$WORK/import.log" \
    2> "$WORK/import.time"
  /usr/bin/time -v "$MP" export "$store" "$out" --memory "$BUDGET" > "$WORK/export.log" \
    2> "$WORK/export.time"
  faces=$(grep -oE '[0-9]+ faces' "$WORK/import.log" | head -1 | awk '{print $1}')
  bytes=$(stat -L -c %s "$in")
  ti=$(wall_s "$WORK/import.time")
  te=$(wall_s "$WORK/export.time")
  awk -v n="$n" -v f="$faces" -v b="$bytes" -v ti="$ti" -v te="$te" -v bk="$budget_kb" \
    -v ri="$(peak_kb "$WORK/import.time")" -v re="$(peak_kb "$WORK/export.time")" 'BEGIN {
      printf "%-6s %9.0f %9.2f %9.2f %8.1f %7.0f MiB %5.0f MiB %9.2f %9.2f %7.0f MiB %4.0f MiB\n",
        n, b/1e6, ti, f/ti/1e6, b/ti/1e6, ri/1024, (ri-bk)/1024, te, f/te/1e6, re/1024,
        (re-bk)/1024 }'
  passes+=("$(printf "%-6s %s" "$n" "$(grep -oE 'passes:.*' "$WORK/import.log" | sed 's/;.*//')")")
  rm -rf "$store" "$out"
done
echo "import passes (seconds):"
printf "%s\n" "${passes[@]}"
