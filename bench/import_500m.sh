#!/usr/bin/env bash
# Reproduces the 500-million-face import with a 1 GiB budget: generates the scan (streaming,
# about 9 GB of PLY), imports it, prints the import report and peak RSS, and verifies the store.
# Needs about 60 GB of free disk in WORK.  bench/import_500m.sh [BUILD_DIR]
set -euo pipefail
BUILD=${1:-build}
WORK=${WORK:-/tmp/meshpipe-bench}
MP="$BUILD/tools/meshpipe"
mkdir -p "$WORK"
[ -f "$WORK/synth_500M.ply" ] || "$MP" synth "$WORK/synth_500M.ply" --faces 500M --seed 5
rm -rf "$WORK/synth_500M.mps"
/usr/bin/time -v "$MP" import "$WORK/synth_500M.ply" "$WORK/synth_500M.mps" --memory 1G --stats \
  2> "$WORK/import_500M.time"
grep -E "Maximum resident|Elapsed" "$WORK/import_500M.time"
"$MP" verify "$WORK/synth_500M.mps"
