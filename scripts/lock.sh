#!/usr/bin/env bash
# Rewrites constraints.txt from what .venv holds now (after a deliberate upgrade; then
# re-measure the README's numbers on it). swingctl itself is left out; torch's +cpu local label
# is dropped (torch==X still matches the CPU wheel).
set -euo pipefail
cd "$(dirname "$0")/.."
{
  echo "# What swingctl's numbers were measured with: every package in .venv, pinned (pip freeze of"
  echo "# $(date -u +%Y-%m-%d), swingctl itself left out; torch's +cpu local label dropped, which =="
  echo "# still matches). scripts/setup.sh installs with -c constraints.txt; regenerate with"
  echo "# scripts/lock.sh after a deliberate upgrade, and re-measure the README's numbers."
  .venv/bin/python -m pip freeze | grep -v -E "^(-e |# Editable|swingctl)" | sed 's/+cpu$//'
} > constraints.txt
