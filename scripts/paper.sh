#!/usr/bin/env bash
# The project's main job: the paper's scenario end to end through the Python command line.
# Builds and installs the package (with the plotting extra) into .venv, simulates the `paper`
# preset over t in [0, 80], prints the summary and writes the result, the figures and a GIF.
# Extra arguments go to `tvset run` (e.g. `bash scripts/paper.sh --policy paper`).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
echo "== building and installing tvset[plot] into .venv"
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q ".[plot]"

echo "== tvset run --preset paper"
mkdir -p out
.venv/bin/python -m tvset run --preset paper \
  --out out/paper.npz --plots out/figures --animation out/paper.gif "$@"

echo
echo "The paper's figures: out/figures/phase_portrait.png (Fig. 1), out/figures/formation.png (Fig. 2),"
echo "out/figures/control_forces.png (Fig. 3); the animation: out/paper.gif;"
echo "the full result: out/paper.npz (load it with tvset.load)."
