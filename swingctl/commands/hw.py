"""`swingctl hw`: look at the real rig without running an experiment.

`hw check` pings every servo of the ReactorX-150 and shows what it found (and what is
missing); `hw calibrate` records the robot's calibration (home offsets, gripper points);
`hw track` runs the GelSight marker tracker over a video and saves the field.
Bad input ends in one line on stderr and exit code 2 (a rig fault found by check: 1).
The whole procedure, from unpacking to Table III: docs/hardware.md.
"""

from __future__ import annotations

import json
import math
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
from backends.hardware.calibration import (
    ARM_JOINTS,
    GRIPPER,
    JOINT_IDS,
    SPEC_GRIPPER_WIDTH_M,
    Calibration,
    CalibrationError,
    GripperCalibration,
)
from backends.hardware.gelsight import CameraError, open_capture
from backends.hardware.tracker import MarkerTracker, TrackerError, parse_grid, to_model_grid

app = typer.Typer(
    help="The real rig: check the servo bus, calibrate the arm, track GelSight videos.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def _fail(message: str, code: int = 2) -> typer.Exit:
    """Print one line on stderr; the caller raises the returned Exit."""
    print(f"swingctl: error: {message}", file=sys.stderr)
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


def _answer(prompt: str) -> str:
    """One line from the operator (stdin: a terminal, or a script in tests)."""
    print(prompt, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise _fail("calibration aborted: no answer on stdin (nothing was written)")
    return line.strip()


def _width_mm(prompt: str, default_mm: float) -> float:
    text = _answer(f"{prompt} [{default_mm:g}]:")
    if not text:
        return default_mm
    try:
        value = float(text)
    except ValueError:
        raise _fail(f"{text!r} is not a width in mm (nothing was written)") from None
    lo, hi = (w * 1000 for w in SPEC_GRIPPER_WIDTH_M)
    if not lo <= value <= hi:
        raise _fail(f"width {value:g} mm is outside the RX150's {lo:g}-{hi:g} mm")
    return value


def _tick_limits(cal: Calibration, ticks: dict[str, int]) -> Calibration:
    """Offsets at the home pose; each joint's limits narrowed to what its servo can reach
    (ticks 0-4095 around the new offset), never wider than the RX150's."""
    from dataclasses import replace

    joints = {}
    for name in ARM_JOINTS:
        c = replace(cal.joint(name), offset_tick=int(ticks[name]))
        ends = sorted((c.to_rad(0), c.to_rad(ct.TICKS_PER_REV - 1)))
        joints[name] = replace(c, min_rad=max(c.min_rad, ends[0]), max_rad=min(c.max_rad, ends[1]))
    return replace(cal, joints=joints)


XM430_MAX_CURRENT_A = 1193 * ct.AMP_PER_CURRENT_UNIT  # the Current Limit register's maximum


@app.command()
def calibrate(
    port: Annotated[str, typer.Option(help="serial device of the U2D2, e.g. /dev/ttyUSB0")],
    out: Annotated[Path, typer.Option(help="the calibration JSON to write (atomically)")],
    baud: Annotated[int, typer.Option(help="bus rate, bps")] = 1_000_000,
    latency_ms: Annotated[
        float | None, typer.Option(help="adapter latency timer (default: read it, else 16)")
    ] = None,
    newton_per_amp: Annotated[
        float, typer.Option(help="pad force per ampere, measured with a force gauge")
    ] = 20.0,
    current_limit_a: Annotated[
        float, typer.Option(help="the most the gripper may ever draw, A")
    ] = 1.0,
    force: Annotated[bool, typer.Option("--force", help="replace an existing --out")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the result as JSON")] = False,
) -> None:
    """Torque off, then: the arm held in its home pose (Enter), the gripper closed and opened
    on two gauge blocks (their widths); writes the offsets, limits and gripper map to OUT.

    Prompts go to stdout and answers come from stdin, so a script can answer them.
    """
    if out.suffix != ".json":
        raise _fail(f"--out {out} must end in .json")
    if out.exists() and not force:
        raise _fail(f"{out}: exists; pass --force to replace this calibration")
    if not 0 < current_limit_a <= XM430_MAX_CURRENT_A + 1e-9:
        raise _fail(
            f"--current-limit-a {current_limit_a:g} is outside 0-{XM430_MAX_CURRENT_A:.2f} A "
            "(the XM430-W350's)"
        )
    bus = DynamixelBus(port, JOINT_IDS, baud, latency_ms)
    try:
        bus.open()
        bus.require_all()
        bus.set_torque(JOINT_IDS.values(), False)

        def read_ticks() -> dict[str, int]:
            rows = bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
            return {bus.ids[i]: ct.to_signed(r[ct.PRESENT_POSITION], 4) for i, r in rows.items()}

        _answer(
            "1/3 Torque is off. Hold the arm in its home pose (upper arm straight up, forearm "
            "and gripper level, waist and wrist centred) and press Enter."
        )
        home = read_ticks()
        closed_mm = _width_mm(
            "2/3 Close the gripper on the narrow gauge block between the pads; its width, mm",
            SPEC_GRIPPER_WIDTH_M[0] * 1000,
        )
        closed_tick = read_ticks()[GRIPPER]
        open_mm = _width_mm(
            "3/3 Open the gripper on the wide gauge block between the pads; its width, mm",
            SPEC_GRIPPER_WIDTH_M[1] * 1000,
        )
        open_tick = read_ticks()[GRIPPER]
    except BackendError as exc:
        raise _fail(str(exc)) from None
    finally:
        bus.close(torque_off=True)
    if abs(open_tick - closed_tick) < 20:
        raise _fail(
            f"the gripper did not move between the gauge blocks (ticks {closed_tick} and "
            f"{open_tick}); nothing was written"
        )
    try:
        joints = _tick_limits(Calibration(), home).joints
        gripper = GripperCalibration(
            closed_tick=closed_tick,
            open_tick=open_tick,
            closed_width_m=closed_mm / 1000,
            open_width_m=open_mm / 1000,
            newton_per_amp=newton_per_amp,
            current_limit_a=current_limit_a,
        )
        cal = Calibration(joints=joints, gripper=gripper)
    except CalibrationError as exc:
        raise _fail(f"{exc} (nothing was written)") from None
    cal.save(out)  # atomic: a temporary file beside OUT, then a rename
    offsets = {n: cal.joint(n).offset_tick for n in ARM_JOINTS}
    limits_deg = {
        n: [
            round(math.degrees(cal.joint(n).min_rad), 1),
            round(math.degrees(cal.joint(n).max_rad), 1),
        ]
        for n in ARM_JOINTS
    }
    summary = {
        "out": str(out),
        "offsets": offsets,
        "limits_deg": limits_deg,
        "gripper": {
            "closed_tick": closed_tick,
            "closed_mm": closed_mm,
            "open_tick": open_tick,
            "open_mm": open_mm,
            "newton_per_amp": newton_per_amp,
            "current_limit_a": current_limit_a,
        },
    }
    if as_json:
        print(json.dumps(summary, indent=2))
        return
    table = Table(title=f"calibration written to {out}")
    for col in ("joint", "offset tick", "min deg", "max deg"):
        table.add_column(col)
    for n in ARM_JOINTS:
        lo, hi = limits_deg[n]
        table.add_row(n, str(offsets[n]), f"{lo:.1f}", f"{hi:.1f}")
    table.add_row(GRIPPER, f"{closed_tick}-{open_tick}", f"{closed_mm:g} mm", f"{open_mm:g} mm")
    Console().print(table)


def print_plan(plans: list, recipe_name: str, as_json: bool) -> None:
    """--dry-run's output: what each stage of a trial asks of the robot (nothing moved)."""
    rows = [p.as_dict() for p in plans]
    trial_s = round(sum(p.duration_s for p in plans), 2)
    if as_json:
        payload = {"recipe": recipe_name, "backend": "hardware", "dry_run": True}
        print(json.dumps(payload | {"trial_s": trial_s, "stages": rows}, indent=2))
        return
    table = Table(title=f"dry run of {recipe_name} on the robot (nothing moved): {trial_s} s")
    for col in ("stage", "s", "samples", "peak joint speed", "peak current", "closest limit"):
        table.add_column(col, justify="right" if col in ("s", "samples") else "left")
    for p in plans:
        table.add_row(
            p.stage,
            f"{p.duration_s:.2f}",
            str(p.samples),
            f"{p.peak_joint} {p.peak_joint_speed_rad_s:.2f} rad/s",
            f"{p.peak_current_a:.2f} A",
            f"{p.closest_limit} ({p.limit_use:.0%})",
        )
    Console().print(table)
