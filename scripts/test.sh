#!/usr/bin/env bash
# Runs the whole test suite on a fresh machine: installs libtorch if needed, builds and
# installs the Python package (setup_python.sh), then `cargo test` over the workspace
# (unit tests of every crate and the cross-crate tests in tests/, which start real
# processes and run the Python package's tests).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup_python.sh
cargo test --workspace --all-targets "$@"
