"""The recording levels (`--record-level`), apart from swingctl.record.recording so that the command
line can show them without importing rerun."""

from __future__ import annotations

from typing import Literal

Level = Literal["summary", "frames", "full"]
LEVELS: tuple[Level, ...] = ("summary", "frames", "full")
LEVEL_HELP = {
    "summary": "per trial: stage marks, the tilt fields, outcome, width, final angle",
    "frames": "summary + every tactile field and the robot/object series of each stage",
    "full": "frames + the 3D rig scene and the tactile frame images (costs time and space)",
}


def level_named(name: str) -> Level | None:
    """`name` as a recording level; None where it is not one."""
    return next((level for level in LEVELS if level == name), None)
