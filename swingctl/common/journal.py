"""A long evaluation's rows, appended as each finishes, so that an interrupted one resumes.

On the real rig Table III is 120 swings per method, about a minute each: hours. Each row goes
to `PATH` as one JSON line, flushed and synced before the next swing starts; `--resume` reads
them back and skips what is done. The journal is removed once the report is written."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from swingctl.common.errors import UserError

NAME = "swings.partial.jsonl"


class Journal:
    def __init__(self, report: Path, resume: bool) -> None:
        self.path = report / NAME
        self.done: dict[str, dict[str, Any]] = {}
        if self.path.exists() and not resume:
            n = len(self.path.read_text().splitlines())
            raise UserError(
                f"{report} holds an unfinished eval-swing ({n} swings done): "
                "--resume continues it, or give another --out"
            )
        if resume and self.path.exists():
            for line in self.path.read_text().splitlines():
                if line.strip():  # a line cut by the interruption is not a row
                    try:
                        row = json.loads(line)
                    except json.JSONDecodeError:
                        continue
                    self.done[row["key"]] = row

    def get(self, key: str) -> dict[str, Any] | None:
        return self.done.get(key)

    def add(self, row: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.done[row["key"]] = row

    def finish(self) -> None:
        self.path.unlink(missing_ok=True)
