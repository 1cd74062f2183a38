#!/usr/bin/env bash
# Runs the tests on a fresh machine: installs libtorch if needed, builds and installs
# the Python package (setup_python.sh), then `cargo test` over the workspace.
#
# - `./scripts/test.sh`: the default tier, correctness tests only: the unit tests of
#   every crate and the cross-crate tests in tests/, which start real processes and run
#   the Python package's tests.
# - `./scripts/test.sh --slow`: the slow tier alone, the tests marked
#   `#[ignore = "slow tier ..."]`: the soak, learning-quality and numeric-quality
#   thresholds, the oracle's search and Stable-Baselines3 (installed first, about
#   4.7 GB). CI runs both tiers.
#
# Other arguments go to `cargo test` (e.g. `-p unload-sim`).
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ "${1:-}" == "--slow" ]]; then
  shift
  ./scripts/setup_python.sh --stable-baselines3
  cargo test --workspace --all-targets "$@" -- --ignored
else
  ./scripts/setup_python.sh
  cargo test --workspace --all-targets "$@"
fi
