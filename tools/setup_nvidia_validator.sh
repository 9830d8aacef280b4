#!/usr/bin/env bash
# Make a separate venv with NVIDIA's asset validator (usd-validation-nvidia).
#
# Why separate: usd-validation-nvidia pins usd-core <26.09 while wakeup needs usd-core 26.11
# (see ../shared/research/engine-rules.md §0.7), so the two cannot share one environment.
# The venv lives outside the repo; tools/compare_validators.py finds it through
# $WAKEUP_NVVAL_VENV (default: $HOME/.cache/wakeup/nvval).
set -euo pipefail
VENV="${WAKEUP_NVVAL_VENV:-$HOME/.cache/wakeup/nvval}"
PY="${WAKEUP_NVVAL_PYTHON:-3.11}"
mkdir -p "$(dirname "$VENV")"
if [ ! -x "$VENV/bin/python" ]; then
  uv venv --python "$PY" "$VENV"
fi
# usd-core <26.09 is what the package itself requires; we pin nothing else.
# the usd-core and numpy pins are the package's own extras ("usd", "numpy")
uv pip install --python "$VENV/bin/python" "usd-validation-nvidia[usd,numpy]"
"$VENV/bin/python" - <<'PY'
import importlib.metadata as m
for name in ("usd-validation-nvidia", "usd-core"):
    print(name, m.version(name))
PY
ls "$VENV/bin" | grep -i valid || true
