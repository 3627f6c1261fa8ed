"""A Protocol 2.0 servo bus emulator on a pseudo-terminal, for tests without the robot.

`ServoBusEmulator` owns the master side of `pty.openpty()` and answers, in a thread, the
packets that the real dynamixel-sdk sends to the slave device path (`emulator.port`):
ping, read, write, reboot, sync read and sync write, with CRC-16 and byte stuffing. Each
servo has its own XM430-W350 or XL430-W250 control table (EEPROM write-protected while
torque is on) and is as unkind as the real one (`EmulatedServo`): it waits its Return Delay
Time before each reply, reads mirrored under the other Drive Mode, ignores position limits
outside position mode, follows its Profile Velocity and Acceleration, sags under gravity
while only P-controlled, and an XL430 has no current registers. In current-based position
mode (and PWM mode) a servo can be given an obstacle (the object between the gripper's
fingers): it stops there and its present current (or load) rises to the goal's.
`events` records each torque change with where the servo was: the order of a park.

Faults to inject: `silence(ids)` (a servo that does not answer, or a daisy chain cut
mid-trajectory), `corrupt_next(n)` (status packets with a broken CRC), `late_reply` (a
status the host gave up on, arriving before the next answer), `set_hardware_error`
(Hardware Error Status bits, the alert bit in every status, and torque off as the firmware
does), `after_packets(n, action)` (trigger any of these at a deterministic point) and
`unplug()` (the USB adapter disappears: the pty master closes). The baud rate the host set
on the slave is read back with termios: at any other rate than the servos' own, nothing
answers, as on a real bus.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import pty
import select
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from backends.hardware import control_table as ct
from backends.hardware import protocol as p

# termios speed constants -> bits per second, for the rates dynamixel-sdk accepts
_TERMIOS_BAUD = {
    getattr(termios, f"B{rate}"): rate
    for rate in (
        9600,
        19200,
        38400,
        57600,
        115200,
        230400,
        460800,
        500000,
        576000,
        921600,
        1000000,
        1152000,
        2000000,
        2500000,
        3000000,
        3500000,
        4000000,
    )
    if hasattr(termios, f"B{rate}")
}

_READ_ONLY = {
    ct.MODEL_NUMBER.address,
    ct.MODEL_NUMBER.address + 1,
    2,
    3,
    4,
    5,
    ct.FIRMWARE_VERSION.address,
    ct.HARDWARE_ERROR_STATUS.address,
}
_READ_ONLY.update(range(120, ct.TABLE_SIZE))  # the present values and ticks


# the arm joints whose horn is mounted so that Drive Mode 1 (reverse) makes a positive tick a
# positive joint angle (Interbotix's rx150.yaml: Drive_Mode 1 on shoulder, elbow, wrist_angle)
RX150_REVERSED = (2, 3, 4)
# a P(D)-controlled joint's steady error under the arm's weight, ticks (the shoulder carries
# the most), toward positive angles: forward and down, for a pose that reaches forward (the
# real error depends on the pose and the load; this is its order, a few mm at the grasp)
RX150_SAG_TICKS = {2: 6.0, 3: 4.0, 4: 2.0}
# addresses an XL430-W250 does not have (e-Manual): Current Limit and Goal Current
_XL430_ABSENT = frozenset(range(38, 40)) | frozenset(range(102, 104))


@dataclass
class EmulatedServo:
    """One servo: its control table and its motion toward the goal, as unkind as the real one.

    - Return Delay Time (9) delays each status packet (factory 250: 500 us).
    - Drive Mode (10) bit 0 mirrors the positions read and written (4096 - tick), so a servo
      mounted the other way round moves mirrored until it is set.
    - Position limits (48/52) refuse a goal only in position mode (3): modes 4, 5 and 16
      ignore them, as the e-Manual says.
    - Profile Velocity (112) and Profile Acceleration (108) shape every move: as a speed and
      an acceleration, or, under Drive Mode bit 2 (time-based, as the Interbotix Python API
      leaves it), as the move's time and its acceleration time in ms, from the goal's write.
    - Drive Mode bit 3: a goal written with torque off turns torque on. Homing Offset (20)
      shifts every position read. Shutdown (63) says which hardware errors drop torque;
      Temperature Limit (31) is where the heating winding raises an overheating error.
    - `blocked_at`: a tick the shaft cannot pass (a joint blocked by the object, a cable, a
      hand); pushing against it, the servo draws its current limit.
    - With Position I Gain 0 (factory) and torque on, a loaded joint settles `sag_ticks`
      past its goal, downward (gravity): a goal taken from the present position sags on.
    - An XL430-W250 has no Current Limit, Goal Current or current-based mode; address 126
      is its Present Load. In PWM mode (16) Goal PWM drives the motor and no goal is held.
    """

    dxl_id: int
    model_number: int = ct.XM430_W350
    firmware: int = 48
    position: float = float(ct.CENTER_TICK)  # ticks as the servo reads them (its drive mode)
    max_speed_tick_s: float = 3000.0  # ~ 44 rpm, the XM430-W350's no-load speed at 12 V
    obstacle_tick: float | None = None  # where an object stops closing (current-based/PWM)
    voltage_dv: int = 120
    temperature_c: float = 31.0
    heating_c_per_s: float = 0.0  # while powered: a winding that heats (a stalled joint)
    blocked_at: float | None = None  # a tick the shaft cannot pass (set it with `block`)
    return_delay: int = 250  # factory: 500 us
    drive_mode: int = 0
    mounted_reversed: bool = False  # Drive Mode 1 makes positive ticks positive joint angles
    sag_ticks: float = 0.0
    extra_current: int = 0  # drawn while powered: an arm pushing against something
    table: bytearray = field(default_factory=lambda: bytearray(ct.TABLE_SIZE))
    silent: bool = False
    min_seen: float = float("inf")  # the extremes the shaft reached (a limit never crossed)
    max_seen: float = float("-inf")
    peak_speed_tick_s: float = 0.0  # the fastest the shaft turned (a fold at full speed shows)
    _velocity: float = 0.0  # ticks/s, for the acceleration profile
    _last_update: float = field(default_factory=time.monotonic)
    _move: tuple[float, float] = (0.0, 0.0)  # (time.monotonic(), tick) of the last goal write
    _pushing: bool = False  # against `blocked_at`
    _block_side: float = 1.0  # the side of `blocked_at` the shaft is on

    def __post_init__(self) -> None:
        self.poke(ct.MODEL_NUMBER, self.model_number)
        self.poke(ct.FIRMWARE_VERSION, self.firmware)
        self.poke(ct.ID, self.dxl_id)
        self.poke(ct.BAUD_RATE, 3)  # 1 Mbps, as the RX150 ships
        self.poke(ct.RETURN_DELAY_TIME, self.return_delay)
        self.poke(ct.DRIVE_MODE, self.drive_mode)
        self.poke(ct.OPERATING_MODE, ct.MODE_POSITION)
        self.poke(ct.PWM_LIMIT, ct.MAX_PWM_UNITS)
        if self.has_current:
            self.poke(ct.CURRENT_LIMIT, 1193)
        self.poke(ct.VELOCITY_LIMIT, 200 if self.has_current else 265)
        self.poke(ct.MAX_POSITION_LIMIT, 4095)
        self.poke(ct.MIN_POSITION_LIMIT, 0)
        self.poke(ct.TEMPERATURE_LIMIT, ct.FACTORY_TEMPERATURE_LIMIT_C)
        self.poke(ct.SHUTDOWN, ct.FACTORY_SHUTDOWN)
        self.table[13] = 2  # protocol type
        self.table[68] = 2  # status return level: answer everything
        self.poke(ct.GOAL_POSITION, int(self.position))
        self._refresh_present(0.0)

    @property
    def has_current(self) -> bool:
        return ct.has_current(self.model_number)

    @property
    def reply_delay_s(self) -> float:
        return self.table[ct.RETURN_DELAY_TIME.address] * ct.RETURN_DELAY_US_PER_UNIT * 1e-6

    @property
    def reversed(self) -> bool:
        return bool(self.table[ct.DRIVE_MODE.address] & ct.DRIVE_REVERSE)

    @property
    def time_profile(self) -> bool:
        return bool(self.table[ct.DRIVE_MODE.address] & ct.DRIVE_TIME_PROFILE)

    @property
    def joint_sign(self) -> int:
        """+1 where a rising tick turns the joint its positive way (Drive Mode as mounted)."""
        return 1 if self.reversed == self.mounted_reversed else -1

    # -- raw table access (little endian) --
    def peek(self, reg: ct.Register) -> int:
        return int.from_bytes(self.table[reg.address : reg.address + reg.size], "little")

    def poke(self, reg: ct.Register, value: int) -> None:
        value = ct.to_unsigned(int(value), reg.size)
        self.table[reg.address : reg.address + reg.size] = value.to_bytes(reg.size, "little")

    @property
    def torque(self) -> bool:
        return self.table[ct.TORQUE_ENABLE.address] == 1

    # -- physics --
    def update(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        dt = max(0.0, now - self._last_update)
        self._last_update = now
        if not self.torque or dt == 0.0:
            self._velocity = 0.0 if not self.torque else self._velocity
            self._refresh_present(self._velocity)
            return
        if self.mode == ct.MODE_PWM:
            self._pwm_step(dt)
        else:
            self._position_step(dt, now)
            self._stop_at_block()
        self.min_seen = min(self.min_seen, self.position)
        self.max_seen = max(self.max_seen, self.position)
        self.peak_speed_tick_s = max(self.peak_speed_tick_s, abs(self._velocity))
        self._heat(dt)
        self._refresh_present(self._velocity)

    def _heat(self, dt: float) -> None:
        """The winding warms while powered; at Temperature Limit the firmware flags an
        overheating error, and drops torque if Shutdown has that bit."""
        self.temperature_c += self.heating_c_per_s * dt
        if self.temperature_c >= self.peek(ct.TEMPERATURE_LIMIT):
            self.raise_error(1 << 2)

    def raise_error(self, bits: int) -> None:
        """A hardware error as the firmware flags it: Hardware Error Status (so every status
        packet carries the alert bit), and torque off if Shutdown has one of its bits."""
        self.poke(ct.HARDWARE_ERROR_STATUS, self.peek(ct.HARDWARE_ERROR_STATUS) | bits)
        if bits & self.peek(ct.SHUTDOWN):
            self.table[ct.TORQUE_ENABLE.address] = 0
            self._velocity = 0.0

    def block(self, tick: float | None) -> None:
        """Something stops the shaft at `tick` (None: freed), on the side it is on now."""
        self.update()
        self.blocked_at = tick
        self._block_side = 1.0 if tick is None or self.position >= tick else -1.0

    def _stop_at_block(self) -> None:
        """The shaft stops where something blocks it, and pushes there with its current limit
        while its goal lies beyond."""
        b, side = self.blocked_at, self._block_side
        self._pushing = False
        if b is None:
            return
        if (self.position - b) * side < 0:
            self.position, self._velocity = b, 0.0
        goal = ct.to_signed(self.peek(ct.GOAL_POSITION), 4)
        self._pushing = self.position == b and (goal - b) * side < 0

    def _position_step(self, dt: float, now: float) -> None:
        goal: float = ct.to_signed(self.peek(ct.GOAL_POSITION), 4)
        if self.sag_ticks and self.peek(ct.POSITION_I_GAIN) == 0:
            goal += self.joint_sign * self.sag_ticks  # gravity wins the last few ticks
        if self.time_profile:
            self._timed_step(dt, now, goal)
            return
        speed = self.max_speed_tick_s
        profile = self.peek(ct.PROFILE_VELOCITY)
        if profile:
            speed = min(speed, profile * ct.RPM_PER_VELOCITY_UNIT / 60 * ct.TICKS_PER_REV)
        if self.obstacle_tick is not None and self._blocked(goal):
            goal = self.obstacle_tick  # the handle stops the closing fingers
        error = goal - self.position
        accel_units = self.peek(ct.PROFILE_ACCELERATION)
        if accel_units:  # a trapezoid: brake in time, and change speed at most a*dt
            accel = accel_units * ct.RPM2_PER_ACCEL_UNIT / 3600 * ct.TICKS_PER_REV
            want = math.copysign(min(speed, math.sqrt(2 * accel * abs(error))), error)
            v = self._velocity + max(-accel * dt, min(accel * dt, want - self._velocity))
            step = v * dt
            if error == 0 or (step * error > 0 and abs(step) >= abs(error)):
                step, v = error, 0.0  # arrived (or would pass it): stop on the goal
        else:
            step = max(-speed * dt, min(speed * dt, error))
            v = step / dt
        self._velocity = v
        self.position += step

    def _timed_step(self, dt: float, now: float, goal: float) -> None:
        """Time-based profile: the move from where the goal was written takes Profile Velocity
        ms, with Profile Acceleration ms (at most half of it) to speed up and to slow down; 0
        is as fast as the motor turns. The motor's own top speed still caps it."""
        total = self.peek(ct.PROFILE_VELOCITY) / 1000.0
        t0, start = self._move
        t = now - t0
        if total <= 0 or t >= total:
            target = goal
        else:
            ramp = min(self.peek(ct.PROFILE_ACCELERATION) / 1000.0, total / 2)
            peak = 1.0 / (total - ramp)  # of the distance, per second
            if t < ramp:
                s = 0.5 * peak / ramp * t * t
            elif t < total - ramp:
                s = peak * (t - ramp / 2)
            else:
                s = 1.0 - 0.5 * peak / ramp * (total - t) ** 2 if ramp else 1.0
            target = start + s * (goal - start)
        cap = self.max_speed_tick_s * dt
        step = max(-cap, min(cap, target - self.position))
        self._velocity = step / dt
        self.position += step

    def _pwm_step(self, dt: float) -> None:
        """PWM mode: the motor turns at a speed proportional to Goal PWM, no goal held (and no
        position limit), until an object stops it."""
        pwm = ct.to_signed(self.peek(ct.GOAL_PWM), 2)
        pwm = max(-self.peek(ct.PWM_LIMIT), min(self.peek(ct.PWM_LIMIT), pwm))
        step = pwm / ct.MAX_PWM_UNITS * self.max_speed_tick_s * dt
        if self.obstacle_tick is not None and step < 0 and self.position >= self.obstacle_tick:
            step = max(step, self.obstacle_tick - self.position)
        self._velocity = step / dt
        self.position += step

    @property
    def mode(self) -> int:
        return self.table[ct.OPERATING_MODE.address]

    def _blocked(self, goal: float) -> bool:
        """Closing (toward lower ticks) onto the obstacle from its open side."""
        return (
            self.obstacle_tick is not None
            and self.mode == ct.MODE_CURRENT_BASED_POSITION
            and self.position >= self.obstacle_tick - 0.5
            and goal < self.obstacle_tick
        )

    @property
    def pressing(self) -> bool:
        """Stopped on the obstacle with the goal (or the PWM) beyond it."""
        if not self.torque or self.obstacle_tick is None:
            return False
        if abs(self.position - self.obstacle_tick) >= 0.5:
            return False
        if self.mode == ct.MODE_PWM:
            return ct.to_signed(self.peek(ct.GOAL_PWM), 2) < 0
        goal = ct.to_signed(self.peek(ct.GOAL_POSITION), 4)
        return self._blocked(goal)

    def _refresh_present(self, velocity_tick_s: float) -> None:
        self.poke(ct.PRESENT_POSITION, round(self.position))
        rpm = velocity_tick_s / ct.TICKS_PER_REV * 60
        self.poke(ct.PRESENT_VELOCITY, round(rpm / ct.RPM_PER_VELOCITY_UNIT))
        current = 0
        if self.torque:
            current = round(velocity_tick_s / 100.0) + self.extra_current  # to move, to push
            if self._pushing and self.has_current:
                goal = ct.to_signed(self.peek(ct.GOAL_POSITION), 4)
                current = round(math.copysign(self.peek(ct.CURRENT_LIMIT), goal - self.position))
            elif self.pressing and self.mode == ct.MODE_PWM:
                pwm = abs(ct.to_signed(self.peek(ct.GOAL_PWM), 2))
                current = -round(1000 * pwm / ct.MAX_PWM_UNITS)  # Present Load, 0.1 %
            elif self.pressing:
                limit = min(self.peek(ct.GOAL_CURRENT), self.peek(ct.CURRENT_LIMIT))
                current = -limit  # pressing in the closing direction
        self.poke(ct.PRESENT_CURRENT, current)
        self.poke(ct.PRESENT_INPUT_VOLTAGE, self.voltage_dv)
        self.poke(ct.PRESENT_TEMPERATURE, round(self.temperature_c))

    # -- instructions --
    def _absent(self, address: int, end: int) -> bool:
        return not self.has_current and any(a in _XL430_ABSENT for a in range(address, end))

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if address + length > ct.TABLE_SIZE or length == 0:
            return p.ERR_ACCESS, b""
        if self._absent(address, address + length):
            return p.ERR_ACCESS, b""  # an address this model does not define
        self.update()
        return 0, bytes(self.table[address : address + length])

    def write(self, address: int, data: bytes) -> int:
        end = address + len(data)
        if end > ct.TABLE_SIZE or not data:
            return p.ERR_ACCESS
        if any(a in _READ_ONLY for a in range(address, end)) or self._absent(address, end):
            return p.ERR_ACCESS
        if address < ct.EEPROM_END and self.torque:
            return p.ERR_ACCESS  # EEPROM is locked while torque is on
        self.update()
        before = bytes(self.table)
        was_reversed = self.reversed
        self.table[address:end] = data
        if self.mode not in ct.MODEL_MODES.get(self.model_number, ct.OPERATING_MODES):
            self.table[:] = before
            return p.ERR_DATA_RANGE
        if self.reversed != was_reversed:
            # the same shaft, read the other way round
            self.position = float(ct.TICKS_PER_REV) - self.position
            self.poke(ct.GOAL_POSITION, round(self.position))
        offset = ct.HOMING_OFFSET
        if address < offset.address + offset.size and end > offset.address:
            old_offset = ct.to_signed(int.from_bytes(before[20:24], "little"), 4)
            shift = ct.to_signed(self.peek(offset), 4) - old_offset
            self.position += shift  # the same shaft, read from another zero
            self.poke(ct.GOAL_POSITION, round(self.position))
        if address <= ct.TORQUE_ENABLE.address < end:
            if self.table[ct.TORQUE_ENABLE.address] > 1:
                self.table[:] = before
                return p.ERR_DATA_RANGE
            if self.torque and self.peek(ct.HARDWARE_ERROR_STATUS):
                self.table[:] = before  # the firmware refuses torque until a reboot
                return p.ERR_RESULT_FAIL
            if self.torque and not before[ct.TORQUE_ENABLE.address]:
                # torque on: the goal becomes the present position, as on the real servo
                self.poke(ct.GOAL_POSITION, round(self.position))
                self._velocity = 0.0
        if address < ct.GOAL_POSITION.address + 4 and end > ct.GOAL_POSITION.address:
            goal = ct.to_signed(self.peek(ct.GOAL_POSITION), 4)
            lo, hi = self.peek(ct.MIN_POSITION_LIMIT), self.peek(ct.MAX_POSITION_LIMIT)
            # only position mode refuses a goal past the limits (e-Manual): 4, 5 and 16 do not
            if self.mode == ct.MODE_POSITION and not lo <= goal <= hi:
                self.table[:] = before
                return p.ERR_DATA_LIMIT
            self._move = (time.monotonic(), self.position)  # a time-based move starts here
            by_goal = self.table[ct.DRIVE_MODE.address] & ct.DRIVE_TORQUE_ON_BY_GOAL
            if by_goal and not self.torque and not self.peek(ct.HARDWARE_ERROR_STATUS):
                self.table[ct.TORQUE_ENABLE.address] = 1
        return 0

    def reboot(self) -> None:
        self.poke(ct.HARDWARE_ERROR_STATUS, 0)
        self.table[ct.TORQUE_ENABLE.address] = 0

    @property
    def status_error(self) -> int:
        return p.ERR_ALERT if self.peek(ct.HARDWARE_ERROR_STATUS) else 0


