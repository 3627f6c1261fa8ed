"""`swingctl hw calibrate`: the robot's calibration recorded with an operator.

Torque off; every servo's Drive Mode set as Interbotix's rx150.yaml has it (reverse on the
shoulder, elbow and wrist_angle). The zero is a convention, not a measurement: tick 2048 on
every joint (Interbotix), so the arm held in its home pose is *checked* against it (a joint
more than a few degrees off means a horn mounted wrongly, or the arm not at home), never
taken as the zero, since a few degrees of hand error would move the position limits past the
mechanical stops. Then each joint is moved by hand to both of its stops: the recorded limits
are those stops less a margin, never wider than the RX150 spec. Last, the gripper closed and
opened on two gauge blocks. The operator is reached through the `ask` and `sample_until` it is
given (the command's: prompts on stdout, answers on stdin, so a script can answer them)."""

from __future__ import annotations

import math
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
    MAX_OFFSET_TICKS,
    SERVO_MODELS,
    SPEC_GRIPPER_WIDTH_M,
    Calibration,
    CalibrationError,
    GripperCalibration,
)
from swingctl.common.errors import UserError
from swingctl.hw.stop import park_arm

XM430_MAX_CURRENT_A = 1193 * ct.AMP_PER_CURRENT_UNIT  # the Current Limit register's maximum
STOP_MARGIN_DEG = 5.0  # the limits stay this far inside the stops the operator found
MIN_TRAVEL_DEG = 10.0  # a joint moved less than this either way was not taken to its stops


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


def check_home(ticks: dict[str, int]) -> None:
    """The arm held at home reads about tick 2048 on every joint, or the calibration stops."""
    off = {n: ticks[n] - ct.CENTER_TICK for n in ARM_JOINTS}
    bad = [n for n, d in off.items() if abs(d) > MAX_OFFSET_TICKS]
    if bad:
        said = "; ".join(
            f"{n} reads tick {ticks[n]}, {off[n]:+d} ticks "
            f"({math.degrees(off[n] * ct.RAD_PER_TICK):+.1f} deg) from 2048"
            for n in bad
        )
        raise UserError(
            f"the home pose is not where the RX150's zero is: {said}; hold the arm at home "
            f"(within {MAX_OFFSET_TICKS} ticks), or re-mount that horn; nothing was written"
        )


def range_limits(cal: Calibration, lows: dict[str, int], highs: dict[str, int]) -> Calibration:
    """Each joint's limits: the stops the operator reached, less STOP_MARGIN_DEG, within the
    spec (the zero stays tick 2048)."""
    margin = math.radians(STOP_MARGIN_DEG)
    joints = {}
    short = []
    for name in ARM_JOINTS:
        c = replace(cal.joint(name), offset_tick=ct.CENTER_TICK)
        lo, hi = c.to_rad(lows[name]), c.to_rad(highs[name])
        if lo > -math.radians(MIN_TRAVEL_DEG) or hi < math.radians(MIN_TRAVEL_DEG):
            short.append(f"{name} {math.degrees(lo):+.0f}..{math.degrees(hi):+.0f} deg")
            continue
        joints[name] = replace(
            c, min_rad=max(c.min_rad, lo + margin), max_rad=min(c.max_rad, hi - margin)
        )
    if short:
        raise UserError(
            "joints not taken to both of their stops: " + ", ".join(short) + " (nothing was "
            "written)"
        )
    return replace(cal, joints=joints)


