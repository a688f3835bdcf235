#!/usr/bin/env bash
# The main job on a built-in example: generate a scan-like mesh with `meshpipe synth`, write
# it, read it back in every format and print its report, run a Python pipeline on its store,
# simplify the store to 10% (keeping its passes as levels of detail) and measure how far that
# is from the scan.
set -euo pipefail
MESHPIPE=${MESHPIPE:-meshpipe}
OUT=${DEMO_DIR:-/tmp/meshpipe-demo}
FACES=${DEMO_FACES:-500000}
mkdir -p "$OUT"

echo "== meshpipe synth: a scan-like mesh of about $FACES faces"
"$MESHPIPE" synth "$OUT/scan.ply" --faces "$FACES" --seed 7
echo
echo "== meshpipe info: read it back"
"$MESHPIPE" info "$OUT/scan.ply"
echo
echo "== meshpipe convert: PLY -> OBJ -> STL, each read back"
"$MESHPIPE" convert "$OUT/scan.ply" "$OUT/scan.obj"
"$MESHPIPE" convert "$OUT/scan.obj" "$OUT/scan.stl"
"$MESHPIPE" info "$OUT/scan.stl" --json
echo
echo "== meshpipe import: the scan as a chunked store, within 256 MiB"
rm -rf "$OUT/scan.mps"
"$MESHPIPE" import "$OUT/scan.ply" "$OUT/scan.mps" --memory 256M --chunk-faces 65536
"$MESHPIPE" info "$OUT/scan.mps" --memory 64M --stats
"$MESHPIPE" verify "$OUT/scan.mps"
echo
echo "== meshpipe run: a Python pipeline on the store (selections, components, delete, commit)"
"$MESHPIPE" run --memory 256M "$(dirname "$0")/demo_pipeline.py" "$OUT/scan.mps"
"$MESHPIPE" verify "$OUT/scan.mps"
echo
echo "== meshpipe export: the store back to PLY, seam copies welded"
"$MESHPIPE" export "$OUT/scan.mps" "$OUT/scan_from_store.ply" --memory 64M
"$MESHPIPE" info "$OUT/scan_from_store.ply"
echo
echo "== meshpipe simplify: the store to 10% of its faces within 256 MiB (chunks in parallel,"
echo "   seams locked, then regrouped so that no seam line is left), each pass kept as a level"
echo "   of detail"
rm -rf "$OUT/scan_10.mps"
"$MESHPIPE" simplify "$OUT/scan.mps" "$OUT/scan_10.mps" --ratio 0.1 --memory 256M --keep-levels
"$MESHPIPE" info "$OUT/scan_10.mps" | grep "levels of detail"
"$MESHPIPE" verify "$OUT/scan_10.mps"
echo
echo "== meshpipe compare: how far the simplified surface is from the scan (Metro-style)"
"$MESHPIPE" compare "$OUT/scan_from_store.ply" "$OUT/scan_10.mps" --samples 1000000 --memory 256M
echo
echo "demo files are in $OUT"
