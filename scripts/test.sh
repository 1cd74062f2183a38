#!/usr/bin/env bash
# Runs the tests on a fresh machine: installs libtorch if needed, builds and installs
# the Python package (setup_python.sh), then `cargo test` over the workspace.
#
# - `./scripts/test.sh`: the default tier, correctness tests only: the unit tests of
#   every crate and the cross-crate tests in tests/, which start real processes and run
#   the Python package's tests. The tests that run whole multi-process systems run in a
#   second lane beside the others (each test keeps to its own iceoryx2 namespace and
#   run directory, so the two lanes cannot see each other's files).
# - `./scripts/test.sh --slow`: the slow tier alone, the tests marked
#   `#[ignore = "slow tier ..."]`: the soak, learning-quality thresholds, the oracle's
#   search and Stable-Baselines3 (installed first, about 4.7 GB), one at a time. CI runs
#   both tiers.
#
# Other arguments go to `cargo test`'s test binaries (e.g. a test name to filter on).
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ "${1:-}" == "--slow" ]]; then
  shift
  ./scripts/setup_python.sh --stable-baselines3
  cargo test --workspace --all-targets -- --ignored "$@"
  exit
fi
./scripts/setup_python.sh
cargo test --workspace --all-targets --no-run
# The tests in tests/ that run whole systems of processes (the second lane).
systems=(launcher remote_actor remote_learner replay_processes startup_kill)
lane=()
rest=()
for file in tests/*.rs; do
  name=$(basename "$file" .rs)
  if [[ " ${systems[*]} " == *" $name "* ]]; then lane+=(--test "$name"); else rest+=(--test "$name"); fi
done
log=$(mktemp)
cargo test -p unload-rl "${lane[@]}" -- "$@" >"$log" 2>&1 &
systems_pid=$!
status=0
cargo test --workspace --exclude unload-rl --all-targets -- "$@" || status=1
cargo test -p unload-rl --bins "${rest[@]}" -- "$@" || status=1
wait "$systems_pid" || status=1
echo "--- the tests of whole systems (tests/{${systems[*]}}.rs):"
cat "$log"
rm -f "$log"
exit "$status"
