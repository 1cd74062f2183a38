#!/usr/bin/env bash
# Runs the benchmarks of two builds in the same session, alternated so that both see
# the same machine (base first in odd rounds, this build first in even ones):
# `unload bench sim`, `replay`, `learner` (the quick preset's network, width / 8) and
# `transport` ROUNDS times each (default 3, about 3 minutes a round on 2 cores), then
# `system` once each unless SYSTEM=0 (its phases measure for tens of seconds already;
# about 9 minutes each). Writes one JSON object per run, one per line, {"bench",
# "build", "round", "args", "result"}, to OUT, which must not exist;
# scripts/bench_against_table.py OUT [MORE...] prints the figures side by side.
# Usage: [ROUNDS=N] [SYSTEM=0] [PYTHON=...] scripts/bench_against.sh BASE_EXE [OUT]
#   BASE_EXE: another build's `unload` (e.g. of an earlier commit, built in its own
#   target dir); this build's is target/release/unload (`cargo build --release` first).
#   OUT: default runs/bench-against.jsonl. PYTHON: the interpreter with torch 2.11.0
#   for `bench learner`'s PyTorch side (default: its own, .venv-bench).
set -euo pipefail
fail() { echo "bench_against: $*" >&2; exit 1; }
[ $# -ge 1 ] || fail "usage: scripts/bench_against.sh BASE_EXE [OUT]"
base=$(realpath "$1") || fail "$1 does not exist"
out=$(realpath -m "${2:-runs/bench-against.jsonl}")
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
this=$root/target/release/unload
[ -x "$base" ] || fail "$base is not an executable"
[ -x "$this" ] || fail "build this one first: cargo build --release"
[ ! -e "$out" ] || fail "$out exists: pass another OUT (the table script reads several)"
rounds=${ROUNDS:-3}
learner_args=(--width-divisor 8 --updates 10 --acts 50)
[ -n "${PYTHON:-}" ] && learner_args+=(--python "$PYTHON")
mkdir -p "$(dirname "$out")"

run() { # bench round build args...
  local bench=$1 round=$2 build=$3 exe=$this result
  shift 3
  [ "$build" = base ] && exe=$base
  echo "bench_against: $bench, round $round, $build ($(date +%T))" >&2
  result=$("$exe" bench "$bench" --json "$@" | tail -1)
  python3 -c 'import json, sys; json.loads(sys.argv[1])' "$result" 2>/dev/null \
    || fail "$build's bench $bench printed no JSON object last: ${result:0:200}"
  printf '{"bench":"%s","build":"%s","round":%s,"args":"%s","result":%s}\n' \
    "$bench" "$build" "$round" "$*" "$result" >> "$out"
}

for round in $(seq "$rounds"); do
  order="base this"
  [ $((round % 2)) = 0 ] && order="this base"
  for build in $order; do
    run sim "$round" "$build" --episodes 3
    run replay "$round" "$build"
    run learner "$round" "$build" "${learner_args[@]}"
    run transport "$round" "$build" --seconds 5
  done
done
if [ "${SYSTEM:-1}" != 0 ]; then
  for build in base this; do
    run system 1 "$build" --seconds 15
  done
fi
echo "bench_against: wrote $out" >&2
