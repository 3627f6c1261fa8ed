"""`swingctl hw`: look at the real rig without running an experiment.

`hw check` pings every servo of the ReactorX-150 and shows what it found (and what is
missing), and times the bus and a control loop; `hw park` folds the arm to its sleep pose
and turns torque off; `hw torque-off --yes` lets go at once; `hw reboot` clears hardware
errors; `hw calibrate` records the robot's calibration (its zero checked at
tick 2048, the joints' range of motion, the gripper's points);
`hw track` runs the GelSight marker tracker over a video and saves the field.
Bad input ends in one line on stderr and exit code 2 (a rig fault found by check: 1).
The whole procedure, from unpacking to Table III: docs/hardware.md.
"""

from __future__ import annotations

import contextlib
import json
import select
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from backends.base import BackendError
from backends.hardware import control_table as ct
from backends.hardware.calibration import ARM_JOINTS, GRIPPER
from swingctl.common.errors import UserError
from swingctl.hw.check import BusScan, scan

PortOpt = Annotated[str, typer.Option(help="serial device of the U2D2, e.g. /dev/ttyUSB0")]
BaudOpt = Annotated[int, typer.Option(help="bus rate, bps")]
LatencyOpt = Annotated[
    float | None, typer.Option(help="adapter latency timer (default: read it, else 16)")
]
RetriesOpt = Annotated[int, typer.Option(help="a failed bus transaction is retried this often")]
NewtonPerAmpOpt = Annotated[
    float, typer.Option(help="pad force per ampere, measured with a force gauge")
]
CurrentLimitOpt = Annotated[float, typer.Option(help="the most the gripper may ever draw, A")]
ForceOpt = Annotated[bool, typer.Option("--force", help="replace an existing --out")]
VideoArg = Annotated[Path, typer.Argument(help="GelSight video (the first frame: no contact)")]
FieldOutOpt = Annotated[Path, typer.Option(help="where to write the (frames, R, C, 2) field, .npy")]
GridOpt = Annotated[str, typer.Option(help="the sensor's marker grid, ROWSxCOLS")]
DotOpt = Annotated[float, typer.Option(help="marker diameter, px")]
ModelGridOpt = Annotated[bool, typer.Option(help="resample to the model's 12 x 14 grid")]
PixelsOpt = Annotated[bool, typer.Option(help="displacements in px, not in pitches")]
CalOutOpt = Annotated[Path, typer.Option(help="the calibration JSON to write (atomically)")]