class ServoBusEmulator:
    """Servos on a pseudo-terminal. Use as a context manager; `port` is the device path."""

    def __init__(self, servos: Iterable[EmulatedServo], baudrate: int = 1_000_000) -> None:
        self.servos: dict[int, EmulatedServo] = {s.dxl_id: s for s in servos}
        self.baudrate = baudrate
        self.master_fd, self._slave_fd = pty.openpty()
        tty.setraw(self._slave_fd)  # no echo or line discipline before the SDK opens it
        self.port = os.ttyname(self._slave_fd)
        self.packets_seen = 0
        self.last_packet_at = 0.0  # time.monotonic() of the latest instruction packet
        self.log: list[p.Packet] = []  # the latest packets (the log keeps 1000-2000)
        self.sync_writes: collections.Counter[int] = collections.Counter()  # by address
        # (time.monotonic(), ID, "torque on" | "torque off", present tick): the order in which
        # the arm was parked and let go
        self.events: list[tuple[float, int, str, int]] = []
        self._corrupt = 0
        self._late: collections.deque[bytes] = collections.deque()
        self._triggers: list[tuple[int, Callable[[], None]]] = []
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="dxl-emulator", daemon=True)
        self._unplugged = False

    # -- lifecycle --
    def start(self) -> ServoBusEmulator:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        for fd in (self.master_fd, self._slave_fd):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> ServoBusEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def serving(self) -> bool:
        return self._thread.is_alive()

    # -- faults --
    def silence(self, ids: Iterable[int], silent: bool = True) -> None:
        with self._lock:
            for i in ids:
                self.servos[i].silent = silent

    def corrupt_next(self, n: int) -> None:
        """Break the CRC of the next `n` status packets."""
        with self._lock:
            self._corrupt = n

    def late_reply(self, dxl_id: int, data: bytes) -> None:
        """Before the next answer, a status of `dxl_id` carrying `data`: the reply to an earlier
        request that the host gave up on, arriving late (a loaded host, a retry)."""
        with self._lock:
            self._late.append(p.build_status(dxl_id, 0, data))

    def set_hardware_error(self, dxl_id: int, bits: int) -> None:
        """The firmware flags `bits` (and drops torque if Shutdown has one: factory overload,
        overheating and electrical shock do)."""
        with self._lock:
            servo = self.servos[dxl_id]
            servo.update()
            was = servo.torque
            servo.raise_error(bits)
            if was and not servo.torque:
                self.events.append((time.monotonic(), dxl_id, "torque off", round(servo.position)))

    def block(self, dxl_id: int, tick: float | None) -> None:
        """Something stops servo `dxl_id`'s shaft at `tick` (None: it is freed)."""
        with self._lock:
            self.servos[dxl_id].block(tick)

    def hold_at(self, ticks: dict[int, int]) -> None:
        """Servos left powered at these ticks, holding them (an arm left up by a killed run)."""
        with self._lock:
            for i, tick in ticks.items():
                servo = self.servos[i]
                servo.update()
                servo.position = float(tick)
                servo.poke(ct.GOAL_POSITION, tick)
                servo.table[ct.TORQUE_ENABLE.address] = 1

    def after_seconds(self, seconds: float, action: Callable[[], None]) -> None:
        """Run `action` (under the emulator's lock) `seconds` from now: a servo that faults
        after a while, whatever the host is doing."""

        def fire() -> None:
            with self._lock:
                action()

        timer = threading.Timer(seconds, fire)
        timer.daemon = True
        timer.start()

    def after_packets(self, n: int, action: Callable[[], None]) -> None:
        """Run `action` once the emulator has seen `n` more instruction packets."""
        with self._lock:
            self._triggers.append((self.packets_seen + n, action))

    def unplug(self) -> None:
        """The adapter disappears: later reads on the slave fail (EIO), as a pulled USB cable."""
        with self._lock:
            self._unplugged = True
            with contextlib.suppress(OSError):
                os.close(self.master_fd)

    def torque_enabled(self) -> dict[int, int]:
        with self._lock:
            return {i: s.table[ct.TORQUE_ENABLE.address] for i, s in self.servos.items()}

    # -- the serving thread --
    def host_baudrate(self) -> int | None:
        try:
            speed = termios.tcgetattr(self._slave_fd)[5]
        except termios.error:
            return None
        return _TERMIOS_BAUD.get(speed)

    def _serve(self) -> None:
        parser = p.PacketParser()
        while not self._stop.is_set() and not self._unplugged:
            try:
                ready, _, _ = select.select([self.master_fd], [], [], 0.02)
                if not ready:
                    continue
                data = os.read(self.master_fd, 4096)
            except OSError:
                return
            host = self.host_baudrate()
            if host is not None and host != self.baudrate:
                continue  # framing errors on the servos' side: nothing is understood
            for packet in parser.feed(data):
                with self._lock:
                    replies = self._handle(packet)
                # Return Delay Time: each servo waits, then answers. Its delay counts from the
                # bus going quiet, so a host that oversleeps one does not push back the rest
                due = time.monotonic()
                for delay, reply in replies:
                    due += delay
                    if (wait := due - time.monotonic()) > 0:
                        time.sleep(wait)
                    try:
                        os.write(self.master_fd, reply)
                    except OSError:
                        return

    def _handle(self, packet: p.Packet) -> list[tuple[float, bytes]]:
        self.packets_seen += 1
        self.last_packet_at = time.monotonic()
        self.log.append(packet)
        if len(self.log) > 2000:
            del self.log[:1000]
        due = [t for t in self._triggers if t[0] <= self.packets_seen]
        self._triggers = [t for t in self._triggers if t[0] > self.packets_seen]
        for _, action in due:
            action()
        if self._unplugged:
            return []
        torque = {i: s.torque for i, s in self.servos.items()}
        replies = self._answer(packet)
        now = time.monotonic()
        for i, servo in self.servos.items():
            if servo.torque != torque[i]:
                on = "torque on" if servo.torque else "torque off"
                self.events.append((now, i, on, round(servo.position)))
        out = [(0.0, self._late.popleft())] if self._late and replies else []
        for reply in replies:
            if self._corrupt > 0:
                self._corrupt -= 1
                reply = reply[:-1] + bytes([reply[-1] ^ 0x5A])
            out.append((self.servos[reply[4]].reply_delay_s if reply[4] in self.servos else 0.0,
                        reply))  # fmt: skip
        return out

    def torque_off_positions(self) -> dict[int, int]:
        """Where each servo was when its torque last went off (from `events`)."""
        with self._lock:
            return {i: tick for _, i, what, tick in self.events if what == "torque off"}

    def _answer(self, packet: p.Packet) -> list[bytes]:
        inst, params = packet.instruction, packet.params
        if packet.dxl_id == p.BROADCAST_ID:
            if not packet.crc_ok:
                return []
            if inst == p.INST_SYNC_WRITE:
                self._sync_write(params)
                return []
            if inst == p.INST_SYNC_READ:
                return self._sync_read(params)
            if inst == p.INST_PING:
                return [self._ping(s) for s in self._answering(self.servos)]
            return []
        servo = self.servos.get(packet.dxl_id)
        if servo is None or servo.silent:
            return []
        if not packet.crc_ok:
            return [p.build_status(servo.dxl_id, p.ERR_CRC | servo.status_error)]
        if inst == p.INST_PING:
            return [self._ping(servo)]
        if inst == p.INST_READ and len(params) == 4:
            address, length = (
                int.from_bytes(params[:2], "little"),
                int.from_bytes(params[2:], "little"),
            )
            err, data = servo.read(address, length)
            return [p.build_status(servo.dxl_id, err | servo.status_error, data)]
        if inst == p.INST_WRITE and len(params) > 2:
            err = servo.write(int.from_bytes(params[:2], "little"), params[2:])
            return [p.build_status(servo.dxl_id, err | servo.status_error)]
        if inst == p.INST_REBOOT:
            servo.reboot()
            return [p.build_status(servo.dxl_id, 0)]
        return [p.build_status(servo.dxl_id, p.ERR_INSTRUCTION | servo.status_error)]

    def _answering(self, ids: Iterable[int]) -> list[EmulatedServo]:
        return [self.servos[i] for i in ids if i in self.servos and not self.servos[i].silent]

    @staticmethod
    def _ping(servo: EmulatedServo) -> bytes:
        params = servo.model_number.to_bytes(2, "little") + bytes([servo.firmware])
        return p.build_status(servo.dxl_id, servo.status_error, params)

    def _sync_read(self, params: bytes) -> list[bytes]:
        address, length = (
            int.from_bytes(params[:2], "little"),
            int.from_bytes(params[2:4], "little"),
        )
        replies = []
        for servo in self._answering(params[4:]):
            err, data = servo.read(address, length)
            replies.append(p.build_status(servo.dxl_id, err | servo.status_error, data))
        return replies

    def _sync_write(self, params: bytes) -> None:
        address, length = (
            int.from_bytes(params[:2], "little"),
            int.from_bytes(params[2:4], "little"),
        )
        self.sync_writes[address] += 1
        body = params[4:]
        for k in range(0, len(body) - length, length + 1):
            servo = self.servos.get(body[k])
            if servo is not None and not servo.silent:
                servo.write(address, body[k + 1 : k + 1 + length])


