"""The stop rule of an arm with no brakes: never drop a raised arm that can still hold.

Torque goes off only (a) at the sleep pose after a park has arrived, (b) on the servo that
faulted or went silent, or (c) when the operator asks for it knowingly. Everything else
parks; a park that cannot arrive holds where it is (goal := present, so nothing pushes).
This module holds the pieces of that rule that need no backend: which servos are lost,
holding, the park's profile in the units each servo really uses (Drive Mode bit 2), and the
signals (SIGTERM and SIGHUP stop like Ctrl-C; any of them during a park is held back).
`HardwareBackend` composes them (`park`, `_stop`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
from collections.abc import Collection, Iterator, Mapping
from types import FrameType

from backends.base import BackendError
from backends.hardware import control_table as ct
from backends.hardware.bus import BusError, DynamixelBus

log = logging.getLogger(__name__)

# Interbotix's rx150 sleep pose: folded, resting on its own stops (rad)
SLEEP_POSE = {
    "waist": 0.0,
    "shoulder": -1.80,
    "elbow": 1.55,
    "wrist_angle": 0.80,
    "wrist_rotate": 0.0,
}
# The joints that carry the arm's weight: with one of them limp, folding the others moves the
# load over a free hinge (the forearm swings down onto the table), so the rest hold instead.
# A limp waist, wrist or gripper leaves a park safe.
LOAD_BEARING = ("shoulder", "elbow")
# the stock gripper's Goal PWM while the arm parks with an object in hand: Interbotix's
# gripper_pressure_lower_limit (150 of 885), enough to hold a 30 g object and far from overload
HOLDING_PWM = 150
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class ParkError(BackendError):
    """The park could not arrive (a blocked joint, a refused goal, a failed read): every
    powered joint holds where it is."""


class StopSignal(BaseException):
    """SIGTERM or SIGHUP, raised in the main thread as Ctrl-C is, so the arm parks the same way
    (a `kill`, a closed terminal, a service manager). Not an Exception, like KeyboardInterrupt,
    so no `except Exception` swallows it; not a KeyboardInterrupt, so a CLI framework that
    turns Ctrl-C into exit code 130 lets it through with its own signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_stop(signum: int, _frame: FrameType | None) -> None:
    raise StopSignal(signum)


def install_stop_signals() -> dict[int, object]:
    """SIGTERM and SIGHUP raise StopSignal, where nobody else handles them (a handler the
    application set, or an ignored SIGHUP under nohup, stays). Returns what to restore."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    old: dict[int, object] = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) == signal.SIG_DFL:
            old[sig] = signal.signal(sig, _raise_stop)
    return old


def restore_signals(old: Mapping[int, object]) -> None:
    if threading.current_thread() is threading.main_thread():
        for sig, handler in old.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Ctrl-C, SIGTERM and SIGHUP while the arm parks are held back (and logged): a second
    signal must not leave an arm with no brakes half way down. Only the main thread can take
    signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[str] = []
    old = {
        sig: signal.signal(sig, lambda n, _f: held.append(signal.Signals(n).name))
        for sig in STOP_SIGNALS
    }
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        if held:
            log.warning("%s held back while the arm parked", ", ".join(held))


def describe(bus: DynamixelBus, ids: Collection[int]) -> str:
    return ", ".join(f"{bus.ids.get(i, '?')} (ID {i})" for i in sorted(ids))


def lost_servos(bus: DynamixelBus, ids: Collection[int]) -> dict[int, str]:
    """Each servo that is silent or reports a hardware error, with why. A dead adapter
    raises PortLostError: then nothing can be told to any servo."""
    gone = bus.silent(ids)
    answering = [i for i in ids if i not in gone]
    errors = bus.hardware_errors(answering) if answering else {}
    lost = {i: "no answer" for i in gone}
    lost.update({i: ct.describe_hardware_error(s) for i, s in errors.items()})
    return lost


def hold(bus: DynamixelBus, ids: Collection[int], pwm_gripper: int | None) -> list[int]:
    """Goal := present on every powered servo of `ids`, so that nothing pushes (against what
    blocks it, or down toward a stop); the stock gripper keeps at most a holding PWM. Best
    effort: a servo that cannot be told keeps its last goal, which it holds by itself.
    Returns the IDs now holding where they are."""
    ids = list(ids)
    try:
        torque = bus.sync_read([ct.TORQUE_ENABLE], ids)
        powered = [i for i in ids if torque[i][ct.TORQUE_ENABLE]]
        if pwm_gripper in powered:
            grip = ct.to_signed(bus.read(pwm_gripper, ct.GOAL_PWM), 2)
            bus.write(pwm_gripper, ct.GOAL_PWM, max(grip, -HOLDING_PWM) if grip < 0 else 0)
        position = [i for i in powered if i != pwm_gripper]
        if position:
            rows = bus.sync_read([ct.PRESENT_POSITION], position)
            bus.sync_write(ct.GOAL_POSITION, {i: rows[i][ct.PRESENT_POSITION] for i in position})
        return powered
    except BusError as exc:
        log.error("could not hold every joint where it is (%s): they hold their last goals", exc)
        return []


def profile_units(
    time_based: bool, distance_rad: float, speed_rad_s: float, accel_rad_s2: float
) -> tuple[int, int]:
    """(Profile Velocity, Profile Acceleration) for a move of `distance_rad` at most
    `speed_rad_s` fast, in the units the servo will read them in: velocity-based, 0.229 rpm and
    214.577 rev/min^2; time-based (Drive Mode bit 2), the move's time and its acceleration
    time in ms, sized so that its top speed is `speed_rad_s` (the e-Manual's trapezoid: the
    distance is the top speed times (time - acceleration time))."""
    if not time_based:
        return ct.velocity_units(speed_rad_s), ct.accel_units(accel_rad_s2)
    ramp_s = speed_rad_s / accel_rad_s2
    total_s = distance_rad / speed_rad_s + ramp_s
    total_ms = min(ct.MAX_PROFILE_MS, max(1, math.ceil(total_s * 1000)))
    return total_ms, min(total_ms // 2, math.ceil(ramp_s * 1000))
