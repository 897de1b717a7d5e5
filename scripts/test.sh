#!/usr/bin/env bash
# Runs every test of the project: Rust (unit, property, integration, doc tests) and the Python
# suite against the installed package. Sets up what it needs itself (a .venv, the package).
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo test"
cargo test --workspace --all-targets
cargo test --workspace --doc

echo "== python: build and install the package into .venv"
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q ".[test]"

echo "== mypy.stubtest"
.venv/bin/python -m mypy.stubtest tvset._tvset

echo "== pytest (installed package; run from tests/ so the source tree is not importable)"
set +e
(cd tests && ../.venv/bin/python -m pytest -q python "$@")
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests" >&2
  exit 1
fi
exit "$rc"
