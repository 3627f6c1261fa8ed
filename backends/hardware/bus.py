"""The servo bus: dynamixel-sdk over a serial port, with bounded retries and clear errors.

One job: move bytes to and from named servos. It pings and identifies every expected servo,
configures operating modes (EEPROM, so torque off first), reads Hardware Error Status, and
does sync writes of goals and sync reads of present values. Every failed transaction is
retried a bounded number of times (a sync read that fails once on a busy bus should not end
a trial, one that keeps failing must), then raised as a `BusError` that names the port,
the rate and the servo. `close()` disables torque on every servo that still answers.
"""

from __future__ import annotations

import contextlib
import logging
import termios
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dynamixel_sdk as dxl
import serial

from backends.base import BackendError
from backends.hardware import control_table as ct

# one SDK transaction's (value read or None, communication result, servo error byte)
_Reply = tuple[Any, int, int]

log = logging.getLogger(__name__)

SUPPORTED_BAUDS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
COMM_TIMEOUT_CODES = {dxl.COMM_RX_TIMEOUT, dxl.COMM_RX_FAIL}
# what a vanished adapter raises: pyserial, the OS, or termios (flushing a dead tty)
PORT_ERRORS = (serial.SerialException, OSError, termios.error)


class BusError(BackendError):
    """A servo bus failure, with one line that names the port, the rate or the servo."""


class BusLostError(BusError):
    """The adapter is gone, or a servo no longer answers: nothing can be commanded safely."""


class PortLostError(BusLostError):
    """The adapter itself is gone (unplugged, its tty dead): no servo can be told anything."""


class ServoFaultError(BusError):
    """A servo reports a Hardware Error Status (its firmware has already dropped torque)."""


def data_length(rx: list[int]) -> int:
    """The data bytes a status packet carries (its Length counts instruction, error and CRC)."""
    return dxl.DXL_MAKEWORD(rx[dxl.PKT_LENGTH_L], rx[dxl.PKT_LENGTH_H]) - 4


class _SyncRead(dxl.GroupSyncRead):
    """GroupSyncRead that keeps what the SDK's drops: each status's error byte (bit 7 is the
    hardware alert) and the first servo that did not answer (the SDK stops listening there,
    so the servos after it are unread, not silent)."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.errors: dict[int, int] = {}
        self.first_silent: int | None = None

    def rxPacket(self) -> int:  # noqa: N802 (SDK name)
        self.last_result = False
        self.first_silent = None
        result = dxl.COMM_RX_FAIL
        for dxl_id in self.data_dict:
            data, result, error = self._read_rx(dxl_id)
            self.data_dict[dxl_id] = data
            self.errors[dxl_id] = error
            if result != dxl.COMM_SUCCESS:
                self.first_silent = dxl_id
                return result
        self.last_result = result == dxl.COMM_SUCCESS
        return result

    def _read_rx(self, dxl_id: int) -> tuple[list[int], int, int]:
        """The SDK's readRx, but a status of another length is not this read's answer: the SDK
        slices `data_length` bytes from whatever packet of that ID comes first, so a late reply
        to an earlier, longer read (a retry on a loaded host leaves one behind) would be taken
        as a 1-byte Hardware Error Status that is not there. Skip it, as the SDK skips another
        ID's packet, and wait for the real one within the same timeout."""
        while True:
            rx, result = self.ph.rxPacket(self.port, False)
            if result != dxl.COMM_SUCCESS:
                return [], result, 0
            if rx[dxl.PKT_ID] != dxl_id:
                continue
            error = rx[dxl.PKT_ERROR]
            if data_length(rx) == self.data_length or error & 0x7F:  # data, or refused without
                start = dxl.PKT_PARAMETER0 + 1
                return rx[start : start + self.data_length], result, error


