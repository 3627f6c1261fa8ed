"""`swingctl view PATH`: open a recording in the Rerun viewer (native, or `--web` in a browser).

PATH is a .rrd recording, a folder of recordings (reproduce's recordings/: every .rrd in it,
in one viewer), or a dataset folder: then its trials are first written as a recording
(swingctl/view/replay.py; `--save FILE` writes it and opens nothing).
A file that is not a Rerun recording is refused (its magic bytes), not served forever.

Starting, watching and stopping the viewer: swingctl/view/viewer.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer
from rich.markup import escape

from swingctl.common import console
from swingctl.common.errors import UserError
from swingctl.view import viewer


def register(app: typer.Typer) -> None:
    app.command("view")(view_command)


WebOpt = Annotated[
    bool, typer.Option("--web", help="Serve the web viewer on 127.0.0.1 and print its URL")
]
WebPortOpt = Annotated[int, typer.Option(help="--web: HTTP port (0: any free one)")]
GrpcPortOpt = Annotated[int, typer.Option(help="--web: gRPC port (0: any free one)")]
SaveOpt = Annotated[
    Path | None,
    typer.Option(
        "--save", help="A dataset folder: write its recording to this file and open nothing"
    ),
]
DatasetLevelOpt = Annotated[
    Literal["summary", "frames"],
    typer.Option(help="A dataset folder: summary (tilt fields) or frames (+ shake frames)"),
]


def view_command(
    path: Annotated[
        Path, typer.Argument(help="A .rrd recording, a folder of recordings, or a dataset folder")
    ],
    web: WebOpt = False,
    web_port: WebPortOpt = 0,
    grpc_port: GrpcPortOpt = 0,
    save: SaveOpt = None,
    level: DatasetLevelOpt = "frames",
) -> None:
    """Open a recording, a folder of recordings (or a dataset's trials) in the Rerun viewer;
    `--web` serves it to a browser instead."""
    shown = path
    paths = viewer.recordings_in(path) if path.is_dir() else [path]
    if path.is_dir() and not paths:
        path, trials = viewer.dataset_recording(path, save, level)
        # unwrapped: a path split over two lines cannot be pasted
        console.err.print(escape(f"recording of {trials} trials written to {path}"), soft_wrap=True)
        paths = [path]
        if save is not None:
            return
    elif save is not None:
        raise UserError(f"--save: {path} is not a dataset folder")
    for p in paths:
        viewer.check_recording(p)
    viewer.guard_children()
    if web:
        proc, url = viewer.start_web(paths, web_port=web_port, grpc_port=grpc_port)
        # the URL alone on stdout, flushed: scripts (and the tests) read it from there
        print(url, flush=True)
        console.err.print("serving the web viewer; stop with Ctrl-C")
        raise typer.Exit(viewer.wait(proc))
    viewer.open_native(paths, shown)
