"""`hw park`, `hw torque-off`, `hw reboot`: the operator's ways to bring the arm to rest.

The rule of `backends/hardware/safety.py` holds here too: `park` folds whatever can be folded
and holds what cannot; `torque-off` is the operator asking knowingly (it needs `--yes`); a
reboot clears a servo's hardware error only where that servo has no torque to lose.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from backends.hardware import control_table as ct
from backends.hardware.bus import DynamixelBus
from backends.hardware.calibration import JOINT_IDS, SERVO_MODELS
from swingctl.common.errors import UserError

REBOOT_S = 2.0  # a rebooted servo answers again within this (its firmware restarts)


def _servos(servos: str) -> str:
    if servos not in SERVO_MODELS:
        raise UserError(f'--servos must be "paper" or "stock", not {servos!r}')
    return servos


def park_arm(
    port: str,
    baud: int,
    latency_ms: float | None,
    servos: str,
    calibration: Path | None,
    retries: int = 3,
) -> str:
    """`hw park`: the arm to its sleep pose at the slow park profile, then torque off."""
    from backends.hardware.backend import HardwareBackend
    from backends.hardware.calibration import CalibrationError
    from backends.hardware.config import HardwareConfig

    try:
        config = HardwareConfig(
            port=port,
            baudrate=baud,
            latency_ms=latency_ms,
            servos=_servos(servos),  # type: ignore[arg-type]  # checked
            calibration=str(calibration) if calibration else None,
            retries=retries,
        )
        backend = HardwareBackend(config)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    return backend.park_now()


def torque_off(port: str, baud: int, latency_ms: float | None, retries: int, yes: bool) -> str:
    """Torque off on every servo, at once: only when the operator says so (`--yes`)."""
    if not yes:
        raise UserError(
            "torque off lets a raised arm fall (it has no brakes): fold it with `swingctl hw "
            "park`, or support it by hand and pass --yes"
        )
    bus = DynamixelBus(port, JOINT_IDS, baud, latency_ms, retries)
    bus.open()
    try:
        failed = bus.torque_off_all()
    finally:
        bus.close(torque_off=False)
    if failed:
        return f"torque off on {port}; no answer from IDs {failed}"
    return f"torque off on every servo on {port}"


def reboot(
    port: str, baud: int, latency_ms: float | None, retries: int, servos: str
) -> dict[str, Any]:
    """Reboot every servo that reports a hardware error (the Reboot instruction clears it),
    but only a servo whose torque is already off: a reboot drops a servo's torque."""
    bus = DynamixelBus(
        port, JOINT_IDS, baud, latency_ms, retries, expected_model=SERVO_MODELS[_servos(servos)]
    )
    bus.open()
    try:
        found, missing = bus.identify()
        if not found:
            raise UserError(bus.explain_silence())
        faulted = {s.dxl_id: s.error_text for s in found if s.hardware_error}
        holding = [i for i in faulted if bus.read(i, ct.TORQUE_ENABLE)]
        if holding:
            who = ", ".join(f"ID {i} ({bus.ids[i]}): {faulted[i]}" for i in holding)
            raise UserError(
                f"{who} still holds torque, which a reboot would drop: support the arm and "
                "`swingctl hw torque-off --yes` first (nothing was rebooted)"
            )
        cleared, still = [], {}
        for i in faulted:
            bus.reboot(i)
            deadline = time.monotonic() + REBOOT_S
            while bus.try_ping(i) is None and time.monotonic() < deadline:
                time.sleep(0.05)
            status = bus.read(i, ct.HARDWARE_ERROR_STATUS)
            if status:
                still[bus.ids[i]] = ct.describe_hardware_error(status)
            else:
                cleared.append(bus.ids[i])
    finally:
        bus.close(torque_off=False)
    return {
        "port": port,
        "rebooted": cleared,
        "still_faulted": still,
        "missing": [bus.ids[i] for i in missing],
        "errors_before": {bus.ids[i]: text for i, text in faulted.items()},
    }
