"""Options that several commands share, declared once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swingctl.recording import LEVELS, Recorder, default_path

RecordingOpt = Annotated[
    Path | None, typer.Option("--recording", help="Rerun file to write (default: recordings/...)")
]
NoRecordOpt = Annotated[bool, typer.Option("--no-record", help="Write no Rerun recording")]
ConnectOpt = Annotated[
    str | None,
    typer.Option(
        "--connect",
        help="Also stream live to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy",
    ),
]
LevelOpt = Annotated[
    str, typer.Option("--record-level", help=f"What to record: {', '.join(LEVELS)}")
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the results as JSON")]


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
) -> Recorder:
    from swingctl.errors import UserError

    if level not in LEVELS:
        raise UserError(f"--record-level must be one of {', '.join(LEVELS)}, not {level!r}")
    if recording is not None and recording.exists():
        raise UserError(f"{recording}: exists; choose another --recording file (never overwritten)")
    path = None if no_record else (recording or default_path(command, name))
    return Recorder(
        command,
        path=path,
        connect=connect,
        recipe_name=recipe_name,
        recipe_text=recipe_text,
        seed=seed,
        level=level,  # type: ignore[arg-type]
    )
