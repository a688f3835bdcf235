#!/usr/bin/env bash
# Runs every benchmark program of a build directory and prints its figures.
set -euo pipefail
BUILD=${1:-build}
for b in "$BUILD"/bench/bench_*; do
  [ -x "$b" ] || continue
  echo "== $(basename "$b")"
  "$b" --benchmark_counters_tabular=true
done
echo "== store import/export (bench/bench_store.sh)"
bash "$(dirname "$0")/bench_store.sh" "$BUILD" ${MESHPIPE_BENCH_SIZES:-10M 50M 200M}