app = typer.Typer(
    help="The real rig: check the servo bus, calibrate the arm, track GelSight videos.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def _fail(message: str, code: int = 2) -> typer.Exit:
    """Print one line on stderr; the caller raises the returned Exit."""
    print(f"swingctl: error: {message}", file=sys.stderr)
    return typer.Exit(code)


@contextlib.contextmanager
def _failing() -> Iterator[None]:
    """Bad input or a bus fault: one line on stderr and exit code 2."""
    try:
        yield
    except (UserError, BackendError) as exc:
        raise _fail(str(exc)) from None


@app.command()
def check(
    port: PortOpt,
    baud: BaudOpt = 1_000_000,
    latency_ms: LatencyOpt = None,
    servos: Annotated[
        str, typer.Option(help='the arm expected: "paper" (six XM430-W350) or "stock"')
    ] = "paper",
    loop_samples: Annotated[
        int, typer.Option(help="samples of the timed 100 Hz control loop (0: none)")
    ] = 100,
    retries: RetriesOpt = 3,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON instead of a table")] = False,
) -> None:
    """Ping servos 1-6 and show ID, name, model, firmware, position, temperature, voltage,
    return delay and drive mode; time the bus and a 100 Hz control loop (nothing moves)."""
    with _failing():
        bus = scan(port, baud, latency_ms, servos, loop_samples, retries)
    if as_json:
        print(json.dumps(bus.as_dict(), indent=2))
    else:
        console = Console()
        console.print(_servo_table(bus))
        if bus.timing:
            console.print(_timing_table(bus))
    # one line per problem, then a non-zero exit: a script sees the rig is not ready
    problems = bus.problems()
    for line in problems:
        print(line, file=sys.stderr)
    if any(line.startswith("error:") for line in problems):
        raise typer.Exit(1)


def _timing_table(bus: BusScan) -> Table:
    t = bus.timing
    table = Table(
        title=f"timing on {bus.port} (latency timer {bus.latency_ms:g} ms), nothing moved"
    )
    for col in ("", "median ms", "p99 ms"):
        table.add_column(col, justify="left" if not col else "right")
    rows = (
        ("round trip (one read)", t["round_trip"]),
        (f"control loop period at {t['rate_hz']:g} Hz", t["loop_period"]),
        ("loop's write + sync read", t["loop_transactions"]),
    )
    for name, st in rows:
        table.add_row(name, f"{st['median_ms']:.2f}", f"{st['p99_ms']:.2f}")
    return table


def _servo_table(bus: BusScan) -> Table:
    table = Table(title=f"servos on {bus.port} at {bus.baud} bps")
    for col in ("ID", "name", "model", "firmware", "position", "temp °C", "voltage V",
                "return delay µs", "drive mode", "error status"):  # fmt: skip
        table.add_column(col, justify="right" if col in ("ID", "position") else "left")
    for s in bus.found:
        ok = s.model_number == bus.expected[s.dxl_id]
        model = s.model if ok else f"[red]{s.model}[/red]"
        err = s.error_text if not s.hardware_error else f"[red]{s.error_text}[/red]"
        table.add_row(
            str(s.dxl_id),
            s.name,
            model,
            str(s.firmware),
            str(s.position),
            str(s.temperature_c),
            f"{s.voltage_v:.1f}",
            f"{s.return_delay_us:g}",
            f"{s.drive_mode}{' (reverse)' if s.drive_mode & ct.DRIVE_REVERSE else ''}",
            err,
        )
    for i in bus.missing:
        table.add_row(str(i), bus.ids[i], "[red]missing[/red]", "", "", "", "", "", "", "")
    return table


@app.command()
def track(
    video: VideoArg,
    out: FieldOutOpt,
    grid: GridOpt = "8x10",
    dot_diameter: DotOpt = 11.0,
    model_grid: ModelGridOpt = False,
    pixels: PixelsOpt = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
) -> None:
    """Track the markers through VIDEO and save their displacement from the first frame."""
    from swingctl.hw.track import track_video

    progress = Progress(
        TextColumn("tracking"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    with _failing():
        summary = track_video(
            video, out, grid=grid, dot_diameter=dot_diameter, model_grid=model_grid,
            pixels=pixels, progress=progress,
        )  # fmt: skip
    _show(summary, as_json, lambda s: _summary_table(f"tracked {video.name}", s))


def _show(summary: dict[str, Any], as_json: bool, table: Callable[[dict], Table]) -> None:
    """The summary as JSON on stdout, or as its table."""
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        Console().print(table(summary))


def _summary_table(title: str, summary: dict[str, Any]) -> Table:
    table = Table(title=title)
    table.add_column("")
    table.add_column("value", justify="right")
    for k, v in summary.items():
        table.add_row(k, str(v))
    return table


@app.command()
def calibrate(
    port: PortOpt,
    out: CalOutOpt,
    baud: BaudOpt = 1_000_000,
    latency_ms: LatencyOpt = None,
    newton_per_amp: NewtonPerAmpOpt = 20.0,
    current_limit_a: CurrentLimitOpt = 1.0,
    force: ForceOpt = False,
    servos: Annotated[
        str, typer.Option(help='the arm: "paper" (six XM430-W350) or "stock" (XL430 on IDs 4-6)')
    ] = "paper",
    retries: RetriesOpt = 3,
    as_json: Annotated[bool, typer.Option("--json", help="print the result as JSON")] = False,
) -> None:
    """Torque off and Drive Modes set, then: the arm held in its home pose (checked against
    tick 2048, Enter), each joint moved to its stops (Enter), the gripper closed and opened on
    two gauge blocks (their widths); writes the limits and gripper map to OUT.

    Prompts go to stdout and answers come from stdin, so a script can answer them.
    """
    from swingctl.hw import calibrate as hw_calibrate

    with _failing():
        summary = hw_calibrate.calibrate(
            port, out, baud=baud, latency_ms=latency_ms, newton_per_amp=newton_per_amp,
            current_limit_a=current_limit_a, force=force, ask=_answer,
            sample_until=_sample_until_enter, servos=servos, retries=retries,
        )  # fmt: skip
    _show(summary, as_json, _calibration_table)


def _answer(prompt: str) -> str:
    """One line from the operator (stdin: a terminal, or a script in tests)."""
    print(prompt, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise UserError("calibration aborted: no answer on stdin (nothing was written)")
    return line.strip()


def _sample_until_enter(prompt: str, sample: Callable[[], None]) -> None:
    """Print `prompt`, then call `sample` (the positions) until a line comes on stdin."""
    print(prompt, flush=True)
    while True:
        sample()
        ready, _, _ = select.select([sys.stdin], [], [], 0.02)
        if ready:
            if not sys.stdin.readline():
                raise UserError("calibration aborted: no answer on stdin (nothing was written)")
            sample()  # where the joints are as Enter is pressed
            return


def _calibration_table(summary: dict[str, Any]) -> Table:
    g = summary["gripper"]
    table = Table(title=f"calibration written to {summary['out']}")
    for col in ("joint", "offset tick", "min deg", "max deg"):
        table.add_column(col)
    for n in ARM_JOINTS:
        lo, hi = summary["limits_deg"][n]
        table.add_row(n, str(summary["offsets"][n]), f"{lo:.1f}", f"{hi:.1f}")
    table.add_row(
        GRIPPER,
        f"{g['closed_tick']}-{g['open_tick']}",
        f"{g['closed_mm']:g} mm",
        f"{g['open_mm']:g} mm",
    )
    return table


ServosOpt = Annotated[
    str, typer.Option(help='the arm: "paper" (six XM430-W350) or "stock" (XL430 on IDs 4-6)')
]
CalibrationOpt = Annotated[
    Path | None, typer.Option(help="the robot's calibration JSON (default: Interbotix's)")
]


@app.command()
def park(
    port: PortOpt,
    baud: BaudOpt = 1_000_000,
    latency_ms: LatencyOpt = None,
    servos: ServosOpt = "paper",
    calibration: CalibrationOpt = None,
    retries: RetriesOpt = 3,
) -> None:
    """Hold torque, fold the arm slowly to its sleep pose, then turn torque off.

    What every stop does before torque off; run it whenever the arm is left up (a killed
    process leaves the servos holding). A joint that cannot arrive leaves every joint holding
    where it is (exit 2, naming it); a faulted shoulder or elbow too. Ctrl-C, SIGTERM and
    SIGHUP while it moves are held back until it is down.
    """
    from swingctl.hw.stop import park_arm

    with _failing():
        print(park_arm(port, baud, latency_ms, servos, calibration, retries))


@app.command("torque-off")
def torque_off(
    port: PortOpt,
    baud: BaudOpt = 1_000_000,
    latency_ms: LatencyOpt = None,
    retries: RetriesOpt = 3,
    yes: Annotated[
        bool, typer.Option("--yes", help="I know the arm falls where it is: I support it")
    ] = False,
) -> None:
    """Torque off on every servo at once, where it is: a raised arm falls. Refused without
    --yes; `hw park` folds the arm first instead."""
    from swingctl.hw.stop import torque_off as off

    with _failing():
        print(off(port, baud, latency_ms, retries, yes))


@app.command()
def reboot(
    port: PortOpt,
    baud: BaudOpt = 1_000_000,
    latency_ms: LatencyOpt = None,
    servos: ServosOpt = "paper",
    retries: RetriesOpt = 3,
    as_json: Annotated[bool, typer.Option("--json", help="print the result as JSON")] = False,
) -> None:
    """Clear the hardware errors (overload, overheating...) of the servos that report one, with
    the Reboot instruction; refused for a faulted servo that still holds torque."""
    from swingctl.hw.stop import reboot as reboot_servos

    with _failing():
        summary = reboot_servos(port, baud, latency_ms, retries, servos)
    _show(summary, as_json, lambda s: _summary_table(f"reboot on {port}", s))
    if summary["still_faulted"]:
        raise typer.Exit(1)
