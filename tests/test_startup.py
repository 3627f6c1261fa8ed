"""`swingctl --help` starts light: none of the heavy packages is imported for it (its time is
measured by benchmarks/bench_startup.py, not by a timed test)."""

from __future__ import annotations

import subprocess
import sys

HEAVY = (
    "numpy",
    "numba",
    "torch",
    "mujoco",
    "rerun",
    "optuna",
    "cv2",
    "pyarrow",
    "pandas",
    "matplotlib",
)
PROBE = """
import sys
from swingctl.cli import main
try:
    main({args!r})
except SystemExit:
    pass
heavy = [m for m in {heavy!r} if m in sys.modules]
print("HEAVY:" + ",".join(heavy), file=sys.stderr)
"""


def _heavy_after(args: list[str]) -> tuple[list[str], str]:
    r = subprocess.run(
        [sys.executable, "-c", PROBE.format(args=args, heavy=HEAVY)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("HEAVY:")][-1]
    return [m for m in line.removeprefix("HEAVY:").split(",") if m], r.stdout


def test_help_imports_nothing_heavy() -> None:
    for args in (["--help"], ["collect", "--help"], ["train", "--help"], ["sweep", "--help"]):
        heavy, out = _heavy_after(args)
        assert heavy == [], (args, heavy)
        assert "Usage:" in out
    heavy, out = _heavy_after(["--help"])
    assert " hw " in out and " objects " in out  # hw listed without importing it


def test_hw_is_mounted_for_real_when_asked_for() -> None:
    _, out = _heavy_after(["hw", "--help"])
    assert "check" in out and "track" in out