class _Port(dxl.PortHandler):
    """PortHandler whose packet timeout uses the adapter's real latency timer.

    The SDK assumes 16 ms (the FTDI default), so a missing servo costs 34 ms; with the
    latency timer set to 1 ms (as it should be for a U2D2) a timeout costs ~4 ms.
    """

    def __init__(self, port_name: str, latency_ms: float) -> None:
        super().__init__(port_name)
        self.latency_ms = latency_ms
        self.reply_delay_ms = 0.0  # the servos' Return Delay Times this transaction waits for

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 (SDK name)
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (
            self.tx_time_per_byte * packet_length
            + self.latency_ms * 2.0
            + 2.0
            + 2.0 * self.reply_delay_ms  # twice: a servo's own delay is not exact either
        )

    def getCurrentTime(self) -> float:  # noqa: N802 (SDK name)
        # the SDK times a packet by the wall clock, which NTP may step in the middle of one
        return time.monotonic() * 1000.0

    def isPacketTimeout(self) -> bool:  # noqa: N802 (SDK name)
        # The SDK asks this after a read came back short. A host preempted between the two
        # finds the reply already waiting: read it, rather than drop it as lost (the next
        # read takes at least one waiting byte, so this cannot loop forever).
        if self.getTimeSinceStart() <= self.packet_timeout:
            return False
        with contextlib.suppress(*PORT_ERRORS):
            if self.ser.in_waiting:
                return False
        self.packet_timeout = 0
        return True


def usb_latency_timer_ms(port: str) -> float | None:
    """The FTDI latency timer of a /dev/ttyUSBn adapter, if Linux exposes it."""
    name = Path(port).resolve().name
    path = Path("/sys/bus/usb-serial/devices") / name / "latency_timer"
    try:
        return float(path.read_text().strip())
    except (OSError, ValueError):
        return None


@dataclass(frozen=True)
class ServoInfo:
    dxl_id: int
    name: str
    model_number: int
    firmware: int
    position: int
    temperature_c: int
    voltage_v: float
    hardware_error: int
    return_delay_us: float = 0.0
    drive_mode: int = 0

    @property
    def model(self) -> str:
        return ct.model_name(self.model_number)

    @property
    def error_text(self) -> str:
        return ct.describe_hardware_error(self.hardware_error)


