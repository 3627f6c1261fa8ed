#!/usr/bin/env bash
# Sets up swingctl on a fresh machine: a virtual environment in .venv with the CPU build of
# PyTorch (installed first: a bare `torch` would pull a multi-GB CUDA build) and swingctl
# itself with its development extras and the ray extra (collect --ray: its test runs in CI),
# every package at the version constraints.txt pins.
# With --services it also installs and starts what the full test suite talks to: a PostgreSQL
# server on loopback and Debian's Chromium, and makes .venv-lerobot, LeRobot's dataset reader in
# an environment of its own (scripts/lerobot-env.sh; tests/test_lerobot_export.py), in the
# background beside the main install.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ "${1:-}" = "--services" ]; then
  bash scripts/lerobot-env.sh &
  lerobot_env=$!
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# constraints.txt pins every package to what the README's numbers were measured with
.venv/bin/python -m pip install -q -c constraints.txt torch==2.13.0
# setuptools warns that an editable install's source folders "may take precedence during
# imports": here they are the packages, so the warning says nothing to whoever runs this
PYTHONWARNINGS="ignore:Editable installation" \
  .venv/bin/python -m pip install -q -c constraints.txt -e ".[dev,ray,sysid]"
if [ "${1:-}" = "--services" ]; then
  bash scripts/services.sh
  wait "$lerobot_env" || { echo "scripts/lerobot-env.sh failed" >&2; exit 1; }
fi
