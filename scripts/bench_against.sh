#!/usr/bin/env bash
# Runs the benchmarks of two builds in the same session, alternated (base, this, base,
# this) so that both see the same machine: `unload bench sim`, `replay`, `learner`
# (the quick preset's network, width / 8) and `transport` ROUNDS times each (default 3,
# about 3 minutes a round on 2 cores), then `system` once each unless SYSTEM=0 (its
# phases measure for tens of seconds already; about 9 minutes each). Appends one JSON
# object per run, one per line, {"bench", "build", "round", "result"}, to OUT;
# scripts/bench_against_table.py OUT prints the figures side by side.
# Usage: [ROUNDS=N] [SYSTEM=0] scripts/bench_against.sh BASE_EXE [OUT]
#        (OUT default runs/bench-against.jsonl)
# BASE_EXE: another build's `unload` (e.g. of the previous commit, built in its own
# target dir); this build's is target/release/unload (`cargo build --release` first).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
base=${1:?usage: scripts/bench_against.sh BASE_EXE [OUT]}
out=${2:-runs/bench-against.jsonl}
this=target/release/unload
[ -x "$base" ] || { echo "bench_against: $base is not an executable" >&2; exit 1; }
[ -x "$this" ] || { echo "bench_against: build this one first: cargo build --release" >&2; exit 1; }
python=.venv/bin/python
rounds=${ROUNDS:-3}
mkdir -p "$(dirname "$out")"

run() { # bench round build exe args...
  local bench=$1 round=$2 build=$3 exe=$4
  shift 4
  echo "bench_against: $bench, round $round, $build ($(date +%T))" >&2
  local result
  result=$("$exe" bench "$bench" --json "$@" | tail -1)
  printf '{"bench":"%s","build":"%s","round":%s,"result":%s}\n' \
    "$bench" "$build" "$round" "$result" >> "$out"
}

for round in $(seq "$rounds"); do
  for build in base this; do
    exe=$this
    [ "$build" = base ] && exe=$base
    run sim "$round" "$build" "$exe" --episodes 3
    run replay "$round" "$build" "$exe"
    run learner "$round" "$build" "$exe" --width-divisor 8 --updates 10 --acts 50 --python "$python"
    run transport "$round" "$build" "$exe" --seconds 5
  done
done
if [ "${SYSTEM:-1}" != 0 ]; then
  for build in base this; do
    exe=$this
    [ "$build" = base ] && exe=$base
    run system 1 "$build" "$exe" --seconds 15
  done
fi
echo "bench_against: wrote $out" >&2
