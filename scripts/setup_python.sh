#!/usr/bin/env bash
# Builds the Python package `unload_gym` (sim-py/: PyO3, built by maturin) as a wheel in
# target/wheels/ and installs it into the project's venv (.venv, made by setup.sh), with
# what its tests use: maturin, numpy and Gymnasium. With --stable-baselines3 (the slow
# tier) it also installs Stable-Baselines3 and the full dependency set of the torch
# wheel already there (SB3 imports torch, whose Python module needs the CUDA libraries
# even on a CPU; about 4.7 GB). Safe to run again: pip skips what is there and the
# build is incremental.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
"$root/scripts/setup.sh"
pip() { "$venv/bin/pip" install --quiet --disable-pip-version-check "$@"; }
if ! "$venv/bin/python" -c "import maturin, gymnasium, numpy" 2>/dev/null; then
  echo "setup_python: installing maturin, numpy and gymnasium into $venv"
  pip "maturin==1.16.0" "gymnasium==1.4.0" "numpy<3"
fi
if [[ "${1:-}" == "--stable-baselines3" ]] &&
  ! "$venv/bin/python" -c "import stable_baselines3, torch" 2>/dev/null; then
  echo "setup_python: installing stable-baselines3 and torch's dependencies into $venv"
  pip "stable-baselines3==2.9.2" "torch==2.11.0"
fi
echo "setup_python: building the unload_gym wheel (release)"
rm -f "$root"/target/wheels/unload_gym-*.whl
(cd "$root" && "$venv/bin/maturin" build --quiet --release -m sim-py/Cargo.toml \
  -i "$venv/bin/python" -o target/wheels)
"$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps \
  "$root"/target/wheels/unload_gym-*.whl
echo "setup_python: unload_gym installed into $venv ($(ls "$root"/target/wheels/unload_gym-*.whl))"
