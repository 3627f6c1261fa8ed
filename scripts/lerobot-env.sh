#!/usr/bin/env bash
# Makes .venv-lerobot: LeRobot's own dataset reader, in an environment of its own (its pins
# clash with swingctl's), for tests/test_lerobot_export.py, which opens `swingctl dataset
# export` output with `LeRobotDataset`. lerobot 0.4.4 is the newest release for Python 3.11
# (0.5 needs 3.12) and it reads format v3.0. Its dataset reader imports torch, torchvision,
# datasets, av and accelerate; torchvision from PyPI links CUDA torch, so this environment has
# torch 2.14.1 with its CUDA libraries (a few GB, none used), and lerobot itself goes on
# with --no-deps (it asks for torch<2.11). Run by `scripts/setup.sh --services`, in the
# background beside the main install: alone it took 2 min 7 s on 2 busy cores (2026-12-23;
# --no-compile: 2 min 27 s with pip's byte-compiling of torch).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
V=.venv-lerobot
[ -x "$V/bin/python" ] || "$PY" -m venv "$V"
"$V/bin/python" -m pip install -q --no-compile -r scripts/lerobot-requirements.txt
"$V/bin/python" -m pip install -q --no-compile --no-deps lerobot==0.4.4
"$V/bin/python" -c "from lerobot.datasets.lerobot_dataset import LeRobotDataset" 2>/dev/null
echo "lerobot: $V (lerobot 0.4.4)"
