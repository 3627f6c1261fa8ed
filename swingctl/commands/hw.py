"""`swingctl hw`: look at the real rig without running an experiment.

`hw check` pings every servo of the ReactorX-150 and shows what it found (and what is
missing); `hw track` runs the GelSight marker tracker over a video and saves the field.
Bad input ends in one line on stderr and exit code 2 (a rig fault found by check: 1).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from backends.base import BackendError
from backends.hardware import control_table as ct
from backends.hardware.bus import DynamixelBus
from backends.hardware.calibration import JOINT_IDS
from backends.hardware.gelsight import CameraError, open_capture
from backends.hardware.tracker import MarkerTracker, TrackerError, parse_grid, to_model_grid

app = typer.Typer(
    help="The real rig: check the servo bus, track GelSight videos.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def _fail(message: str, code: int = 2) -> typer.Exit:
    """Print one line on stderr; the caller raises the returned Exit."""
    print(f"error: {message}", file=sys.stderr)
    return typer.Exit(code)


@app.command()
def check(
    port: Annotated[str, typer.Option(help="serial device of the U2D2, e.g. /dev/ttyUSB0")],
    baud: Annotated[int, typer.Option(help="bus rate, bps")] = 1_000_000,
    latency_ms: Annotated[
        float | None, typer.Option(help="adapter latency timer (default: read it, else 16)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON instead of a table")] = False,
) -> None:
    """Ping servos 1-6 and show ID, name, model, firmware, position, temperature, voltage."""
    bus = DynamixelBus(port, JOINT_IDS, baud, latency_ms)
    try:
        bus.open()
        found, missing = bus.identify()
        silence = bus.explain_silence() if not found else None
    except BackendError as exc:
        raise _fail(str(exc)) from None
    finally:
        bus.close(torque_off=False)  # check only looks: it leaves torque as it found it
    if silence:
        raise _fail(silence)
    foreign = [s for s in found if s.model_number != ct.XM430_W350]
    faulty = [s for s in found if s.hardware_error]
    if as_json:
        print(
            json.dumps(
                {
                    "port": port,
                    "baud": baud,
                    "servos": [
                        {
                            "id": s.dxl_id,
                            "name": s.name,
                            "model": s.model,
                            "model_number": s.model_number,
                            "firmware": s.firmware,
                            "position": s.position,
                            "temperature_c": s.temperature_c,
                            "voltage_v": round(s.voltage_v, 1),
                            "hardware_error": s.hardware_error,
                            "error": s.error_text,
                        }
                        for s in found
                    ],
                    "missing": [{"id": i, "name": bus.ids[i]} for i in missing],
                },
                indent=2,
            )
        )
    else:
        console = Console()
        table = Table(title=f"servos on {port} at {baud} bps")
        for col in (
            "ID",
            "name",
            "model",
            "firmware",
            "position",
            "temp °C",
            "voltage V",
            "error status",
        ):
            table.add_column(col, justify="right" if col in ("ID", "position") else "left")
        for s in found:
            model = s.model if s.model_number == ct.XM430_W350 else f"[red]{s.model}[/red]"
            err = s.error_text if not s.hardware_error else f"[red]{s.error_text}[/red]"
            table.add_row(
                str(s.dxl_id),
                s.name,
                model,
                str(s.firmware),
                str(s.position),
                str(s.temperature_c),
                f"{s.voltage_v:.1f}",
                err,
            )
        for i in missing:
            table.add_row(str(i), bus.ids[i], "[red]missing[/red]", "", "", "", "", "")
        console.print(table)
    # one line per problem, then a non-zero exit: a script sees the rig is not ready
    for i in missing:
        print(
            f"error: servo ID {i} ({bus.ids[i]}) did not answer on {port} at {baud} bps",
            file=sys.stderr,
        )
    for s in foreign:
        print(
            f"error: servo ID {s.dxl_id} ({s.name}) on {port} is a {s.model}, expected "
            f"XM430-W350 ({ct.XM430_W350})",
            file=sys.stderr,
        )
    for s in faulty:
        print(
            f"error: servo ID {s.dxl_id} ({s.name}) on {port} reports a hardware error: "
            f"{s.error_text}",
            file=sys.stderr,
        )
    if missing or foreign or faulty:
        raise typer.Exit(1)


@app.command()
def track(
    video: Annotated[Path, typer.Argument(help="GelSight video (the first frame: no contact)")],
    out: Annotated[Path, typer.Option(help="where to write the (frames, R, C, 2) field, .npy")],
    grid: Annotated[str, typer.Option(help="the sensor's marker grid, ROWSxCOLS")] = "8x10",
    dot_diameter: Annotated[float, typer.Option(help="marker diameter, px")] = 11.0,
    model_grid: Annotated[bool, typer.Option(help="resample to the model's 12 x 14 grid")] = False,
    pixels: Annotated[bool, typer.Option(help="displacements in px, not in pitches")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
) -> None:
    """Track the markers through VIDEO and save their displacement from the first frame."""
    try:
        rows, cols = parse_grid(grid)
    except TrackerError as exc:
        raise _fail(str(exc)) from None
    if out.suffix != ".npy":
        raise _fail(f"--out {out} must end in .npy")
    try:
        capture, _ = open_capture(str(video))
    except CameraError as exc:
        raise _fail(str(exc)) from None
    total = int(capture.get(7)) or None  # CAP_PROP_FRAME_COUNT
    tracker = MarkerTracker(rows, cols, dot_diameter_px=dot_diameter)
    fields, valid_counts, jumps = [], [], []
    prev = None
    progress = Progress(
        TextColumn("tracking"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    try:
        with progress:
            task = progress.add_task("track", total=total)
            while True:
                ok, frame = capture.read()
                if not ok:
                    break
                positions = tracker.update(frame)
                if prev is not None:
                    jumps.append(float(np.linalg.norm(positions - prev, axis=-1).max()))
                prev = positions
                disp = tracker.displacement_px()
                if not pixels:
                    disp = disp / tracker.pitch
                fields.append(to_model_grid(disp) if model_grid else disp.astype(np.float32))
                assert tracker.valid is not None
                valid_counts.append(int(tracker.valid.sum()))
                progress.advance(task)
    except TrackerError as exc:
        raise _fail(f"{video}: {exc}") from None
    finally:
        capture.release()
    if not fields:
        raise _fail(f"video {video} has no readable frames")
    field = np.stack(fields)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, field)
    summary = {
        "video": str(video),
        "out": str(out),
        "frames": len(fields),
        "grid": [rows, cols],
        "shape": list(field.shape),
        "pitch_px": round(tracker.pitch, 2),
        "markers_found_min": min(valid_counts),
        "markers": rows * cols,
        "max_jump_px": round(max(jumps, default=0.0), 2),
        "max_displacement": round(float(np.abs(field).max()), 3),
        "units": "px" if pixels else "pitch",
    }
    if as_json:
        print(json.dumps(summary, indent=2))
        return
    table = Table(title=f"tracked {video.name}")
    table.add_column("")
    table.add_column("value", justify="right")
    for k, v in summary.items():
        table.add_row(k, str(v))
    Console().print(table)
