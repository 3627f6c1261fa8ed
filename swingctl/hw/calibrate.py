"""`swingctl hw calibrate`: the robot's calibration recorded with an operator. Torque off,
then the arm held in its home pose, the gripper closed and opened on two gauge blocks; the
offsets, limits and gripper map written (atomically). Prompts go to stdout and answers come
from stdin, so a script can answer them."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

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
from swingctl.common.errors import UserError

XM430_MAX_CURRENT_A = 1193 * ct.AMP_PER_CURRENT_UNIT  # the Current Limit register's maximum


def answer(prompt: str) -> str:
    """One line from the operator (stdin: a terminal, or a script in tests)."""
    print(prompt, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise UserError("calibration aborted: no answer on stdin (nothing was written)")
    return line.strip()


def width_mm(ask: Callable[[str], str], prompt: str, default_mm: float) -> float:
    text = ask(f"{prompt} [{default_mm:g}]:")
    if not text:
        return default_mm
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{text!r} is not a width in mm (nothing was written)") from None
    lo, hi = (w * 1000 for w in SPEC_GRIPPER_WIDTH_M)
    if not lo <= value <= hi:
        raise UserError(f"width {value:g} mm is outside the RX150's {lo:g}-{hi:g} mm")
    return value


def tick_limits(cal: Calibration, ticks: dict[str, int]) -> Calibration:
    """Offsets at the home pose; each joint's limits narrowed to what its servo can reach
    (ticks 0-4095 around the new offset), never wider than the RX150's."""
    joints = {}
    for name in ARM_JOINTS:
        c = replace(cal.joint(name), offset_tick=int(ticks[name]))
        ends = sorted((c.to_rad(0), c.to_rad(ct.TICKS_PER_REV - 1)))
        joints[name] = replace(c, min_rad=max(c.min_rad, ends[0]), max_rad=min(c.max_rad, ends[1]))
    return replace(cal, joints=joints)


def check_request(out: Path, force: bool, current_limit_a: float) -> None:
    """Refused before the bus is opened: another file type, an existing OUT without force, a
    current limit the servo cannot hold."""
    if out.suffix != ".json":
        raise UserError(f"--out {out} must end in .json")
    if out.exists() and not force:
        raise UserError(f"{out}: exists; pass --force to replace this calibration")
    if not 0 < current_limit_a <= XM430_MAX_CURRENT_A + 1e-9:
        raise UserError(
            f"--current-limit-a {current_limit_a:g} is outside 0-{XM430_MAX_CURRENT_A:.2f} A "
            "(the XM430-W350's)"
        )


def record_poses(
    port: str, baud: int, latency_ms: float | None, ask: Callable[[str], str]
) -> tuple[dict[str, int], float, int, float, int]:
    """The operator's three steps, torque off (and off again at the end, whatever happens):
    the home ticks, then the closed width (mm) and gripper tick, the open width and tick."""
    bus = DynamixelBus(port, JOINT_IDS, baud, latency_ms)
    try:
        bus.open()
        bus.require_all()
        bus.set_torque(JOINT_IDS.values(), False)

        def read_ticks() -> dict[str, int]:
            rows = bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
            return {bus.ids[i]: ct.to_signed(r[ct.PRESENT_POSITION], 4) for i, r in rows.items()}

        ask(
            "1/3 Torque is off. Hold the arm in its home pose (upper arm straight up, forearm "
            "and gripper level, waist and wrist centred) and press Enter."
        )
        home = read_ticks()
        closed_mm = width_mm(
            ask,
            "2/3 Close the gripper on the narrow gauge block between the pads; its width, mm",
            SPEC_GRIPPER_WIDTH_M[0] * 1000,
        )
        closed_tick = read_ticks()[GRIPPER]
        open_mm = width_mm(
            ask,
            "3/3 Open the gripper on the wide gauge block between the pads; its width, mm",
            SPEC_GRIPPER_WIDTH_M[1] * 1000,
        )
        open_tick = read_ticks()[GRIPPER]
    finally:
        bus.close(torque_off=True)
    return home, closed_mm, closed_tick, open_mm, open_tick


def calibrate(
    port: str,
    out: Path,
    *,
    baud: int,
    latency_ms: float | None,
    newton_per_amp: float,
    current_limit_a: float,
    force: bool,
    ask: Callable[[str], str] = answer,
) -> dict[str, Any]:
    """Record the calibration with the operator and write it to `out`; its summary. Bad
    input or a gripper that did not move is a UserError (nothing written); a bus fault a
    BackendError."""
    check_request(out, force, current_limit_a)
    home, closed_mm, closed_tick, open_mm, open_tick = record_poses(port, baud, latency_ms, ask)
    if abs(open_tick - closed_tick) < 20:
        raise UserError(
            f"the gripper did not move between the gauge blocks (ticks {closed_tick} and "
            f"{open_tick}); nothing was written"
        )
    try:
        joints = tick_limits(Calibration(), home).joints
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
        raise UserError(f"{exc} (nothing was written)") from None
    cal.save(out)  # atomic: a temporary file beside OUT, then a rename
    return {
        "out": str(out),
        "offsets": {n: cal.joint(n).offset_tick for n in ARM_JOINTS},
        "limits_deg": {
            n: [
                round(math.degrees(cal.joint(n).min_rad), 1),
                round(math.degrees(cal.joint(n).max_rad), 1),
            ]
            for n in ARM_JOINTS
        },
        "gripper": {
            "closed_tick": closed_tick,
            "closed_mm": closed_mm,
            "open_tick": open_tick,
            "open_mm": open_mm,
            "newton_per_amp": newton_per_amp,
            "current_limit_a": current_limit_a,
        },
    }
