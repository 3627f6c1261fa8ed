"""`swingctl hw check`: every servo of the ReactorX-150 pinged, what was found and what is
missing, the bus and a control loop timed, and each problem that keeps the rig from being
ready (one line each).

The timing: a one-servo read's round trip, and the executor's own loop (a sync write of
every Goal Position, each servo's goal as it stands, so nothing moves; a sync read of present
current and position) at 100 Hz, its period as achieved (median, 99th percentile). Whether
100 Hz can be had at all follows from the adapter and the servos: every sync read waits up to
the USB latency timer for the reply to reach the host, and each servo waits its Return Delay
Time before it answers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backends.hardware import control_table as ct
from backends.hardware.bus import DynamixelBus
from backends.hardware.calibration import JOINT_IDS, SERVO_MODELS
from swingctl.common.errors import UserError

RATE_HZ = 100.0  # the paper's control rate


@dataclass
class BusScan:
    port: str
    baud: int
    found: list  # the servos that answered (their identities and readings)
    missing: list[int]  # the ids that did not answer
    ids: dict[int, str]  # every id the arm has, and its joint's name
    servos: str = "paper"  # the arm the recipe expects: "paper" or "stock"
    timing: dict[str, Any] = field(default_factory=dict)  # see `measure_timing`
    latency_ms: float = 16.0

    @property
    def expected(self) -> dict[int, int]:
        return SERVO_MODELS[self.servos]

    @property
    def foreign(self) -> list:
        return [s for s in self.found if s.model_number != self.expected[s.dxl_id]]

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
                    "return_delay_us": s.return_delay_us,
                    "drive_mode": s.drive_mode,
                }
                for s in self.found
            ],
            "missing": [{"id": i, "name": self.ids[i]} for i in self.missing],
            "latency_ms": self.latency_ms,
            "timing": self.timing,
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
            f"{ct.model_name(self.expected[s.dxl_id])} ({self.expected[s.dxl_id]}) for the "
            f'servos = "{self.servos}" arm'
            for s in self.foreign
        ]
        lines += [
            f"error: servo ID {s.dxl_id} ({s.name}) on {port} reports a hardware error: "
            f"{s.error_text}"
            for s in self.faulty
        ]
        # the timing matters once every servo is there and well
        return lines or self.rate_problems()

    def predicted_read_ms(self) -> float:
        """The least a 6-servo sync read can take: the latency timer, every Return Delay
        Time, and the bytes at the baud rate (10 bits a byte; 14 out, 15 + 10 back each)."""
        delays = sum(s.return_delay_us for s in self.found) / 1000
        wire = (14 + 25 * len(self.found)) * 10 / self.baud * 1000
        return self.latency_ms + delays + wire

    def rate_problems(self) -> list[str]:
        """Where the adapter or the servos make the paper's 100 Hz impossible (an error), or
        cost the loop time it need not lose (a warning)."""
        if not self.found:
            return []
        period_ms = 1000 / RATE_HZ
        lines = []
        need = self.predicted_read_ms()
        if need >= period_ms:
            lines.append(
                f"error: {RATE_HZ:g} Hz is impossible on {self.port}: a sync read of the "
                f"servos takes at least {need:.1f} ms of the {period_ms:.0f} ms period (USB "
                f"latency timer {self.latency_ms:g} ms; set it to 1 ms: docs/hardware.md)"
            )
        slow = [s for s in self.found if s.return_delay_us > 0]
        if slow:
            total = sum(s.return_delay_us for s in slow) / 1000
            ids = ", ".join(str(s.dxl_id) for s in slow)
            lines.append(
                f"warning: servo IDs {ids} wait {slow[0].return_delay_us:g} us before each "
                f"reply (Return Delay Time; factory 500 us): {total:.1f} ms of every sync read; "
                "the backend writes 0 when it connects"
            )
        return lines


def _stats_ms(seconds: list[float]) -> dict[str, float]:
    a = np.asarray(seconds) * 1000
    return {
        "median_ms": round(float(np.median(a)), 3),
        "p99_ms": round(float(np.percentile(a, 99)), 3),
    }


def measure_timing(bus: DynamixelBus, ids: list[int], samples: int) -> dict[str, Any]:
    """The bus's round trip and the control loop's achieved period at RATE_HZ (see the
    module's docstring); nothing moves: each servo is sent the goal it already has."""
    if not ids or samples < 2:
        return {}
    trip = bus.round_trip_s(ids[0], n=20)
    goals = {i: r[ct.GOAL_POSITION] for i, r in bus.sync_read([ct.GOAL_POSITION], ids).items()}
    period = 1.0 / RATE_HZ
    starts, transactions = [], []
    t0 = time.perf_counter()
    for k in range(samples):
        deadline = t0 + k * period
        while (now := time.perf_counter()) < deadline:
            time.sleep(min(0.0015, deadline - now))
        starts.append(now)
        bus.sync_write(ct.GOAL_POSITION, goals)
        bus.sync_read([ct.PRESENT_CURRENT, ct.PRESENT_POSITION], ids)
        transactions.append(time.perf_counter() - now)
    return {
        "rate_hz": RATE_HZ,
        "samples": samples,
        "round_trip": _stats_ms(trip),
        "loop_period": _stats_ms(list(np.diff(starts))),
        "loop_transactions": _stats_ms(transactions),
    }


def scan(
    port: str,
    baud: int,
    latency_ms: float | None,
    servos: str = "paper",
    loop_samples: int = 100,
    retries: int = 3,
) -> BusScan:
    """Ping servos 1-6 and time the bus; a bus that cannot open is a BackendError, one where
    nothing answers a UserError that says what is likely wrong. Torque is left as it was."""
    if servos not in SERVO_MODELS:
        raise UserError(f'--servos must be "paper" or "stock", not {servos!r}')
    bus = DynamixelBus(port, JOINT_IDS, baud, latency_ms, retries)
    timing: dict[str, Any] = {}
    try:
        bus.open()
        found, missing = bus.identify()
        silence = bus.explain_silence() if not found else None
        if found and not missing:
            timing = measure_timing(bus, [s.dxl_id for s in found], loop_samples)
    finally:
        bus.close(torque_off=False)  # check only looks: it leaves torque as it found it
    if silence:
        raise UserError(silence)
    return BusScan(port, baud, found, missing, bus.ids, servos, timing, bus.latency_ms)
