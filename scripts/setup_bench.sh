#!/usr/bin/env bash
# Makes `.venv-bench`: a Python venv with torch 2.11.0 (the version tch 0.24 links) for
# the PyTorch reference of `unload bench learner`. Only the benchmark needs it; CI does
# not. CPU only: torch itself with --no-deps, the two small CUDA runtime wheels its
# import needs, and the pure-Python packages `import torch` pulls in; no CUDA wheels
# beyond those (about 540 MB download). Safe to run again: it skips what is there.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv-bench"
torch_version=2.11.0

if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c "import torch; assert torch.__version__.startswith('$torch_version')" 2>/dev/null; then
  echo "setup_bench: installing torch $torch_version into $venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps \
    "torch==$torch_version" nvidia-cuda-runtime==13.0.96 nvidia-cuda-cupti==13.0.85
  "$venv/bin/pip" install --quiet --disable-pip-version-check \
    typing-extensions filelock sympy networkx jinja2 fsspec
fi
"$venv/bin/python" -c "import torch; print('setup_bench: torch', torch.__version__, 'at $venv')"
