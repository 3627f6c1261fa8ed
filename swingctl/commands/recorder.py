"""The recorder of a command: its recording options (--recording, --no-record, --connect,
--record-level) checked, then a file, a live stream, both, or neither. Rerun is imported
when a recorder is opened, not with this module: `swingctl --help` stays light."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from swingctl.common.errors import UserError
from swingctl.record.levels import LEVELS, Level, level_named

if TYPE_CHECKING:
    from swingctl.config.recipe import Recipe
    from swingctl.record.recording import Recorder

VIEWER_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")


def checked_level(
    level: str, recording: Path | None, no_record: bool, connect: str | None
) -> Level:
    """The recording level named `level`, once the options agree; else a UserError."""
    rec_level = level_named(level)
    if rec_level is None:
        raise UserError(f"--record-level must be one of {', '.join(LEVELS)}, not {level!r}")
    if recording is not None and no_record:
        raise UserError("--recording and --no-record contradict each other")
    if recording is not None and recording.exists():
        raise UserError(f"{recording}: exists; choose another --recording file (never overwritten)")
    if connect is not None and not connect.startswith(VIEWER_SCHEMES):
        raise UserError(
            f"--connect {connect!r}: expected a viewer URL like rerun+http://127.0.0.1:9876/proxy"
        )
    return rec_level


def open_recorder(
    command: str,
    name: str,
    *,
    recording: Path | None,
    no_record: bool,
    connect: str | None,
    recipe_name: str = "",
    recipe_text: str = "",
    seed: int | None = None,
    level: str = "frames",
    backend: str = "sim",
) -> Recorder:
    """The command's recorder: a file unless --no-record, a live stream with --connect
    (both at once if both are given); `sim_time` on the sim, `hw_time` on the robot."""
    from swingctl.record.recording import Recorder, default_path

    rec_level = checked_level(level, recording, no_record, connect)
    path = None if no_record else (recording or default_path(command, name))
    try:
        return Recorder(
            command,
            path=path,
            connect=connect,
            recipe_name=recipe_name,
            recipe_text=recipe_text,
            seed=seed,
            level=rec_level,
            time_name="hw_time" if backend == "hardware" else "sim_time",
        )
    except RuntimeError as exc:  # the SDK's refusal of a URL or a file
        raise UserError(f"cannot record: {exc}") from None


def recipe_recorder(
    command: str,
    r: Recipe,
    recipe: Path,
    recording: Path | None,
    no_record: bool,
    connect: str | None,
    *,
    name: str | None = None,
    seed: int | None = None,
    level: str = "frames",
    backend: str = "sim",
) -> Recorder:
    """`open_recorder` for a command run from the recipe file `recipe` (loaded as `r`): the
    recording carries the recipe's name and text; `name` (of the file) and `seed` default to
    the recipe's."""
    return open_recorder(
        command,
        r.name if name is None else name,
        recording=recording,
        no_record=no_record,
        connect=connect,
        recipe_name=r.name,
        recipe_text=recipe.read_text(),
        seed=r.seed if seed is None else seed,
        level=level,
        backend=backend,
    )
