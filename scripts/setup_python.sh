#!/usr/bin/env bash
# Builds the Python package `unload_gym` (sim-py/: PyO3, built by maturin) as a wheel in
# target/wheels/ and installs it into the project's venv (.venv, made by setup.sh), with
# what its tests use: Gymnasium, Stable-Baselines3, and the full dependency set of the
# torch wheel already there (SB3 imports torch, whose Python module needs the CUDA
# libraries even on a CPU; about 4.7 GB). Safe to run again: pip skips what is there and
# the build is incremental.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
"$root/scripts/setup.sh"
if ! "$venv/bin/python" -c "import maturin, gymnasium, stable_baselines3, torch" 2>/dev/null; then
  echo "setup_python: installing maturin, gymnasium, stable-baselines3 and torch's dependencies into $venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check \
    "maturin==1.16.0" "gymnasium==1.4.0" "stable-baselines3==2.9.2" "numpy<3" "torch==2.11.0"
fi
echo "setup_python: building the unload_gym wheel (release)"
rm -f "$root"/target/wheels/unload_gym-*.whl
(cd "$root" && "$venv/bin/maturin" build --quiet --release -m sim-py/Cargo.toml \
  -i "$venv/bin/python" -o target/wheels)
"$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps \
  "$root"/target/wheels/unload_gym-*.whl
echo "setup_python: unload_gym installed into $venv ($(ls "$root"/target/wheels/unload_gym-*.whl))"
