#!/usr/bin/env bash
# Runs every benchmark program of a build directory and prints its figures.
# Everything it prints is also appended to bench/RESULTS.md, under the date, the commit, the
# machine and the command line, so that the figures quoted anywhere can be traced to a run.
set -euo pipefail
BUILD=${1:-build}
RESULTS="$(dirname "$0")/RESULTS.md"
{
  echo
  echo "## $(date -u '+%Y-%m-%d %H:%M UTC'), commit $(git -C "$(dirname "$0")" rev-parse --short HEAD 2>/dev/null || echo '?')"
  echo
  echo "Machine: $(nproc) cores ($(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1)), $(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo) RAM. Command: \`bench/run.sh $*\` with MESHPIPE_SIMPLIFY_SIZES='${MESHPIPE_SIMPLIFY_SIZES:-}' MESHPIPE_PEERS_SIZES='${MESHPIPE_PEERS_SIZES:-}' MESHPIPE_SELECT_FACES='${MESHPIPE_SELECT_FACES:-}' MESHPIPE_BENCH_SIZES='${MESHPIPE_BENCH_SIZES:-}'"
  echo
  echo '```'
} >>"$RESULTS"
exec > >(tee -a "$RESULTS") 2>&1
trap 'echo "\`\`\`" >>"$RESULTS"' EXIT
for b in "$BUILD"/bench/bench_*; do
  [ -x "$b" ] || continue
  case "$(basename "$b")" in
    bench_simplify | bench_peers | bench_meshopt_file) continue ;;  # not Google Benchmark: below
  esac
  echo "== $(basename "$b")"
  "$b" --benchmark_counters_tabular=true
done
echo "== simplification against meshoptimizer (bench_simplify)"
"$BUILD/bench/bench_simplify" ${MESHPIPE_SIMPLIFY_SIZES:-bunny 1M 4M 16M}
if [ -n "${MESHPIPE_LARGE_SIZES:-}" ]; then  # (opt-in: 64M faces take about 15 minutes)
  echo "== large scans: meshoptimizer in memory against the store path (bench_simplify_large.sh)"
  bash "$(dirname "$0")/bench_simplify_large.sh" "$BUILD" $MESHPIPE_LARGE_SIZES
fi
echo "== CGAL simplification with the same compare (bench_peers)"
"$BUILD/bench/bench_peers" ${MESHPIPE_PEERS_SIZES:-bunny 1M}
echo "== selections on a store (bench/bench_select.py)"
/usr/bin/python3 "$(dirname "$0")/bench_select.py" --faces "${MESHPIPE_SELECT_FACES:-50M}" \
  --build "$BUILD"
echo "== store import/export (bench/bench_store.sh)"
bash "$(dirname "$0")/bench_store.sh" "$BUILD" ${MESHPIPE_BENCH_SIZES:-10M 50M 200M}
