"""The `swingctl` command line. Each command lives in swingctl/commands/; this file mounts them
and turns bad input (UserError, BackendError) into one line on stderr and exit code 2."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from backends.base import BackendError
from swingctl import __version__
from swingctl.commands import deploy, hw, learn, reproduce, rig, sweep, view
from swingctl.commands import dataset as dataset_command
from swingctl.console import error_line
from swingctl.errors import UserError

app = typer.Typer(
    name="swingctl",
    help="Tactile in-hand exploration and swing-up (SwingBot) on a MuJoCo rig or a real robot.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"swingctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version")
    ] = False,
) -> None:
    """Commands: collect, stage, train, eval, reproduce, swing, eval-swing, sweep, view, hw."""


rig.register(app)
learn.register(app)
deploy.register(app)
reproduce.register(app)
sweep.register(app)
view.register(app)
dataset_command.register(app)
app.add_typer(hw.app, name="hw")


def main() -> None:
    try:
        app()
    except (UserError, BackendError) as exc:
        error_line(str(exc))
        sys.exit(2)
    except KeyboardInterrupt:
        error_line("interrupted")
        sys.exit(130)
