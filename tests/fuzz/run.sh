#!/usr/bin/env bash
# Runs the libFuzzer harnesses of a fuzz build one after the other.
# Usage: tests/fuzz/run.sh BUILD SECONDS [NAME...]   (names: ply obj stl chunk manifest selection;
#        default all)
# Each harness runs for SECONDS (-max_total_time) at nice 10 on BUILD/corpus/NAME (the corpus
# it grows, kept between runs) and BUILD/seeds/NAME (written by the build), with its dictionary
# tests/fuzz/NAME.dict if there is one. Crash, leak, timeout and out-of-memory inputs go to
# BUILD/artifacts/NAME-*; the log of each run to BUILD/logs/NAME.log. Exits non-zero if any
# harness found something.
set -uo pipefail

build=$1
seconds=$2
shift 2
names=("$@")
if [ ${#names[@]} -eq 0 ]; then names=(ply obj stl chunk manifest selection); fi
here=$(cd "$(dirname "$0")" && pwd)

mkdir -p "$build/artifacts" "$build/logs"
failed=()
for name in "${names[@]}"; do
  mkdir -p "$build/corpus/$name"
  args=(-max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1
        -artifact_prefix="$build/artifacts/$name-")
  if [ -f "$here/$name.dict" ]; then args+=(-dict="$here/$name.dict"); fi
  log="$build/logs/$name.log"
  nice -n 10 "$build/tests/fuzz/fuzz_$name" "${args[@]}" "$build/corpus/$name" \
    "$build/seeds/$name" >"$log" 2>&1
  rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  if [ $rc -eq 0 ]; then
    echo "fuzz $name: ok, ${execs:-?} executions in ${seconds} s"
  else
    echo "fuzz $name: FAILED (exit $rc), see $log:"
    grep -E "^==[0-9]+==ERROR|SUMMARY|runtime error|fuzz check failed|uncaught|Test unit written" \
      "$log" | head -8 | sed 's/^/  /'
    failed+=("$name")
  fi
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: found problems in: ${failed[*]} (inputs in $build/artifacts/)"
  exit 1
fi