class DynamixelBus:
    """Servos by name on one port. `names` maps a joint name to its ID."""

    def __init__(
        self,
        port: str,
        names: Mapping[str, int],
        baudrate: int = 1_000_000,
        latency_ms: float | None = None,
        retries: int = 3,
        expected_model: int | Mapping[int, int] = ct.XM430_W350,
        arm: str = "",
    ) -> None:
        self.port_name = port
        self.baudrate = baudrate
        self.names = dict(names)
        self.ids = {v: k for k, v in self.names.items()}
        self.retries = retries
        # the model each ID must be (stock RX150: XL430-W250 on IDs 4-6); `arm` names the
        # recipe's choice in a refusal
        self.expected_models = (
            {i: expected_model for i in self.ids}
            if isinstance(expected_model, int)
            else dict(expected_model)
        )
        self.arm = arm
        if latency_ms is None:
            latency_ms = usb_latency_timer_ms(port) or float(dxl.port_handler.LATENCY_TIMER)
        self.latency_ms = latency_ms
        self._port = _Port(port, latency_ms)
        self._ph = dxl.PacketHandler(2.0)
        self.is_open = False
        self.alerts: set[int] = set()  # IDs whose status packets carried the alert bit
        self._stale = False  # a transaction was cut short: drain before the next one
        # each servo's Return Delay Time as read (factory 500 us): a sync read waits for all
        self.return_delay_us: dict[int, float] = {}

    # -- connection --
    @property
    def where(self) -> str:
        return f"{self.port_name} at {self.baudrate} bps"

    def open(self) -> None:
        if self.baudrate not in SUPPORTED_BAUDS:
            rates = ", ".join(str(b) for b in SUPPORTED_BAUDS)
            raise BusError(f"baud rate {self.baudrate} is not one a Dynamixel supports ({rates})")
        try:
            ok = self._port.openPort() and self._port.setBaudRate(self.baudrate)
        except PORT_ERRORS as exc:
            reason = getattr(exc, "strerror", None) or str(exc)
            raise BusError(f"cannot open serial port {self.port_name}: {reason}") from None
        if not ok:
            raise BusError(f"cannot set {self.port_name} to {self.baudrate} bps")
        self.is_open = True
        if self.latency_ms > 4:
            log.warning(
                "%s: latency timer %.0f ms; set it to 1 ms for steady timing",
                self.port_name,
                self.latency_ms,
            )

    def close(self, torque_off: bool = True) -> list[int]:
        """Disable torque where possible, close the port; return the IDs that did not answer."""
        failed: list[int] = []
        if self.is_open:
            if torque_off:
                failed = self.torque_off_all()
            with contextlib.suppress(Exception):
                self._port.closePort()
            self.is_open = False
        return failed

    def __enter__(self) -> DynamixelBus:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- transactions with retries --
    def _check(self, result: int, error: int, what: str, dxl_id: int | None) -> None:
        servo = f"servo ID {dxl_id} ({self.ids.get(dxl_id, '?')})" if dxl_id else "the servos"
        if result != dxl.COMM_SUCCESS:
            reason = "no answer" if result in COMM_TIMEOUT_CODES else self._ph.getTxRxResult(result)
            reason = reason.replace("[TxRxResult] ", "")
            raise BusError(f"{what}: {servo} on {self.where}: {reason}")
        if error & 0x7F:
            reason = self._ph.getRxPacketError(error & 0x7F).replace("[RxPacketError] ", "")
            raise BusError(f"{what}: {servo} on {self.where} refused: {reason}")

    def _retry(self, fn: Callable[[], _Reply], what: str, dxl_id: int | None) -> Any:
        last: BusError | None = None
        if self._stale:
            # the last transaction was cut short (Ctrl-C): its replies may still be on their
            # way, and the SDK would take one of them as this transaction's answer
            self._stale = False
            self._drain(0)
        for attempt in range(self.retries + 1):
            self._stale = True  # until this attempt returns, however it ends
            try:
                value, result, error = fn()
            except PORT_ERRORS as exc:
                lost = f"{what}: {self.port_name} failed (unplugged?): {exc}"
                raise PortLostError(lost) from None
            except (IndexError, ValueError):
                # the SDK indexes past a short packet: a late reply to an earlier request
                value, result, error = None, dxl.COMM_RX_CORRUPT, 0
            finally:
                # The SDK marks the port busy from sending to the end of the reply. A transaction
                # cut short (Ctrl-C in the middle of a reply) would leave it marked, and every
                # later one, the torque off that follows included, refused as "port in use".
                # This bus is the port's only user, one transaction at a time.
                self._port.is_using = False
            self._stale = False
            try:
                if error & ct.ERROR_ALERT and dxl_id is not None:
                    self.alerts.add(dxl_id)  # a hardware error: the caller reads which
                self._check(result, error, what, dxl_id)
                return value
            except BusError as exc:
                last = exc
                if error & 0x7F:  # the servo understood and refused: retrying will not help
                    break
                log.debug("%s (attempt %d)", exc, attempt + 1)
                if attempt < self.retries:
                    self._drain(attempt)
        assert last is not None
        raise last

    def _drain(self, attempt: int) -> None:
        """Let a late status packet arrive and drop it, so the retry reads its own answer.

        The wait doubles with each failed attempt (to 0.25 s at most): a bus that a stalled
        host left unanswered for a moment is ridden out, a missing servo still fails fast.
        """
        # each servo may wait its Return Delay Time (the factory's 500 us) before it answers
        wait_ms = 2 * self.latency_ms + 1.0 + 0.5 * len(self.names)
        time.sleep(min(0.25, wait_ms / 1000 * 2**attempt))
        with contextlib.suppress(*PORT_ERRORS):
            self._port.clearPort()

    def ping(self, dxl_id: int) -> int:
        """Model number of the servo, or BusError if it does not answer."""
        return self._retry(lambda: self._ph.ping(self._port, dxl_id), "ping", dxl_id)

    def try_ping(self, dxl_id: int) -> int | None:
        """The model number, or None if the servo does not answer (a dead adapter raises)."""
        try:
            return self.ping(dxl_id)
        except PortLostError:
            raise
        except BusError:
            return None

    def silent(self, ids: Iterable[int]) -> list[int]:
        """The IDs that do not answer a ping, with the bus's retries: one lost or garbled reply
        (noise, a late packet) must not count a servo as gone, since a safe stop turns torque
        off at once for a gone servo, dropping an arm it could have parked. A servo really
        gone costs the retries' drains, a few tens of ms; an unplugged adapter fails at once."""
        return [i for i in ids if self.try_ping(i) is None]

    def read(self, dxl_id: int, reg: ct.Register) -> int:
        def once() -> _Reply:
            return self._read_tx_rx(dxl_id, reg.address, reg.size)

        data = self._retry(once, f"read address {reg.address}", dxl_id)
        return int.from_bytes(bytes(data), "little")

    def _read_tx_rx(self, dxl_id: int, address: int, length: int) -> _Reply:
        """The SDK's readTxRx, but a status of another length is no answer: the SDK slices
        `length` bytes from whatever packet of that ID comes, so a late reply to an earlier,
        longer read (the factory return delay and a loaded host make them late) would be
        taken as this one's."""
        tx = [0] * 14
        tx[dxl.PKT_ID] = dxl_id
        tx[dxl.PKT_LENGTH_L], tx[dxl.PKT_LENGTH_H] = 7, 0
        tx[dxl.PKT_INSTRUCTION] = dxl.INST_READ
        tx[dxl.PKT_PARAMETER0 : dxl.PKT_PARAMETER0 + 4] = [
            dxl.DXL_LOBYTE(address),
            dxl.DXL_HIBYTE(address),
            dxl.DXL_LOBYTE(length),
            dxl.DXL_HIBYTE(length),
        ]
        rx, result, error = self._ph.txRxPacket(self._port, tx)
        if result != dxl.COMM_SUCCESS:
            return None, result, error
        error = rx[dxl.PKT_ERROR]
        if error & 0x7F:
            return None, result, error  # refused: the servo's own answer, without data
        if data_length(rx) != length:
            return None, dxl.COMM_RX_CORRUPT, 0  # a reply to another request
        return rx[dxl.PKT_PARAMETER0 + 1 : dxl.PKT_PARAMETER0 + 1 + length], result, error

    def read_block(self, dxl_id: int, address: int, length: int) -> bytes:
        """`length` bytes of the control table from `address`, in one transaction."""

        def once() -> _Reply:
            return self._read_tx_rx(dxl_id, address, length)

        return bytes(self._retry(once, f"read address {address}", dxl_id))

    def write(self, dxl_id: int, reg: ct.Register, value: int) -> None:
        value = ct.to_unsigned(int(value), reg.size)
        data = list(value.to_bytes(reg.size, "little"))

        def once() -> _Reply:
            # the SDK's writeTxRx, but only a status without data is its answer (a late reply
            # to a read of this servo would otherwise confirm a write that did not happen yet)
            tx = [0] * (12 + reg.size)
            tx[dxl.PKT_ID] = dxl_id
            tx[dxl.PKT_LENGTH_L], tx[dxl.PKT_LENGTH_H] = reg.size + 5, 0
            tx[dxl.PKT_INSTRUCTION] = dxl.INST_WRITE
            tx[dxl.PKT_PARAMETER0 : dxl.PKT_PARAMETER0 + 2 + reg.size] = [
                dxl.DXL_LOBYTE(reg.address),
                dxl.DXL_HIBYTE(reg.address),
                *data,
            ]
            rx, result, error = self._ph.txRxPacket(self._port, tx)
            if result == dxl.COMM_SUCCESS:
                error = rx[dxl.PKT_ERROR]
                if data_length(rx) != 0 and not error & 0x7F:
                    return None, dxl.COMM_RX_CORRUPT, 0
            return None, result, error

        self._retry(once, f"write address {reg.address}", dxl_id)
        if reg == ct.RETURN_DELAY_TIME:
            self.return_delay_us[dxl_id] = value * ct.RETURN_DELAY_US_PER_UNIT

    def sync_write(self, reg: ct.Register, values: Mapping[int, int]) -> None:
        """One packet for all servos; sync write has no status, so it cannot be confirmed."""
        group = dxl.GroupSyncWrite(self._port, self._ph, reg.address, reg.size)
        for dxl_id, value in values.items():
            group.addParam(
                dxl_id, ct.to_unsigned(int(value), reg.size).to_bytes(reg.size, "little")
            )

        def once() -> _Reply:
            return None, group.txPacket(), 0

        self._retry(once, f"sync write address {reg.address}", None)

    def sync_read(
        self, regs: Iterable[ct.Register], ids: Iterable[int]
    ) -> dict[int, dict[ct.Register, int]]:
        """Read a contiguous span covering `regs` from every servo in one transaction.

        Values come back signed where the register is (current, velocity, position).
        """
        regs = list(regs)
        ids = list(ids)
        start = min(r.address for r in regs)
        length = max(r.address + r.size for r in regs) - start
        group = _SyncRead(self._port, self._ph, start, length)
        for dxl_id in ids:
            group.addParam(dxl_id)
        first_silent: list[int] = []

        def once() -> _Reply:
            result = group.txRxPacket()
            first_silent[:] = [group.first_silent] if group.first_silent is not None else []
            if result == dxl.COMM_SUCCESS and any(len(group.data_dict[i]) != length for i in ids):
                result = dxl.COMM_RX_CORRUPT  # a late reply to another request slipped in
            return None, result, 0

        # every servo answers in turn, each after its Return Delay Time
        # (a servo not yet identified or configured is assumed at the factory's delay: a
        # timeout too short for it reads a healthy bus as a silent one)
        self._port.reply_delay_ms = (
            sum(self.return_delay_us.get(i, ct.FACTORY_RETURN_DELAY_US) for i in ids) / 1000
        )
        try:
            self._retry(once, f"sync read address {start}", None)
        except BusLostError:
            raise
        except BusError as exc:
            # the SDK stopped listening at the first silent servo: ask the rest one by one,
            # so the line names the servos that are gone, not every one after the first
            after = ids[ids.index(first_silent[0]) :] if first_silent else ids
            gone = self.silent(after)
            if not gone:
                raise BusError(
                    f"sync read address {start} on {self.where} failed {self.retries + 1} "
                    f"times, then every servo answered a ping (a noisy bus?)"
                ) from exc
            who = ", ".join(f"ID {i} ({self.ids.get(i, '?')})" for i in gone)
            raise BusLostError(
                f"sync read address {start}: {who} on {self.where}: no answer"
            ) from exc
        finally:
            self._port.reply_delay_ms = 0.0
        for dxl_id, error in group.errors.items():
            if error & ct.ERROR_ALERT:
                self.alerts.add(dxl_id)  # bit 7: a Hardware Error Status is set
        signed = {
            ct.PRESENT_CURRENT,
            ct.PRESENT_VELOCITY,
            ct.PRESENT_POSITION,
            ct.GOAL_POSITION,
            ct.GOAL_CURRENT,
        }
        out: dict[int, dict[ct.Register, int]] = {}
        for dxl_id in ids:
            row = {}
            for reg in regs:
                raw = group.getData(dxl_id, reg.address, reg.size)
                row[reg] = ct.to_signed(raw, reg.size) if reg in signed else raw
            out[dxl_id] = row
        return out

    # -- servo-level verbs --
    def identify(self) -> tuple[list[ServoInfo], list[int]]:
        """Ping every expected servo and read what `hw check` shows: (found, missing IDs)."""
        found, missing = [], []
        for name, dxl_id in self.names.items():
            model = self.try_ping(dxl_id)
            if model is None:
                missing.append(dxl_id)
                continue
            # three reads, not seven: each transaction on a loaded host is a chance to stall
            eeprom = self.read_block(dxl_id, ct.FIRMWARE_VERSION.address, 5)  # 6..10
            ram = self.read_block(dxl_id, ct.PRESENT_POSITION.address, 15)  # 132..146
            us = eeprom[3] * ct.RETURN_DELAY_US_PER_UNIT
            self.return_delay_us[dxl_id] = us
            found.append(
                ServoInfo(
                    dxl_id=dxl_id,
                    name=name,
                    model_number=model,
                    firmware=eeprom[0],
                    position=ct.to_signed(int.from_bytes(ram[0:4], "little"), 4),
                    temperature_c=ram[14],
                    voltage_v=int.from_bytes(ram[12:14], "little") * ct.VOLT_PER_UNIT,
                    hardware_error=self.read(dxl_id, ct.HARDWARE_ERROR_STATUS),
                    return_delay_us=us,
                    drive_mode=eeprom[4],
                )
            )
        return found, missing

    def require_all(self) -> list[ServoInfo]:
        """Identify, and raise one clear line for the first missing or foreign servo."""
        found, missing = self.identify()
        if missing and not found:
            raise BusError(self.explain_silence())
        if missing:
            names = ", ".join(f"ID {i} ({self.ids[i]})" for i in missing)
            raise BusError(f"servo {names} did not answer on {self.where}")
        self.refuse_foreign(found)
        for info in found:
            if info.hardware_error:
                raise BusError(
                    f"servo ID {info.dxl_id} ({info.name}) on {self.port_name} reports a "
                    f"hardware error: {info.error_text} (power-cycle or reboot it)"
                )
        return found

    def refuse_foreign(self, found: Iterable[ServoInfo]) -> None:
        """One line naming every servo of another model than the arm expects."""
        wrong = [
            f"ID {s.dxl_id} ({s.name}) is a {s.model} ({s.model_number}), expected "
            f"{ct.model_name(self.expected_models[s.dxl_id])} ({self.expected_models[s.dxl_id]})"
            for s in found
            if s.model_number != self.expected_models.get(s.dxl_id, s.model_number)
        ]
        if wrong:
            which = f' (servos = "{self.arm}")' if self.arm else ""
            raise BusError(
                f"on {self.port_name} the servos are not the arm the recipe expects{which}: "
                + "; ".join(wrong)
            )

    def explain_silence(self) -> str:
        """Nothing answered: say so, and say at which rate the servos do answer, if any."""
        here = self.baudrate
        first = next(iter(self.names.values()))
        for rate in SUPPORTED_BAUDS:
            if rate == here:
                continue
            try:
                self._port.setBaudRate(rate)
                # with the bus's retries: one lost reply (a busy host, noise) at the right
                # rate would otherwise send the user to check power and cables
                self.ping(first)
                return (
                    f"no servo answered on {self.port_name} at {here} bps; "
                    f"they answer at {rate} bps (use --baud {rate})"
                )
            except BusLostError:
                break
            except BusError:
                continue
            except PORT_ERRORS:
                break
            finally:
                with contextlib.suppress(Exception):
                    self._port.setBaudRate(here)
        return f"no servo answered on {self.port_name} at {here} bps (power, cable, IDs?)"

    def hardware_errors(self, ids: Iterable[int] | None = None) -> dict[int, int]:
        """Hardware Error Status of each servo that reports one (non-zero)."""
        ids = list(self.names.values()) if ids is None else list(ids)
        rows = self.sync_read([ct.HARDWARE_ERROR_STATUS], ids)
        return {
            i: r[ct.HARDWARE_ERROR_STATUS] for i, r in rows.items() if r[ct.HARDWARE_ERROR_STATUS]
        }

    def set_torque(self, ids: Iterable[int], on: bool) -> None:
        for dxl_id in ids:
            self.write(dxl_id, ct.TORQUE_ENABLE, 1 if on else 0)

    def torque_off_all(self) -> list[int]:
        """Torque off on every servo, each on its own (one dead servo must not spare the others).

        Returns the IDs that could not be reached.
        """
        failed = []
        for dxl_id in self.names.values():
            try:
                self.write(dxl_id, ct.TORQUE_ENABLE, 0)
            except BusError:
                failed.append(dxl_id)
        if failed:
            log.error("torque off failed on %s (%s)", failed, self.where)
        return failed

    def write_eeprom(self, dxl_id: int, reg: ct.Register, value: int) -> bool:
        """EEPROM needs torque off; write only what differs (EEPROM wears). True: written."""
        if self.read(dxl_id, reg) == ct.to_unsigned(value, reg.size):
            return False
        self.write(dxl_id, ct.TORQUE_ENABLE, 0)
        self.write(dxl_id, reg, value)
        log.info("servo ID %d: address %d set to %d", dxl_id, reg.address, value)
        return True

    def ensure(self, dxl_id: int, reg: ct.Register, value: int) -> bool:
        """A RAM register set to `value` unless it already is; True: written."""
        if self.read(dxl_id, reg) == ct.to_unsigned(value, reg.size):
            return False
        self.write(dxl_id, reg, value)
        return True

    def round_trip_s(self, dxl_id: int, n: int = 20) -> list[float]:
        """`n` one-servo reads of Present Position, each timed (s)."""
        out = []
        for _ in range(n):
            t = time.perf_counter()
            self.read(dxl_id, ct.PRESENT_POSITION)
            out.append(time.perf_counter() - t)
        return out

    def configure(
        self,
        modes: Mapping[int, int],
        current_limits: Mapping[int, int] | None = None,
        position_limits: Mapping[int, tuple[int, int]] | None = None,
    ) -> None:
        """Operating modes, current and position limits, all written with torque off."""
        for dxl_id in modes:
            self.write(dxl_id, ct.TORQUE_ENABLE, 0)
        for dxl_id, mode in modes.items():
            self.write_eeprom(dxl_id, ct.OPERATING_MODE, mode)
        for dxl_id, limit in (current_limits or {}).items():
            self.write_eeprom(dxl_id, ct.CURRENT_LIMIT, limit)
        for dxl_id, (lo, hi) in (position_limits or {}).items():
            self.write_eeprom(dxl_id, ct.MIN_POSITION_LIMIT, lo)
            self.write_eeprom(dxl_id, ct.MAX_POSITION_LIMIT, hi)

    def reboot(self, dxl_id: int) -> None:
        def once() -> _Reply:
            result, error = self._ph.reboot(self._port, dxl_id)
            return None, result, error

        self._retry(once, "reboot", dxl_id)
