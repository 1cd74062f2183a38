#!/usr/bin/env bash
# Installs what the build needs into the project: libtorch (from the torch wheel on
# PyPI) in a project-local venv, and a .cargo/config.toml that points tch at it; and
# Debian's `prometheus` package (promtool and prometheus, used by the tests and to
# watch a run); and kubernetes-validate in the same venv (tests/k8s_manifests.rs).
# Safe to run again: it skips what is already there.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
torch_version=2.11.0

if ! command -v promtool >/dev/null || ! command -v prometheus >/dev/null; then
  echo "setup: installing Debian's prometheus package (promtool, prometheus)"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends prometheus >/dev/null \
    || { $sudo apt-get update >/dev/null && $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends prometheus >/dev/null; }
fi

if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c "import importlib.metadata as m; assert m.version('torch').startswith('$torch_version')" 2>/dev/null; then
  echo "setup: installing libtorch $torch_version into $venv (about 540 MB)"
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps \
    "torch==$torch_version" nvidia-cuda-runtime==13.0.96 nvidia-cuda-cupti==13.0.85
fi
if [ ! -x "$venv/bin/kubernetes-validate" ]; then
  echo "setup: installing kubernetes-validate into $venv (offline checks of deploy/k8s/)"
  "$venv/bin/pip" install --quiet --disable-pip-version-check "kubernetes-validate==1.37.0"
fi
libtorch=$("$venv/bin/python" - <<'PY'
import pathlib, importlib.util
print(pathlib.Path(importlib.util.find_spec("torch").origin).parent)
PY
)
mkdir -p "$root/.cargo"
cat > "$root/.cargo/config.toml" <<TOML
# Written by scripts/setup.sh: where tch finds libtorch.
[env]
LIBTORCH = "$libtorch"
# The interpreter PyO3 builds sim-py (the Python package) for.
PYO3_PYTHON = "$venv/bin/python"

# Binaries and tests find libtorch's shared libraries without LD_LIBRARY_PATH.
[target.x86_64-unknown-linux-gnu]
rustflags = ["-C", "link-arg=-Wl,-rpath,$libtorch/lib"]
TOML
echo "setup: LIBTORCH=$libtorch"
