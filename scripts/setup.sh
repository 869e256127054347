#!/usr/bin/env bash
# One-command setup (README "Setup"): system GL libraries for headless MuJoCo rendering, then a fresh
# virtual environment in .venv with harc-marl and its dev extras installed editable.
#   TORCH_SPEC   torch requirement installed first (default torch==2.13.0, the CPU wheel);
#                e.g. TORCH_SPEC="torch --index-url https://download.pytorch.org/whl/cu124" on a GPU box.
#   PYTHON       interpreter for the venv (default python3)
set -euo pipefail
cd "$(dirname "$0")/.."

gl_packages=(libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libosmesa6)
if command -v dpkg >/dev/null && ! dpkg -s "${gl_packages[@]}" >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "[setup] installing GL libraries for headless rendering: ${gl_packages[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${gl_packages[@]}" >/dev/null
  else
    echo "[setup] warning: missing GL libraries (${gl_packages[*]}); install them for pixel observations" >&2
  fi
fi

"${PYTHON:-python3}" -m venv --clear .venv
.venv/bin/python -m pip install -q --upgrade pip
# torch first, so no other requirement can pull a multi-GB CUDA build where the CPU wheel is wanted
read -r -a torch_spec <<< "${TORCH_SPEC:-torch==2.13.0}"
.venv/bin/python -m pip install -q "${torch_spec[@]}"
.venv/bin/python -m pip install -q -e ".[dev]"
.venv/bin/python - <<'PY'
import torch, mujoco, pettingzoo
print(f"[setup] ok: torch {torch.__version__}, mujoco {mujoco.__version__}, pettingzoo {pettingzoo.__version__}")
PY