def set_drive_modes(bus: DynamixelBus, cal: Calibration) -> list[str]:
    """Drive Mode bit 0 as the calibration (Interbotix) has it, torque off; the joints set."""
    changed = []
    for name, dxl_id in JOINT_IDS.items():
        want = cal.joint(name).reverse if name != GRIPPER else False
        have = bus.read(dxl_id, ct.DRIVE_MODE)
        value = (have | ct.DRIVE_REVERSE) if want else (have & ~ct.DRIVE_REVERSE)
        if bus.write_eeprom(dxl_id, ct.DRIVE_MODE, value):
            changed.append(name)
    return changed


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
    port: str,
    baud: int,
    latency_ms: float | None,
    ask: Callable[[str], str],
    sample_until: Callable[[str, Callable[[], None]], None],
    servos: str = "paper",
    retries: int = 3,
) -> tuple[dict[str, int], dict[str, int], dict[str, int], float, int, float, int, list[str]]:
    """The operator's four steps, torque off (an arm found powered is parked first):
    the home ticks, the lowest and highest tick each joint reached, then the closed width
    (mm) and gripper tick, the open width and tick; and the joints whose Drive Mode was set."""
    bus = DynamixelBus(
        port,
        JOINT_IDS,
        baud,
        latency_ms,
        retries,
        expected_model=SERVO_MODELS[servos],
        arm=servos,
    )
    parked = ""
    try:
        bus.open()
        bus.require_all()
        if any(bus.read(i, ct.TORQUE_ENABLE) for i in JOINT_IDS.values()):
            # an arm left powered may be up: torque off here would drop it, so it is folded
            # first (a park that cannot arrive holds it and ends the calibration)
            bus.close(torque_off=False)
            parked = park_arm(port, baud, latency_ms, servos, None, retries) + ". "
            bus.open()
        bus.set_torque(JOINT_IDS.values(), False)
        drive_set = set_drive_modes(bus, Calibration())

        def read_ticks() -> dict[str, int]:
            rows = bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
            return {bus.ids[i]: ct.to_signed(r[ct.PRESENT_POSITION], 4) for i, r in rows.items()}

        ask(
            f"1/4 {parked[:1].upper()}{parked[1:]}Torque is off. Hold the arm in its home pose "
            "(upper arm straight up, forearm and gripper level, waist and wrist centred) and "
            "press Enter."
        )
        home = read_ticks()
        check_home(home)
        lows, highs = dict(home), dict(home)

        def sample() -> None:
            for n, t in read_ticks().items():
                lows[n], highs[n] = min(lows[n], t), max(highs[n], t)

        sample_until(
            "2/4 Move each joint slowly by hand to both of its stops (waist and wrist_rotate: "
            "as far as the cables allow), then press Enter.",
            sample,
        )
        closed_mm = width_mm(
            ask,
            "3/4 Close the gripper on the narrow gauge block between the pads; its width, mm",
            SPEC_GRIPPER_WIDTH_M[0] * 1000,
        )
        closed_tick = read_ticks()[GRIPPER]
        open_mm = width_mm(
            ask,
            "4/4 Open the gripper on the wide gauge block between the pads; its width, mm",
            SPEC_GRIPPER_WIDTH_M[1] * 1000,
        )
        open_tick = read_ticks()[GRIPPER]
    finally:
        bus.close(torque_off=False)  # torque went off above, before the operator moved it
    return home, lows, highs, closed_mm, closed_tick, open_mm, open_tick, drive_set


def calibrate(
    port: str,
    out: Path,
    *,
    baud: int,
    latency_ms: float | None,
    newton_per_amp: float,
    current_limit_a: float,
    force: bool,
    ask: Callable[[str], str],
    sample_until: Callable[[str, Callable[[], None]], None],
    servos: str = "paper",
    retries: int = 3,
) -> dict[str, Any]:
    """Record the calibration with the operator and write it to `out`; its summary. `ask`
    puts a prompt to the operator and returns the answer; `sample_until` puts one and calls
    its sampler until the operator answers (the command's terminal, or a test's script). Bad
    input or a gripper that did not move is a UserError (nothing written); a bus fault a
    BackendError."""
    check_request(out, force, current_limit_a)
    if servos not in SERVO_MODELS:
        raise UserError(f'--servos must be "paper" or "stock", not {servos!r}')
    home, lows, highs, closed_mm, closed_tick, open_mm, open_tick, drive_set = record_poses(
        port, baud, latency_ms, ask, sample_until, servos=servos, retries=retries
    )
    joints = range_limits(Calibration(), lows, highs).joints
    if abs(open_tick - closed_tick) < 20:
        raise UserError(
            f"the gripper did not move between the gauge blocks (ticks {closed_tick} and "
            f"{open_tick}); nothing was written"
        )
    try:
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
        "home_ticks": {n: home[n] for n in ARM_JOINTS},
        "drive_mode_set": drive_set,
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
