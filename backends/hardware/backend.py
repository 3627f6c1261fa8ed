"""`HardwareBackend`: the Backend verbs on the ReactorX-150, the GelSight and the angle camera.

Safety is the frame around everything. The RX150 has no brakes: torque off with the arm up
drops it onto the GelSight and the object. One rule (`safety.py`): never drop a raised arm
that can still hold. Every verb runs inside `_guarded`, and any error ends in `_stop`:
- a servo that faulted or went silent loses torque alone (its firmware has dropped it
  already); if it is the shoulder or the elbow, every other joint holds where it is;
- otherwise the healthy joints park: torque held, the servos' own slow profile (in the units
  Drive Mode says they use) to the sleep pose, then torque off once they have arrived;
- a park that cannot arrive (a blocked joint, a refused goal, a failed read) holds where it
  is (goal := present) and names the joint; a dead adapter leaves the servos holding their
  last goals, since nothing can be told to them.
Ctrl-C, SIGTERM and SIGHUP stop the same way; any of them during a park is held back.
A LimitError (a command refused before anything was sent) leaves the rig as it was, powered.
Nothing is opened by the constructor: `connect()` (or `with`, or the first verb) opens the
cameras, then the bus, and configures the servos (`_configure`: EEPROM written only where it
differs and only on a servo at rest, Drive Mode's direction refused if it differs, profiles,
limits), then powers them holding where they are. Every goal continues from the last goal
commanded, never from the present position (a P-controlled joint sits below its goal under
gravity, and would sag further at every move). `close()` (also registered with atexit)
parks the arm when it is healthy.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import time
import weakref
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass

import numpy as np

from backends.base import (
    AngleReading,
    Backend,
    BackendError,
    Feedback,
    ObjectSpec,
    TactileReading,
    Trajectory,
    TrajectoryResult,
    TrialState,
    hold_last,
)
from backends.hardware import control_table as ct
from backends.hardware.angle import ArucoAngleSensor
from backends.hardware.bus import BusError, DynamixelBus, PortLostError, ServoFaultError
from backends.hardware.calibration import (
    ARM_JOINTS,
    GRIPPER,
    JOINT_IDS,
    SERVO_MODELS,
    Calibration,
)
from backends.hardware.config import HardwareConfig
from backends.hardware.executor import Execution, Guards, TimingStats, run_plan
from backends.hardware.gelsight import CameraSettings, GelSight, LatestFrame
from backends.hardware.kinematics import ArmGeometry
from backends.hardware.motion import (
    JointPlan,
    LimitError,
    check_gripper,
    gripper_range_ticks,
    plan,
)
from backends.hardware.safety import (
    LOAD_BEARING,
    SLEEP_POSE,
    ParkError,
    StopSignal,
    describe,
    hold,
    install_stop_signals,
    lost_servos,
    profile_units,
    restore_signals,
    signals_held,
)

log = logging.getLogger(__name__)

# Profile Velocity and Acceleration (and Velocity Limit) sit this far above the planner's top
# speed and acceleration: a servo at its profile's cap cannot make up a host stall, and the
# following-error guard then stops a healthy swing (seen in CI at 4.14 of 4.4 rad/s)
PROFILE_HEADROOM = 1.25
# park before the firmware's overheating shutdown: at Temperature Limit less this; a stalled
# XM430 warms by well under 1 deg C/s, so the margin leaves a slow park its time
TEMPERATURE_MARGIN_C = 8
# the stock XL430 gripper's PWM Limit at most (Interbotix's gripper_pressure_upper_limit)
MAX_GRIPPER_PWM = 350 / ct.MAX_PWM_UNITS
# a parking joint that has moved less than this for STUCK_S while away from its goal is stuck
STUCK_TICKS, STUCK_S = 3, 1.0


@dataclass
class HardwareTrajectoryResult(TrajectoryResult):
    """A TrajectoryResult with the loop timing that the real rig achieved."""

    timing: TimingStats | None = None


def _weak_close(ref: weakref.ReferenceType) -> None:
    backend = ref()
    if backend is not None:
        backend.close()


class HardwareBackend(Backend):
    name = "hardware"

    def __init__(
        self,
        config: HardwareConfig,
        *,
        gelsight: GelSight | None = None,
        angle_sensor: ArucoAngleSensor | None = None,
        angle_frames: Callable[[], np.ndarray] | None = None,  # -> an image, for tests
    ) -> None:
        self.config = config
        self.calibration = (
            Calibration.load(config.calibration) if config.calibration else Calibration()
        )
        self.geometry = ArmGeometry()
        self.models = SERVO_MODELS[config.servos]
        self.bus = DynamixelBus(
            config.port,
            JOINT_IDS,
            config.baudrate,
            config.latency_ms,
            config.retries,
            expected_model=self.models,
            arm=config.servos,
        )
        self.gripper_id = JOINT_IDS[GRIPPER]
        self.arm_ids = [JOINT_IDS[n] for n in ARM_JOINTS]
        # the stock XL430 gripper has no current-based mode: PWM, with a PWM limit (Interbotix)
        self.pwm_gripper = self.models[self.gripper_id] == ct.XL430_W250
        self.pwm_limit = config.gripper_pwm_limit if self.pwm_gripper else None
        if self.pwm_limit is not None and self.pwm_limit > MAX_GRIPPER_PWM:
            raise BackendError(
                f"gripper_pwm_limit {self.pwm_limit:g} is over {MAX_GRIPPER_PWM:.3f} (350 of "
                "885, Interbotix's gripper_pressure_upper_limit): the XL430 gripper would "
                "overload holding an object for seconds"
            )
        self.last_timing: TimingStats | None = None
        self.last_stop: str | None = None  # how the last stop ended, for its error line
        self._healthy = False
        self._signals: dict[int, object] = {}  # the SIGTERM/SIGHUP handlers to restore
        self._temperature_limits: dict[int, int] = {}  # servo ID -> park at this, deg C
        self._grasp_width: float | None = None
        self._goal: dict[int, int] = {}  # the last Goal Position commanded to each servo
        self._profile: tuple[int, int] | None = None  # (velocity, acceleration) units written
        self.gelsight = gelsight
        self.angle_sensor = angle_sensor
        self._angle_frames = angle_frames
        self._angle_camera: LatestFrame | None = None

    # -- lifecycle --
    def _connect(self) -> None:
        config = self.config
        try:
            # the cameras first: one that gives no frames is refused before a servo is powered
            if self.gelsight is None and config.camera is not None:
                self.gelsight = GelSight(
                    config.camera,
                    *config.grid,
                    dot_diameter_px=config.dot_diameter_px,
                    settings=CameraSettings.from_config(config),
                )
            if self._angle_frames is None and config.angle_camera is not None:
                self._angle_camera = LatestFrame.open(config.angle_camera)
                self._angle_frames = self._angle_camera.read
        except BaseException:
            self._close_cameras()
            raise
        powered: list[int] = []  # the servos this connect turned on
        try:
            self._check_sleep_pose()
            self.bus.open()
            self.bus.require_all()
            self._check_rate()
            self._configure(powered)
            if self.angle_sensor is None and self._angle_frames is not None:
                self.angle_sensor = ArucoAngleSensor(
                    config.object_tag, config.gripper_tag, config.angle_sign
                )
            self._healthy = True
        except BaseException:
            # refused at connect: leave torque as it was found (a held arm must not drop
            # because a register was wrong); only what this connect powered goes back off
            for i in powered:
                with contextlib.suppress(BusError):
                    self.bus.write(i, ct.TORQUE_ENABLE, 0)
            self.bus.close(torque_off=False)
            self._close_cameras()
            raise
        self._signals = install_stop_signals()
        atexit.register(_weak_close, weakref.ref(self))

    # -- configuration --
    def _configure(self, powered: list[int]) -> None:
        """What Interbotix and LeRobot configure, checked and written only where it differs
        and only on a servo at rest; then torque on, each servo holding the goal it had (or
        where it is, if unpowered). `powered` gets the IDs this turned on."""
        cal, config, bus = self.calibration, self.config, self.bus
        self._check_drive_modes()
        torque = {i: bus.read(i, ct.TORQUE_ENABLE) for i in JOINT_IDS.values()}
        pending: dict[int, list[tuple[ct.Register, int, int]]] = {}  # (register, have, want)
        for i, regs in self._eeprom_plan().items():
            found = [(r, bus.read(i, r), ct.to_unsigned(v, r.size)) for r, v in regs]
            if diff := [(r, h, w) for r, h, w in found if h != w]:
                pending[i] = diff
        if held := [i for i in pending if torque[i]]:
            said = "; ".join(
                f"ID {i} ({bus.ids[i]}): " + ", ".join(_eeprom_change(r, h, w) for r, h, w in d)
                for i, d in pending.items()
                if i in held
            )
            raise BackendError(
                f"servos on {bus.port_name} hold torque and their EEPROM needs writing ({said}); "
                "torque off would drop the arm: run `swingctl hw park` first"
            )
        for i, diff in pending.items():
            for reg, was, want in diff:
                log.info("servo ID %d: %s", i, _eeprom_change(reg, was, want))
                bus.write_eeprom(i, reg, want)
        for i in JOINT_IDS.values():
            # a watchdog error left by another tool refuses every goal until it is cleared
            bus.ensure(i, ct.BUS_WATCHDOG, 0)
            limit = bus.read(i, ct.TEMPERATURE_LIMIT)
            self._temperature_limits[i] = limit - TEMPERATURE_MARGIN_C
        bus.alerts.clear()
        # goals: a powered servo keeps the goal it holds; an unpowered one holds where it is
        rows = bus.sync_read([ct.GOAL_POSITION, ct.PRESENT_POSITION], JOINT_IDS.values())
        for i, row in rows.items():
            goal = row[ct.GOAL_POSITION] if torque[i] else row[ct.PRESENT_POSITION]
            if i == self.gripper_id:
                goal = max(self._gripper_lo, min(self._gripper_hi, goal))
            if not torque[i]:
                bus.write(i, ct.GOAL_POSITION, goal)
            self._goal[i] = goal
        if self.pwm_gripper:
            bus.write(self.gripper_id, ct.GOAL_PWM, 0)
        else:
            bus.write(self.gripper_id, ct.GOAL_CURRENT, cal.gripper.current_limit_units // 2)
        self._set_profile(config.max_joint_speed_rad_s, config.max_joint_accel_rad_s2)
        for i in JOINT_IDS.values():
            if not torque[i]:
                powered.append(i)
                bus.write(i, ct.TORQUE_ENABLE, 1)

    def _check_sleep_pose(self) -> None:
        """A park must be able to arrive: the sleep pose inside every calibrated limit (and
        so inside the position limits written from them, which refuse a goal past them)."""
        for name, q in SLEEP_POSE.items():
            c = self.calibration.joint(name)
            if not c.min_rad - 1e-9 <= q <= c.max_rad + 1e-9:
                raise BackendError(
                    f"the sleep pose's {name} ({math.degrees(q):.1f} deg) is outside its "
                    f"calibrated limits [{math.degrees(c.min_rad):.1f}, "
                    f"{math.degrees(c.max_rad):.1f}] deg: a park could not arrive; recalibrate "
                    "(`swingctl hw calibrate`) with the joint's stop beyond its sleep angle"
                )

    @property
    def _gripper_lo(self) -> int:
        return gripper_range_ticks(self.calibration)[0]

    @property
    def _gripper_hi(self) -> int:
        return gripper_range_ticks(self.calibration)[1]

    def _check_rate(self) -> None:
        """Refuse an adapter whose latency timer leaves no room for a sync read in one period
        of the control loop (a 16 ms FTDI default against 100 Hz): every sample would be late,
        and the timing noise is what the paper found hurts the real rig most."""
        period_ms = 1000.0 / self.config.control_rate_hz
        wire_ms = (14 + 25 * len(JOINT_IDS)) * 10 / self.config.baudrate * 1000
        need = self.bus.latency_ms + wire_ms  # the return delays are set to 0 at connect
        if need >= period_ms:
            raise BackendError(
                f"{self.config.control_rate_hz:g} Hz is impossible on {self.bus.port_name}: its "
                f"USB latency timer is {self.bus.latency_ms:g} ms, and a sync read takes at least "
                f"{need:.1f} ms of the {period_ms:.0f} ms period; set the latency timer to 1 ms "
                "(docs/hardware.md: a udev rule), or `latency_ms` if it already is"
            )

    def _check_drive_modes(self, skip: Collection[int] = ()) -> None:
        """Drive Mode bit 0 (direction) as the calibration says, or refuse: a servo reading
        the other way round would move mirrored. The profile bit is read before every park
        and cleared at connect."""
        bus = self.bus
        wrong = []
        for name, dxl_id in JOINT_IDS.items():
            if dxl_id in skip:
                continue
            want = self.calibration.joint(name).reverse if name != GRIPPER else False
            have = bus.read(dxl_id, ct.DRIVE_MODE)
            if bool(have & ct.DRIVE_REVERSE) != want:
                wrong.append(
                    f"ID {dxl_id} ({name}) has Drive Mode {have} "
                    f"({'reverse' if have & ct.DRIVE_REVERSE else 'normal'}), the calibration "
                    f"expects {'reverse (1)' if want else 'normal (0)'}"
                )
        if wrong:
            raise BackendError(
                f"servo directions on {bus.port_name} differ from the calibration: "
                + "; ".join(wrong)
                + ": run `swingctl hw calibrate` (it sets Drive Mode as Interbotix's rx150) "
                "or set it in Dynamixel Wizard; nothing was moved"
            )

    def _eeprom_plan(self) -> dict[int, list[tuple[ct.Register, int]]]:
        """Each servo's EEPROM settings: Return Delay Time 0, Drive Mode (velocity-based
        profile, no torque on by goal update), Homing Offset 0 (the calibration's zero is the
        raw tick), Shutdown and Temperature Limit at the factory's, Operating Mode, Velocity
        Limit, Current (XM430) or PWM Limit, position limits. Written with torque off, and
        only where they differ."""
        cal, config = self.calibration, self.config
        velocity_limit = ct.velocity_units(config.max_joint_speed_rad_s * PROFILE_HEADROOM)
        arm_current = round(config.arm_current_limit_a / ct.AMP_PER_CURRENT_UNIT)
        out: dict[int, list[tuple[ct.Register, int]]] = {}
        for name, dxl_id in JOINT_IDS.items():
            model = self.models[dxl_id]
            have_drive = self.bus.read(dxl_id, ct.DRIVE_MODE)
            regs: list[tuple[ct.Register, int]] = [
                (ct.RETURN_DELAY_TIME, 0),  # 500 us each reply at the factory's 250
                (ct.DRIVE_MODE, have_drive & ~(ct.DRIVE_TIME_PROFILE | ct.DRIVE_TORQUE_ON_BY_GOAL)),
                (ct.HOMING_OFFSET, 0),
                (ct.SHUTDOWN, ct.FACTORY_SHUTDOWN),
                (ct.TEMPERATURE_LIMIT, ct.FACTORY_TEMPERATURE_LIMIT_C),
                (ct.VELOCITY_LIMIT, velocity_limit),
            ]
            if name == GRIPPER:
                g = cal.gripper
                if self.pwm_gripper:
                    regs.append((ct.OPERATING_MODE, ct.MODE_PWM))
                    pwm = round(config.gripper_pwm_limit * ct.MAX_PWM_UNITS)
                    regs.append((ct.PWM_LIMIT, pwm))
                else:
                    regs.append((ct.OPERATING_MODE, ct.MODE_CURRENT_BASED_POSITION))
                    regs.append((ct.CURRENT_LIMIT, g.current_limit_units))
                # ignored by the firmware in modes 5 and 16: written for Dynamixel Wizard's
                # sake; the software checks every gripper goal against the same range
                lo, hi = self._gripper_lo, self._gripper_hi
            else:
                c = cal.joint(name)
                regs.append((ct.OPERATING_MODE, ct.MODE_POSITION))
                if ct.has_current(model):
                    regs.append((ct.CURRENT_LIMIT, min(1193, arm_current)))
                lo, hi = sorted((c.to_tick(c.min_rad), c.to_tick(c.max_rad)))
                lo, hi = max(0, lo), min(ct.TICKS_PER_REV - 1, hi)
            regs += [(ct.MIN_POSITION_LIMIT, lo), (ct.MAX_POSITION_LIMIT, hi)]
            out[dxl_id] = regs
        return out

    def _set_profile(self, speed_rad_s: float, accel_rad_s2: float) -> None:
        """Profile Velocity and Acceleration of every position-controlled servo, with headroom
        over the planner's limits: the servo shapes each goal's move with them, so a goal that
        jumps (a late sample's catch-up) never runs at full speed. Velocity-based: `_configure`
        has cleared Drive Mode's time-based bit before any move."""
        profile = (
            ct.velocity_units(speed_rad_s * PROFILE_HEADROOM),
            ct.accel_units(accel_rad_s2 * PROFILE_HEADROOM),
        )
        if profile == self._profile:
            return
        ids = self.arm_ids if self.pwm_gripper else list(JOINT_IDS.values())
        self.bus.sync_write(ct.PROFILE_ACCELERATION, {i: profile[1] for i in ids})
        self.bus.sync_write(ct.PROFILE_VELOCITY, {i: profile[0] for i in ids})
        self._profile = profile

    # -- safety --
    def park(self, skip: Collection[int] = ()) -> None:
        """Hold torque, go to the sleep pose at the slow park profile, then torque off; the
        servos in `skip` (faulted or silent) are left alone. A park that cannot arrive holds
        every powered joint where it is and raises ParkError naming the joint."""
        with signals_held():
            try:
                self._park(skip)
            except BaseException as exc:
                hold(self.bus, self._answering(skip), self._pwm_gripper_id)
                self.bus.close(torque_off=False)
                self._healthy = False
                reason = str(exc) if isinstance(exc, ParkError) else f"the park failed: {exc}"
                raise ParkError(
                    f"{reason}; every powered joint holds where it is: clear the way (or "
                    "support the arm), then `swingctl hw park`"
                ) from exc
            if self.pwm_gripper and self.gripper_id not in skip:
                self.bus.write(self.gripper_id, ct.GOAL_PWM, 0)
            for i in self._answering(skip):  # (a): at the sleep pose, arrived
                self.bus.write(i, ct.TORQUE_ENABLE, 0)
            self.bus.close(torque_off=False)
            self._healthy = False

    @property
    def _pwm_gripper_id(self) -> int | None:
        return self.gripper_id if self.pwm_gripper else None

    def _answering(self, skip: Collection[int]) -> list[int]:
        return [i for i in JOINT_IDS.values() if i not in skip]

    def park_now(self) -> str:
        """`swingctl hw park`: open the bus, check the servos' directions (a mirrored servo would
        park the wrong way), park from wherever the arm is, torque off. A servo that faulted
        or is missing is left alone, as in a stop; any refusal leaves torque as it was found.
        EEPROM is left as it is: a held arm must not lose torque for a register."""
        self._closed = True  # one use: nothing else runs on this backend
        self._check_sleep_pose()
        bus = self.bus
        bus.open()
        try:
            found, missing = bus.identify()
            if not found:
                raise BusError(bus.explain_silence())
            bus.refuse_foreign(found)
            lost = {i: "no answer" for i in missing}
            lost.update({s.dxl_id: s.error_text for s in found if s.hardware_error})
            self._check_drive_modes(skip=lost)
            self._refuse_if_load_bearing_lost(lost, "`hw park` cannot fold the arm")
            rows = bus.sync_read([ct.GOAL_POSITION], self._answering(lost))
            self._goal = {i: r[ct.GOAL_POSITION] for i, r in rows.items()}
        except BaseException:
            bus.close(torque_off=False)
            raise
        self.park(skip=lost)
        left = f" ({describe(bus, lost)} left alone: {_why(lost)})" if lost else ""
        return f"parked at the sleep pose on {bus.port_name}; torque off{left}"

    def _refuse_if_load_bearing_lost(self, lost: dict[int, str], what: str) -> None:
        """With the shoulder or the elbow limp, the others hold where they are (and say so)."""
        bearing = [i for i in lost if self.bus.ids.get(i) in LOAD_BEARING]
        if bearing:
            hold(self.bus, self._answering(lost), self._pwm_gripper_id)
            raise BackendError(
                f"with {describe(self.bus, bearing)} limp ({_why(lost, bearing)}) {what}, so "
                "every other powered joint holds where it is: support the arm, then `swingctl "
                "hw torque-off --yes` (`swingctl hw reboot` clears a hardware error)"
            )

    def _park(self, skip: Collection[int]) -> None:
        config, bus, cal = self.config, self.bus, self.calibration
        ids = [i for i in self.arm_ids if i not in skip]
        torque = bus.sync_read([ct.TORQUE_ENABLE], ids)
        for i in ids:
            if not torque[i][ct.TORQUE_ENABLE]:  # powered where it is, not at an old goal
                bus.write(i, ct.GOAL_POSITION, ct.to_signed(bus.read(i, ct.PRESENT_POSITION), 4))
                bus.write(i, ct.TORQUE_ENABLE, 1)
        if self.pwm_gripper and self.gripper_id not in skip:
            hold(bus, [self.gripper_id], self.gripper_id)  # at most a holding grip on the way
        sleep = {JOINT_IDS[n]: cal.joint(n).to_tick(q) for n, q in SLEEP_POSE.items()}
        sleep = {i: t for i, t in sleep.items() if i in ids}
        # the profile in the units each servo reads it in: a time-based one (the Interbotix
        # API leaves bit 2 set) takes Profile Velocity as milliseconds
        rows = bus.sync_read([ct.DRIVE_MODE], ids)
        where = bus.sync_read([ct.PRESENT_POSITION], ids)
        velocity, accel = {}, {}
        for i in ids:
            time_based = bool(rows[i][ct.DRIVE_MODE] & ct.DRIVE_TIME_PROFILE)
            far = abs(sleep[i] - where[i][ct.PRESENT_POSITION]) * ct.RAD_PER_TICK
            velocity[i], accel[i] = profile_units(
                time_based, far, config.park_speed_rad_s, config.park_accel_rad_s2
            )
        bus.sync_write(ct.PROFILE_ACCELERATION, accel)
        bus.sync_write(ct.PROFILE_VELOCITY, velocity)
        self._profile = None  # the next streamed move writes its own
        bus.sync_write(ct.GOAL_POSITION, sleep)
        self._goal.update(sleep)
        # a sync write has no status: a goal the servo refused (past its position limits) is
        # seen only by reading it back
        goals = bus.sync_read([ct.GOAL_POSITION], ids)
        refused = [i for i in ids if goals[i][ct.GOAL_POSITION] != sleep[i]]
        if refused:
            raise ParkError(
                f"{describe(bus, refused)} refused the sleep pose's goal (outside its position "
                "limits?)"
            )
        log.info("parking: to the sleep pose at %.2f rad/s", config.park_speed_rad_s)
        self._wait_arrival(sleep, timeout_s=config.park_timeout_s, settled=True)

    def _stop(self, exc: BaseException) -> str:
        """After a fault (or at close): the rule of `safety.py`. Returns what was done, for
        the error's line."""
        bus = self.bus
        if not bus.is_open:
            return self.last_stop or "the bus was already closed"
        with signals_held():  # a second signal must not turn a park into a drop
            try:
                lost = lost_servos(bus, list(JOINT_IDS.values()))
            except PortLostError:
                bus.close(torque_off=False)
                self._healthy = False
                self.last_stop = (
                    "the adapter is gone: every servo holds its last goal; reconnect it, then "
                    "`swingctl hw park`"
                )
                return self.last_stop
            except BusError:  # a noisy bus: the park's own reads will tell
                lost = {}
            for i in lost:  # (b): the servo that faulted (its firmware has, already)
                with contextlib.suppress(BusError):
                    bus.write(i, ct.TORQUE_ENABLE, 0)
            said = f"torque off on {describe(bus, lost)} alone ({_why(lost)}); " if lost else ""
            try:
                self._refuse_if_load_bearing_lost(lost, "a park would swing the arm down")
            except BackendError as held:
                bus.close(torque_off=False)
                self._healthy = False
                self.last_stop = f"{said}{held}"
                return self.last_stop
            try:
                self.park(skip=lost)
                self.last_stop = f"{said}parked at the sleep pose, then torque off"
            except ParkError as park_exc:
                self.last_stop = f"{said}{park_exc}"
            return self.last_stop

    @contextlib.contextmanager
    def _guarded(self, what: str) -> Iterator[None]:
        self._require_open(what)
        try:
            yield
        except LimitError:
            raise  # refused before anything was sent: the rig is as it was, keep it powered
        except (KeyboardInterrupt, StopSignal) as exc:  # Ctrl-C, SIGTERM, SIGHUP
            self._stop(exc)
            self._closed = True
            raise
        except Exception as exc:
            note = f" ({self._stop(exc)})"
            self._closed = True
            if isinstance(exc, BackendError):
                raise type(exc)(f"{exc}{note}") from exc
            raise BackendError(f"{what}: {exc}{note}") from exc

    def _disconnect(self) -> None:
        if self.bus.is_open:
            if self._healthy and self.config.sleep_on_close:
                stopped = self._stop(RuntimeError("close"))
                if not stopped.startswith("parked"):
                    log.error("closing: %s", stopped)
            else:  # never torque off a raised arm: it stays holding for `hw park`
                hold(self.bus, list(JOINT_IDS.values()), self._pwm_gripper_id)
                self.bus.close(torque_off=False)
                log.warning("the arm is left holding where it is: `swingctl hw park` folds it")
        restore_signals(self._signals)
        self._close_cameras()

    def _close_cameras(self) -> None:
        if self.gelsight is not None:
            self.gelsight.close()
        if self._angle_camera is not None:
            self._angle_camera.close()

    # -- motion --
    def _present(self) -> dict[int, int]:
        rows = self.bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
        return {i: r[ct.PRESENT_POSITION] for i, r in rows.items()}

    def _guards(self) -> Guards:
        config = self.config
        limits: dict[int, int] = {}
        for i in self.arm_ids:
            if ct.has_current(self.models[i]):
                limits[i] = round(config.arm_current_limit_a / ct.AMP_PER_CURRENT_UNIT)
            else:  # XL430: Present Load, 0.1 %
                limits[i] = round(config.arm_load_limit / ct.LOAD_PER_UNIT)
        return Guards(
            max_following_error_ticks=round(config.max_following_error_rad / ct.RAD_PER_TICK),
            following_samples=config.following_samples,
            arm_effort_limits=limits,
            gripper_range=(self._gripper_lo, self._gripper_hi),
            gripper_pwm=self.pwm_gripper,
            temperature_limits=self._temperature_limits,
        )

    def _run(
        self, joint_plan: JointPlan, on_sample: Callable[[int], None] | None = None
    ) -> Execution:
        self._set_profile(self.config.max_joint_speed_rad_s, self.config.max_joint_accel_rad_s2)
        execution = run_plan(
            self.bus, joint_plan, self.gripper_id, on_sample, self._guards(), sent=self._goal
        )
        self.last_timing = execution.timing
        return execution

    def _ramp(self, targets: dict[int, int], gripper_current: int) -> Execution:
        """Move every servo linearly from its last goal to `targets` at the move speed."""
        start = {i: self._goal[i] for i in targets}
        span = max(abs(targets[i] - start[i]) for i in targets) * ct.RAD_PER_TICK
        rate = self.config.control_rate_hz
        n = max(2, math.ceil(span / self.config.move_speed_rad_s * rate) + 1)
        s = np.linspace(0.0, 1.0, n)
        goals = {
            i: np.rint(start[i] + s * (targets[i] - start[i])).astype(np.int64) for i in targets
        }
        joint_plan = JointPlan(rate, {}, goals, np.full(n, gripper_current, np.int64))
        execution = self._run(joint_plan)
        self._wait_arrival({i: t for i, t in targets.items() if i != self.gripper_id})
        return execution

    def _wait_arrival(
        self, targets: dict[int, int], timeout_s: float = 2.0, settled: bool = False
    ) -> None:
        """Wait until the arm joints are near their last goals (the servos lag the ramp, and
        a P-controlled joint settles a little below its goal under gravity); `settled`: and
        have stopped (a park ends at rest before torque goes off), and a joint that stops
        short of its goal for STUCK_S is named at once rather than at the timeout."""
        tol = round(self.config.arrival_tolerance_rad / ct.RAD_PER_TICK)
        start = time.monotonic()
        deadline = start + timeout_s
        regs = [ct.PRESENT_VELOCITY, ct.PRESENT_POSITION]
        ids = list(targets)
        moved: dict[int, tuple[float, int]] = {}  # ID -> (when, where) it last moved
        while True:
            rows = self.bus.sync_read(regs, ids)
            if faulted := sorted(self.bus.alerts & set(ids)):  # faulted on the way
                raise ServoFaultError(f"servo IDs {faulted} report a hardware error while moving")
            now = time.monotonic()
            present = {i: r[ct.PRESENT_POSITION] for i, r in rows.items()}
            off = {i: present[i] - t for i, t in targets.items() if abs(present[i] - t) > tol}
            still = not settled or all(abs(rows[i][ct.PRESENT_VELOCITY]) <= 1 for i in targets)
            if not off and still:
                return
            for i in ids:
                if i not in moved or abs(present[i] - moved[i][1]) > STUCK_TICKS:
                    moved[i] = (now, present[i])
            stuck = [i for i in off if settled and now - moved[i][0] > STUCK_S]
            if stuck or now > deadline:
                which = stuck or list(off)
                said = ", ".join(
                    f"{self.bus.ids[i]} (ID {i}) {math.degrees(off[i] * ct.RAD_PER_TICK):+.1f} "
                    f"deg from its goal"
                    for i in which
                )
                verb = "is stuck" if stuck else f"did not arrive within {timeout_s:g} s"
                raise (
                    ParkError(f"the arm {verb}: {said}")
                    if settled
                    else BackendError(f"the arm did not reach its goal: {said}")
                )
            time.sleep(0.005)

    def _move_joints(self, joints: dict[str, float], width_m: float | None = None) -> Execution:
        cal = self.calibration
        for name, q in joints.items():
            c = cal.joint(name)
            if not c.min_rad - 1e-9 <= q <= c.max_rad + 1e-9:
                raise LimitError(f"{name} {math.degrees(q):.1f} deg is outside its limits")
        if width_m is not None:
            check_gripper(np.array([width_m]), np.zeros(1), cal, self.pwm_limit)
        targets = {JOINT_IDS[n]: cal.joint(n).to_tick(q) for n, q in joints.items()}
        targets[self.gripper_id] = (
            self._goal[self.gripper_id] if width_m is None else cal.gripper.width_to_tick(width_m)
        )
        return self._ramp(targets, self._gripper_effort_now())

    def _gripper_effort_now(self) -> int:
        reg = ct.GOAL_PWM if self.pwm_gripper else ct.GOAL_CURRENT
        return abs(ct.to_signed(self.bus.read(self.gripper_id, reg), 2)) or (
            self.calibration.gripper.force_units(
                self.calibration.gripper.max_force(self.pwm_limit) / 2, self.pwm_limit
            )
        )

    def _home_joints(self) -> dict[str, float]:
        traj = Trajectory(1.0, np.zeros(1), np.zeros(1), np.full(1, 0.05), np.zeros(1))
        p = plan(traj, self.calibration, self.config.home, self.geometry, self.config.swing_sign)
        return {n: float(q[0]) for n, q in p.joints_rad.items()}

    def _gripper(self, width_m: float, force_n: float) -> Execution:
        check_gripper(np.array([width_m]), np.array([force_n]), self.calibration, self.pwm_limit)
        g = self.calibration.gripper
        targets = dict(self._goal)  # the arm holds its last goals, not where it sagged to
        targets[self.gripper_id] = g.width_to_tick(width_m)
        effort = g.force_units(force_n, self.pwm_limit)
        execution = self._ramp(targets, effort)
        # hold while the pads settle on the object
        hold = round(self.config.settle_s * self.config.control_rate_hz)
        if hold > 0:
            goals = {i: np.full(hold, v, np.int64) for i, v in targets.items()}
            current = np.full(hold, effort, np.int64)
            held = self._run(JointPlan(self.config.control_rate_hz, {}, goals, current))
            execution = _concat(execution, held)
        return execution

    # -- measurements --
    def _pitch_now(self) -> float:
        p = self._present()
        q = [
            self.calibration.joint(n).to_rad(p[JOINT_IDS[n]])
            for n in ("shoulder", "elbow", "wrist_angle")
        ]
        return float(self.geometry.forward(*q)[2])

    def _result(
        self,
        execution: Execution,
        tactile: list[TactileReading] | None = None,
        angles: np.ndarray | None = None,
    ) -> HardwareTrajectoryResult:
        cal = self.calibration
        q = {
            n: np.array([cal.joint(n).to_rad(t) for t in execution.present_ticks[JOINT_IDS[n]]])
            for n in ("shoulder", "elbow", "wrist_angle")
        }
        _, z, pitch = self.geometry.forward(q["shoulder"], q["elbow"], q["wrist_angle"])
        home = self.config.home
        width = np.array(
            [cal.gripper.tick_to_width(t) for t in execution.present_ticks[self.gripper_id]]
        )
        n = len(execution.time_s)
        if angles is None:
            angles = np.full(n, np.nan)
            angles[-1] = self._angle_or_nan()
        return HardwareTrajectoryResult(
            time_s=execution.time_s,
            wrist_z=np.asarray(z) - home.z_m,
            wrist_angle=(np.asarray(pitch) - home.pitch_rad) * self.config.swing_sign,
            gripper_width=width,
            object_angle=angles,
            tactile=tactile or [],
            in_hand=self._in_hand(width[-1] if n else None),
            timing=execution.timing,
        )

    def _angle_or_nan(self) -> float:
        if self.angle_sensor is None or self._angle_frames is None:
            return math.nan
        return self.angle_sensor.measure(self._angle_frames(), self._pitch_now()).angle_rad

    def _in_hand(self, width_m: float | None = None) -> bool:
        if self._grasp_width is None:
            return False
        if width_m is None:
            width_m = self.calibration.gripper.tick_to_width(self._present()[self.gripper_id])
        # closed almost fully: the pads met each other, not the handle
        if width_m <= self.calibration.gripper.closed_width_m + self.config.grasp_margin_m:
            return False
        if self.angle_sensor is not None and self._angle_frames is not None:
            m = self.angle_sensor.measure(self._angle_frames(), self._pitch_now())
            return self.angle_sensor.in_hand(m)
        return True

    # -- the Backend verbs --
    def trial_state(self) -> TrialState:
        """The real rig measures neither the grasp offset nor the contact's friction."""
        return TrialState()

    def prepare(self, obj: ObjectSpec, seed: int) -> None:
        """Open the gripper at the pick-up pose, then wait for the object to be presented."""
        with self._guarded("prepare"):
            self._grasp_width = None
            self._move_joints(self._home_joints(), self.calibration.gripper.open_width_m)
            if self.gelsight is not None:
                self.gelsight.set_reference()  # nothing touches the gel now
            if self.angle_sensor is not None and self._angle_frames is not None:
                deadline = time.monotonic() + self.config.prepare_timeout_s
                while not self.angle_sensor.measure(self._angle_frames()).object_seen:
                    if time.monotonic() > deadline:
                        raise BackendError(
                            f"object {obj.object_id} not presented within "
                            f"{self.config.prepare_timeout_s:.0f} s (recycle box jammed?)"
                        )
                    time.sleep(0.05)

    def grasp(self, width_m: float, force_n: float) -> TrajectoryResult:
        with self._guarded("grasp"):
            execution = self._gripper(width_m, force_n)
            self._grasp_width = width_m
            if self.angle_sensor is not None and self._angle_frames is not None:
                self.angle_sensor.zero(self._angle_frames(), self._pitch_now())
            return self._result(execution)

    def release(self) -> TrajectoryResult:
        with self._guarded("release"):
            g = self.calibration.gripper
            execution = self._gripper(g.open_width_m, g.max_force(self.pwm_limit) / 2)
            result = self._result(execution)
            self._grasp_width = None
            result.in_hand = False
            return result

    def execute(self, trajectory: Trajectory, feedback: Feedback | None = None) -> TrajectoryResult:
        with self._guarded("execute"):
            joint_plan = plan(
                trajectory,
                self.calibration,
                self.config.home,
                self.geometry,
                self.config.swing_sign,
                self.config.max_joint_speed_rad_s,
                self.config.max_joint_accel_rad_s2,
                self.pwm_limit,
            )
            if len(trajectory.tactile_at) and self.gelsight is None:
                raise BackendError("the trajectory asks for tactile fields; no GelSight camera")
            closed = self._feedback_loop(feedback, trajectory, joint_plan) if feedback else None
            # reach the first sample at the move speed, then run on schedule
            first = {n: float(q[0]) for n, q in joint_plan.joints_rad.items()}
            self._move_joints(first, float(trajectory.gripper_width[0]))
            tactile: list[TactileReading] = []
            wanted = set(int(i) for i in trajectory.tactile_at)
            angles = np.full(trajectory.n_samples, np.nan)
            t0 = time.perf_counter()

            def on_sample(k: int) -> None:
                if k in wanted:
                    assert self.gelsight is not None
                    tactile.append(self.gelsight.read())
                    angles[k] = self._angle_or_nan()
                if closed is not None:
                    closed(k, time.perf_counter() - t0, angles)

            execution = self._run(joint_plan, on_sample)
            angles[-1] = self._angle_or_nan()
            log.info("trajectory timing: %s", execution.timing.summary())
            return self._result(execution, tactile, angles)

    def _feedback_loop(
        self, feedback: Feedback, trajectory: Trajectory, joint_plan: JointPlan
    ) -> Callable[[int, float, np.ndarray], None]:
        """After each goal write: read the angle camera when a reading is due (at the sensor's
        rate), hand it to the controller, and write the widths it returns into the gripper's
        remaining goals. The camera's own latency is the recipe's to state: a frame is taken as
        true `latency_s` before it was read."""
        spec = feedback.sensor
        if spec.kind != "camera":
            raise BackendError(
                f"the real rig's feedback sensor is the angle camera, not {spec.kind!r}"
            )
        if self.angle_sensor is None or self._angle_frames is None:
            raise BackendError("closed loop needs the angle camera (angle_camera = ...)")
        sensor, frames = self.angle_sensor, self._angle_frames
        g = self.calibration.gripper
        goals = joint_plan.goal_ticks[self.gripper_id]
        pitch = self.config.home.pitch_rad + self.config.swing_sign * trajectory.wrist_angle
        next_read = 0.0

        def closed(k: int, now: float, angles: np.ndarray) -> None:
            nonlocal next_read
            readings = []
            if now >= next_read:
                while next_read <= now:  # on the sensor's own schedule, not the loop's
                    next_read += 1.0 / spec.rate_hz
                angle = sensor.measure(frames(), float(pitch[k])).angle_rad
                angles[k] = angle
                if math.isfinite(angle):
                    readings.append(AngleReading(now - spec.latency_s, now, angle))
            tail = feedback.observe(k, now, readings)
            rest = goals[k + 1 :]
            if tail is not None and len(rest):
                widths = hold_last(tail, len(rest))
                # the controller's widths meet the same check as a planned grasp: the servo
                # in mode 5 would take any goal, past the fingers' travel included
                try:
                    check_gripper(widths, np.zeros(len(widths)), self.calibration, self.pwm_limit)
                except LimitError as exc:
                    raise BackendError(f"the closed loop's re-tightening: {exc}") from None
                rest[:] = [g.width_to_tick(float(w)) for w in widths]

        return closed

    def read_tactile(self) -> TactileReading:
        with self._guarded("read the GelSight"):
            if self.gelsight is None:
                raise BackendError("no GelSight camera configured (camera = ...)")
            return self.gelsight.read()

    def object_angle(self) -> float:
        """In-hand angle (rad); NaN when the object's tag is out of view (object gone)."""
        with self._guarded("measure the object angle"):
            if self.angle_sensor is None:
                raise BackendError("no angle camera configured (angle_camera = ...)")
            return self._angle_or_nan()

    def object_in_hand(self) -> bool:
        with self._guarded("check the grasp"):
            return self._in_hand()

    def reset(self) -> bool:
        """Open over the recycle box and go home; True if the object left the hand.

        The object's tag is checked right after the release: still beside the gripper's
        tag means it stuck to a pad. Without an angle camera the drop is assumed.
        """
        with self._guarded("reset"):
            g = self.calibration.gripper
            self._gripper(g.open_width_m, g.max_force(self.pwm_limit) / 2)
            self._grasp_width = None
            dropped = True
            if self.angle_sensor is not None and self._angle_frames is not None:
                m = self.angle_sensor.measure(self._angle_frames())
                dropped = not (m.object_seen and self.angle_sensor.in_hand(m))
            self._move_joints(self._home_joints())
            return dropped


def _why(lost: dict[int, str], ids: Collection[int] | None = None) -> str:
    """What happened to the servos `ids` of `lost`: 'overload error', 'no answer'..."""
    return ", ".join(sorted({lost[i] for i in (lost if ids is None else ids)}))


def _eeprom_change(reg: ct.Register, have: int, want: int) -> str:
    return f"{ct.register_name(reg)} {have} -> {want}"


def _concat(a: Execution, b: Execution) -> Execution:
    offset = a.time_s[-1] + 1.0 / a.timing.rate_hz if len(a.time_s) else 0.0
    times = np.concatenate([a.time_s, b.time_s + offset])
    return Execution(
        times,
        {i: np.concatenate([a.present_ticks[i], b.present_ticks[i]]) for i in a.present_ticks},
        {
            i: np.concatenate([a.present_current[i], b.present_current[i]])
            for i in a.present_current
        },
        TimingStats.from_times(times, a.timing.rate_hz),
    )
