#!/usr/bin/env bash
# Makes `.venv-bench`: a Python venv with torch 2.11.0 (the version tch 0.24 links) for
# the PyTorch reference of `unload bench learner`. Only the benchmark needs it; CI does
# not. The benchmark runs on the CPU, but PyPI's only Linux torch 2.11.0 wheel is the
# CUDA build, whose Python module links cuDNN, cuBLAS, NCCL, ... directly: `import
# torch` fails without them (measured: torch --no-deps plus the pure-Python deps stops
# at "libcudnn.so.9: cannot open shared object file"). So this installs torch with its
# full dependency set (about 4.7 GB), plus numpy (torch warns without it); no GPU is
# needed to run it. Safe to run again: it skips what is there.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv-bench"
torch_version=2.11.0

if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c "import torch; assert torch.__version__.startswith('$torch_version')" 2>/dev/null; then
  echo "setup_bench: installing torch $torch_version into $venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check "torch==$torch_version" numpy
fi
"$venv/bin/python" -c "import torch; print('setup_bench: torch', torch.__version__, 'at $venv')"
