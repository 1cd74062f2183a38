#!/usr/bin/env bash
# Runs the whole test suite on a fresh machine: installs libtorch if needed, then
# `cargo test` over the workspace (unit tests of every crate and the cross-crate
# tests in tests/, which start real processes).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cargo test --workspace --all-targets "$@"
