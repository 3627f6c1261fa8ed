"""`meta.json`: what made a run folder or a report, so that it describes itself.

The command line, swingctl's version and git commit, the versions of the packages the numbers
depend on, start and end time, the host, and the recordings written. Package versions come from
the installed distributions' metadata (nothing is imported), the commit from `git` in the
source tree swingctl runs from ("not a checkout" for an installed wheel). `numerics`: what a
trained model's last bits depend on (`stages.numerics.describe`: the policy, the variables,
the CPU, and where torch is loaded its build, the kernels it dispatches to and MKL's path).
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import socket
import subprocess
import sys
from collections.abc import Iterable
from datetime import UTC, datetime
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

from stages.numerics import describe as numerics

META = "meta.json"
# the distributions whose versions the numbers depend on (name in the record: distribution)
PACKAGES = {
    "mujoco": "mujoco",
    "torch": "torch",
    "rerun": "rerun-sdk",
    "optuna": "optuna",
    "numpy": "numpy",
}
NOT_A_CHECKOUT = "not a checkout"


def now() -> str:
    """The time in ISO 8601, UTC, to the second."""
    return datetime.now(UTC).isoformat(timespec="seconds")


@cache
def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name, dist in PACKAGES.items():
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@cache
def git_commit() -> str:
    """The commit of the source tree swingctl runs from, `+dirty` when it has local changes."""
    import swingctl

    root = Path(swingctl.__file__).resolve().parents[1]  # the folder that holds swingctl/
    if not (root / ".git").exists():
        return NOT_A_CHECKOUT
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return NOT_A_CHECKOUT
    return head + ("+dirty" if dirty else "")


def command_line(argv: list[str] | None = None) -> str:
    """The command as the user typed it: `swingctl ARGS...` (whatever launched it)."""
    args = list(sys.argv if argv is None else argv)
    return shlex.join(["swingctl", *args[1:]])


def environment() -> dict[str, Any]:
    """What the numbers were made with: one dict, also embedded in manifests."""
    from swingctl import __version__

    return {
        "swingctl_version": __version__,
        "git_commit": git_commit(),
        "versions": package_versions(),
        "python": platform.python_version(),
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
    }


def make_meta(
    started: str, recordings: Iterable[Path | str | None] = (), **extra: Any
) -> dict[str, Any]:
    return {
        "command": command_line(),
        **environment(),
        "started": started,
        "ended": now(),
        "recordings": [str(p) for p in recordings if p],
        "numerics": numerics(),
        **extra,
    }


def write_meta(
    folder: Path, started: str, recordings: Iterable[Path | str | None] = (), **extra: Any
) -> Path:
    """Write FOLDER/meta.json. A meta.json another command left there is kept in `earlier`
    (eval and eval-swing both write into a report folder)."""
    path = Path(folder) / META
    meta = make_meta(started, recordings, **extra)
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError):
            old = None
        if isinstance(old, dict):
            earlier = old.pop("earlier", [])
            meta["earlier"] = [*earlier, old][-10:]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{META}.tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    tmp.replace(path)
    return path
