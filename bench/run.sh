#!/usr/bin/env bash
# Runs every benchmark program of a build directory and prints its figures.
set -euo pipefail
BUILD=${1:-build}
for b in "$BUILD"/bench/bench_*; do
  [ -x "$b" ] || continue
  echo "== $(basename "$b")"
  "$b" --benchmark_counters_tabular=true
done