def rx150_servos(
    model_number: int = ct.XM430_W350,
    servos: str = "paper",
    drive_modes_set: bool = True,
    sag: bool = True,
) -> list[EmulatedServo]:
    """The six servos of the ReactorX-150, IDs 1-6, all at their centre tick.

    `servos`: "paper" (six XM430-W350, as the paper's arm) or "stock" (XL430-W250 on IDs 4-6,
    as Interbotix ships it). `drive_modes_set`: Drive Mode 1 on the reversed joints (as
    Interbotix configures them); False: factory 0 everywhere (a fresh replacement servo).
    Return Delay Time is the factory 500 us either way; `sag`: gravity on the arm joints.
    """
    out = []
    for i in range(1, 7):
        model = ct.XL430_W250 if servos == "stock" and i >= 4 else model_number
        rev = i in RX150_REVERSED
        out.append(
            EmulatedServo(
                dxl_id=i,
                model_number=model,
                drive_mode=ct.DRIVE_REVERSE if rev and drive_modes_set else 0,
                mounted_reversed=rev,
                sag_ticks=RX150_SAG_TICKS.get(i, 0.0) if sag else 0.0,
                # an XL430 (no-load 61 rpm at 12 V) turns faster than an XM430-W350
                max_speed_tick_s=4100.0 if model == ct.XL430_W250 else 3000.0,
            )
        )
    return out


def main() -> None:
    """`python -m backends.hardware.emulator`: serve an emulated RX150 until Ctrl-C."""
    import argparse

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--baud", type=int, default=1_000_000, help="the servos' rate")
    parser.add_argument("--missing", type=int, nargs="*", default=[], help="IDs that stay silent")
    parser.add_argument("--model", type=int, default=None, help="model number of ID 4")
    parser.add_argument("--servos", choices=("paper", "stock"), default="paper")
    args = parser.parse_args()
    servos = rx150_servos(servos=args.servos)
    if args.model is not None:
        servos[3] = EmulatedServo(dxl_id=4, model_number=args.model, mounted_reversed=True)
    with ServoBusEmulator(servos, baudrate=args.baud) as emu:
        emu.silence(args.missing)
        print(
            f"emulated ReactorX-150 on {emu.port} at {args.baud} bps (Ctrl-C to stop)", flush=True
        )
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
