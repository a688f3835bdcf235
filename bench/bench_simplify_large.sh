#!/usr/bin/env bash
# Simplification at the sizes MeshPipe is for: meshoptimizer 0.18 (bench_meshopt_file: the
# whole mesh in memory, as meshopt_simplify needs it) against MeshPipe's store path under a
# memory budget (`meshpipe simplify`, store to store), on a synthetic scan, at 10% and 1%.
# Each tool runs in its own process: its time, its peak memory (/usr/bin/time) and the
# symmetric error of its result (`meshpipe compare` against the input store), as a fraction
# of the bounding-box diagonal. meshoptimizer's time is meshopt_simplify's alone (its reading
# and writing not counted); MeshPipe's is the whole command (reading and writing the store
# included).
#
#   bench/bench_simplify_large.sh [BUILD_DIR] [SIZE...]     default: build 64M
#   WORK (default /tmp/meshpipe-bench) keeps the scans and stores; MEMORY (default 1G) is
#   MeshPipe's budget (and compare's); COMPARE=0 skips the errors. A size needs about 60
#   bytes per face of disk in WORK.
set -euo pipefail
BUILD=${1:-build}
shift || true
SIZES=("$@")
[ ${#SIZES[@]} -eq 0 ] && SIZES=(64M)
WORK=${WORK:-/tmp/meshpipe-bench}
MEMORY=${MEMORY:-1G}
MP="$BUILD/tools/meshpipe"
MO="$BUILD/bench/bench_meshopt_file"
mkdir -p "$WORK"

# peak resident memory in MiB and wall seconds of a /usr/bin/time -v report
peak() { awk '/Maximum resident/ {printf "%.0f", $6 / 1024}' "$1"; }
wall() { awk -F': ' '/Elapsed/ {n = split($2, p, ":"); s = 0; for (i = 1; i <= n; ++i) s = s * 60 + p[i]; printf "%.1f", s}' "$1"; }
# "max% mean%" of the symmetric distance that `meshpipe compare` prints
errors() {
  "$MP" compare "$1" "$2" --memory "$MEMORY" |
    sed -n 's/^symmetric.*max [^ ]* (\([^)]*\)).*mean [^ ]* (\([^)]*\)).*/\1 \2/p'
}

# meshoptimizer's peak, measured at 64M faces: 124 bytes per face (7.9 GB); a size that
# would not fit this machine's memory is skipped, and said so
mem_kib=$(awk '/MemTotal/ {print $2}' /proc/meminfo)

rows=()
for size in "${SIZES[@]}"; do
  ply="$WORK/synth_$size.ply"
  store="$WORK/large_$size.mps"
  [ -f "$ply" ] || "$MP" synth "$ply" --faces "$size" --seed 11 > /dev/null
  [ -d "$store" ] || "$MP" import "$ply" "$store" --memory "$MEMORY" > /dev/null
  in_faces=$("$MP" info "$store" | awk '$1 == "faces" {print $2; exit}')
  # the timed runs first, then the comparisons (which take longer than the runs)
  for ratio in 0.1 0.01; do
    pct=$(awk -v r="$ratio" 'BEGIN {printf "%g%%", 100 * r}')
    out_mo="$WORK/large_${size}_mo_$ratio.ply"
    out_mp="$WORK/large_${size}_mp_$ratio.mps"
    if [ $((in_faces / 1024 * 124)) -lt $((mem_kib * 9 / 10)) ]; then
      /usr/bin/time -v "$MO" "$ply" "$out_mo" "$ratio" > "$WORK/mo.out" 2> "$WORK/mo.time"
      read -r _ secs _ faces < "$WORK/mo.out"
      rows+=("$size|$pct|meshoptimizer 0.18|$secs|$(peak "$WORK/mo.time")|$faces|$out_mo")
    else
      rows+=("$size|$pct|meshoptimizer 0.18|-|needs ~$((in_faces / 1024 * 124 / 1048576)) GiB|-|")
    fi
    rm -rf "$out_mp"
    /usr/bin/time -v "$MP" simplify "$store" "$out_mp" --ratio "$ratio" --memory "$MEMORY" \
      > "$WORK/mp.out" 2> "$WORK/mp.time"
    faces=$("$MP" info "$out_mp" | awk '$1 == "faces" {print $2; exit}')
    rows+=("$size|$pct|meshpipe store ($MEMORY)|$(wall "$WORK/mp.time")|$(peak "$WORK/mp.time")|$faces|$out_mp")
  done
done

printf "%-6s %6s %-26s %9s %9s %10s %10s %10s\n" input target tool "time s" "peak MiB" \
  "faces out" "max err" "mean err"
for r in "${rows[@]}"; do
  IFS='|' read -r size pct tool secs pk faces out <<< "$r"
  err="- -"
  [ -n "$out" ] && [ "${COMPARE:-1}" != 0 ] && err=$(errors "$WORK/large_$size.mps" "$out")
  printf "%-6s %6s %-26s %9s %9s %10s %10s %10s\n" "$size" "$pct" "$tool" "$secs" "$pk" "$faces" $err
done
