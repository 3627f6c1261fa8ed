"""`swingctl hw check`: every servo of the ReactorX-150 pinged, what was found and what is
missing, and each problem that keeps the rig from being ready (one line each)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from backends.hardware import control_table as ct
from backends.hardware.bus import DynamixelBus
from backends.hardware.calibration import JOINT_IDS
from swingctl.common.errors import UserError


@dataclass
class BusScan:
    port: str
    baud: int
    found: list  # the servos that answered (their identities and readings)
    missing: list[int]  # the ids that did not answer
    ids: dict[int, str]  # every id the arm has, and its joint's name

    @property
    def foreign(self) -> list:
        return [s for s in self.found if s.model_number != ct.XM430_W350]

    @property
    def faulty(self) -> list:
        return [s for s in self.found if s.hardware_error]

    def as_dict(self) -> dict[str, Any]:
        return {
            "port": self.port,
            "baud": self.baud,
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
                for s in self.found
            ],
            "missing": [{"id": i, "name": self.ids[i]} for i in self.missing],
        }

    def problems(self) -> list[str]:
        """One line per problem: a servo missing, of another model, or reporting an error."""
        port, baud = self.port, self.baud
        lines = [
            f"error: servo ID {i} ({self.ids[i]}) did not answer on {port} at {baud} bps"
            for i in self.missing
        ]
        lines += [
            f"error: servo ID {s.dxl_id} ({s.name}) on {port} is a {s.model}, expected "
            f"XM430-W350 ({ct.XM430_W350})"
            for s in self.foreign
        ]
        lines += [
            f"error: servo ID {s.dxl_id} ({s.name}) on {port} reports a hardware error: "
            f"{s.error_text}"
            for s in self.faulty
        ]
        return lines


def scan(port: str, baud: int, latency_ms: float | None) -> BusScan:
    """Ping servos 1-6; a bus that cannot open is a BackendError, one where nothing answers
    a UserError that says what is likely wrong. Torque is left as it was found."""
    bus = DynamixelBus(port, JOINT_IDS, baud, latency_ms)
    try:
        bus.open()
        found, missing = bus.identify()
        silence = bus.explain_silence() if not found else None
    finally:
        bus.close(torque_off=False)  # check only looks: it leaves torque as it found it
    if silence:
        raise UserError(silence)
    return BusScan(port, baud, found, missing, bus.ids)


def park_arm(
    port: str, baud: int, latency_ms: float | None, servos: str, calibration: Path | None
) -> str:
    """`hw park`: the arm to its sleep pose at the slow park profile, then torque off."""
    from backends.hardware.backend import HardwareBackend
    from backends.hardware.calibration import CalibrationError
    from backends.hardware.config import HardwareConfig

    if servos not in ("paper", "stock"):
        raise UserError(f'--servos must be "paper" or "stock", not {servos!r}')
    try:
        config = HardwareConfig(
            port=port,
            baudrate=baud,
            latency_ms=latency_ms,
            servos=servos,  # type: ignore[arg-type]  # checked above
            calibration=str(calibration) if calibration else None,
        )
        backend = HardwareBackend(config)
    except CalibrationError as exc:
        raise UserError(str(exc)) from None
    backend.park_now()
    return f"parked at the sleep pose on {port}; torque off"
