"""Options that several commands share, declared once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swingctl.commands.recorder import open_recorder as open_recorder
from swingctl.commands.recorder import recipe_recorder as recipe_recorder
from swingctl.record.levels import LEVEL_HELP, Level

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
    Level,
    typer.Option(
        "--record-level",
        help="What to record: " + "; ".join(f"{k}: {v}" for k, v in LEVEL_HELP.items()),
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the results as JSON")]
RecipeArg = Annotated[Path, typer.Argument(help="Recipe TOML file")]


DeviceOpt = Annotated[
    str,
    typer.Option(
        "--device",
        metavar="auto|cpu|cuda",
        help="Where torch runs: auto (CUDA when there is a GPU), cpu or cuda",
        case_sensitive=False,
    ),
]


def use_device(name: str) -> str:
    """Make `name` the device that training runs on; a bad or missing one is a UserError."""
    from swingctl.common.errors import UserError

    try:
        from stages.train import set_default_device

        return set_default_device(name.lower())
    except ValueError as exc:
        raise UserError(str(exc)) from None
