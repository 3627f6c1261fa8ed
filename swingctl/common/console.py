"""Output shared by every command: rich on stdout, errors as one line on stderr, --json."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

out = Console()
err = Console(stderr=True)


def error_line(message: str) -> None:
    """The one line a user sees for bad input (no traceback, no colour codes in pipes)."""
    sys.stderr.write(f"swingctl: error: {message}\n")
    sys.stderr.flush()


def print_json(payload: Any) -> None:
    sys.stdout.write(json.dumps(payload, indent=2, default=float) + "\n")


def summary_table(title: str, rows: Mapping[str, Any]) -> Table:
    table = Table(title=title, show_header=False, title_justify="left")
    table.add_column("", style="bold")
    table.add_column("")
    for k, v in rows.items():
        table.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    return table


@contextmanager
def progress(enabled: bool = True) -> Iterator[Progress]:
    """A progress view on stderr (so that --json stdout stays clean), on a terminal."""
    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err,
        # only on a terminal: a log or a pipe gets the closing summary, not bar frames
        disable=not enabled or not err.is_terminal,
        transient=False,
    )
    with bar:
        try:
            yield bar
        except BaseException:
            bar.live.transient = True  # an error leaves its one line, not a half-done bar
            raise
