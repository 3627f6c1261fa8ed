"""The `swingctl` command line. Each command lives in swingctl/commands/; this file mounts them
and turns bad input (UserError, BackendError, and typer's own usage errors: a missing argument,
a bad value, an unknown option) into one line on stderr and exit code 2.

Start-up stays light (`swingctl --help` in well under a second): the command modules import
their heavy dependencies (numpy, torch, mujoco, rerun, optuna) where they are used."""

from __future__ import annotations

import sys
from typing import Annotated, Any

import typer
from typer._click.exceptions import ClickException, NoArgsIsHelpError, UsageError
from typer.core import TyperOption

from swingctl import __version__
from swingctl.commands import dataset as dataset_command
from swingctl.commands import learn, objects, reproduce, rig, sweep, swing, sysid, view
from swingctl.common.console import error_line
from swingctl.common.errors import UserError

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
    """Commands: objects, collect, stage, train, eval, reproduce, swing, eval-swing, sweep, view,
    hw."""


rig.register(app)
learn.register(app)
swing.register(app)
reproduce.register(app)
objects.register(app)
sweep.register(app)
sysid.register(app)
view.register(app)
dataset_command.register(app)

# `hw` brings numpy, OpenCV and dynamixel-sdk (a fifth of a second): mounted for real only when
# the command line asks for it; otherwise a stand-in with the same help lists it.
HW_HELP = "The real rig: the servo bus, calibration, parking, GelSight marker tracking."


def _mount_hw(argv: list[str]) -> None:
    app.registered_groups = [g for g in app.registered_groups if g.name != "hw"]
    if argv[:1] == ["hw"]:
        from swingctl.commands import hw

        app.add_typer(hw.app, name="hw")
    else:
        app.add_typer(typer.Typer(help=HW_HELP), name="hw")


def _flag_type(self: TyperOption, ctx: Any) -> str | None:
    """No `<bool>` beside a flag in help: a flag takes no value."""
    return None if self.is_flag else _value_type(self, ctx)


_value_type = TyperOption.display_type_rich
TyperOption.display_type_rich = _flag_type  # type: ignore[method-assign]


def usage_error_line(exc: UsageError) -> str:
    """typer's usage error as the one line every other error is: where, what, and the help."""
    where = exc.ctx.command_path if exc.ctx is not None else "swingctl"
    message = " ".join(exc.format_message().replace("Value error, ", "").split())
    return f"{message} (see '{where} --help')"


def _caused_by_ctrl_c(exc: BaseException) -> bool:
    """Ctrl-C inside a compiled callback comes out wrapped: numba's cache loader, interrupted,
    raises SystemError from the KeyboardInterrupt (the sim's gel contact on its first call)."""
    if isinstance(exc, SystemExit):  # a command's own exit, Ctrl-C's included, stands
        return False
    seen: set[int] = set()
    cause = _cause(exc)
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return True
        seen.add(id(cause))
        cause = _cause(cause)
    return False


def _cause(exc: BaseException) -> BaseException | None:
    """What `exc` was raised from, or during (unless `raise ... from None` hid it)."""
    return exc.__cause__ or (None if exc.__suppress_context__ else exc.__context__)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    _mount_hw(argv)
    try:
        code = app(args=argv, standalone_mode=False)
    except NoArgsIsHelpError as exc:  # `swingctl` or a group alone: its help, as before
        exc.show()
        sys.exit(exc.exit_code)
    except UsageError as exc:
        error_line(usage_error_line(exc))
        sys.exit(2)
    except ClickException as exc:
        error_line(" ".join(exc.format_message().split()))
        sys.exit(exc.exit_code)
    except UserError as exc:
        error_line(str(exc))
        sys.exit(2)
    except KeyboardInterrupt:
        error_line("interrupted")
        sys.exit(130)
    except typer.Abort:
        error_line("aborted")
        sys.exit(1)
    except RuntimeError as exc:
        from backends.base import BackendError  # numpy: imported only when it is needed

        if not isinstance(exc, BackendError):
            raise
        error_line(str(exc))
        sys.exit(2)
    except BaseException as exc:
        if _caused_by_ctrl_c(exc):
            error_line("interrupted")
            sys.exit(130)
        # SIGTERM or SIGHUP while the arm was driven (the hardware backend's StopSignal): it
        # has parked; the exit code is the shell's for that signal
        signum = getattr(exc, "signum", None)
        if signum is None:
            raise
        error_line(f"stopped by {exc}")
        sys.exit(128 + signum)
    sys.exit(code if isinstance(code, int) else 0)
