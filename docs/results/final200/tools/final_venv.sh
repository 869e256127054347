#!/usr/bin/env bash
# The final comparison's own interpreter: a virtual environment with exactly ../requirements.txt (the
# runtime packages pinned on 2026-12-21), so that runs in later sessions simulate and learn with the same
# libraries whatever a fresh setup would resolve by then. run_final.sh runs its python ($FINAL_PY).
#   final_venv.sh [VENV]   (default: $FINAL_VENV or /work/final_venv)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=${1:-${FINAL_VENV:-/work/final_venv}}
"${PYTHON:-python3}" -m venv --clear "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
# torch first and alone, as scripts/setup.sh does: the CPU wheel, never a CUDA build pulled by another pin
"$venv/bin/python" -m pip install -q "$(grep '^torch==' "$here/../requirements.txt")"
"$venv/bin/python" -m pip install -q -r "$here/../requirements.txt"
"$venv/bin/python" - <<'PY'
import mujoco, numpy, torch
print(f"[final_venv] ok: torch {torch.__version__}, mujoco {mujoco.__version__}, numpy {numpy.__version__}")
PY
