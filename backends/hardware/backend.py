"""`HardwareBackend`: the Backend verbs on the ReactorX-150, the GelSight and the angle camera.

Safety is the frame around everything: every verb runs inside `_guarded`, so any error (a
bus failure, a hardware error, a camera, Ctrl-C) disables torque on every servo that still answers
before it propagates as a BackendError (KeyboardInterrupt propagates as itself, after the
torque is off). The one exception is LimitError: a command refused before anything was sent
leaves the rig exactly as it was, so it stays powered and the caller may go on.
Nothing is opened by the constructor: `connect()` (or `with`, or the first verb) opens the
cameras, then the bus, and configures and powers the servos.
`close()` (also registered with atexit) moves the arm to its sleep pose
when the rig is healthy, then disables torque. The gripper's current is capped twice: the
servo's Current Limit register, and a refusal of any command above it before it is sent.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import time
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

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
from backends.hardware.bus import DynamixelBus
from backends.hardware.calibration import ARM_JOINTS, GRIPPER, JOINT_IDS, Calibration
from backends.hardware.config import HardwareConfig
from backends.hardware.executor import Execution, TimingStats, run_plan
from backends.hardware.gelsight import CameraError, GelSight, open_capture, require_frames
from backends.hardware.kinematics import ArmGeometry
from backends.hardware.motion import JointPlan, LimitError, check_gripper, plan

if TYPE_CHECKING:
    import cv2

log = logging.getLogger(__name__)

# Interbotix's rx150 sleep pose: folded, resting on its own stops (rad)
SLEEP_POSE = {
    "waist": 0.0,
    "shoulder": -1.80,
    "elbow": 1.55,
    "wrist_angle": 0.80,
    "wrist_rotate": 0.0,
}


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
        self.bus = DynamixelBus(
            config.port, JOINT_IDS, config.baudrate, config.latency_ms, config.retries
        )
        self.gripper_id = JOINT_IDS[GRIPPER]
        self.last_timing: TimingStats | None = None
        self._healthy = False
        self._grasp_width: float | None = None
        self.gelsight = gelsight
        self.angle_sensor = angle_sensor
        self._angle_frames = angle_frames
        self._angle_capture: cv2.VideoCapture | None = None

    # -- lifecycle --
    def _connect(self) -> None:
        config = self.config
        try:
            # the cameras first: one that gives no frames is refused before a servo is powered
            if self.gelsight is None and config.camera is not None:
                self.gelsight = GelSight(
                    config.camera, *config.grid, dot_diameter_px=config.dot_diameter_px
                )
            if self._angle_frames is None and config.angle_camera is not None:
                capture, live = open_capture(config.angle_camera)
                self._angle_capture = capture
                require_frames(capture, config.angle_camera, live)
                self._angle_frames = self._read_angle_frame
        except BaseException:
            self._close_cameras()
            raise
        try:
            self.bus.open()
            self.bus.require_all()
            self._configure()
            if self.angle_sensor is None and self._angle_frames is not None:
                self.angle_sensor = ArucoAngleSensor(
                    config.object_tag, config.gripper_tag, config.angle_sign
                )
            self._healthy = True
        except BaseException:
            self._shutdown(sleep=False)
            self._close_cameras()
            raise
        atexit.register(_weak_close, weakref.ref(self))

    # -- safety --
    def _configure(self) -> None:
        cal = self.calibration
        modes = {JOINT_IDS[n]: ct.MODE_POSITION for n in ARM_JOINTS}
        modes[self.gripper_id] = ct.MODE_CURRENT_BASED_POSITION
        limits: dict[int, tuple[int, int]] = {}
        for n in ARM_JOINTS:
            c = cal.joint(n)
            lo, hi = sorted((c.to_tick(c.min_rad), c.to_tick(c.max_rad)))
            limits[JOINT_IDS[n]] = (max(0, lo), min(ct.TICKS_PER_REV - 1, hi))
        g = cal.gripper
        g_lo, g_hi = sorted((g.closed_tick, g.open_tick))
        limits[self.gripper_id] = (g_lo, g_hi)
        self.bus.configure(modes, {self.gripper_id: g.current_limit_units}, limits)
        self.bus.write(self.gripper_id, ct.GOAL_CURRENT, g.current_limit_units // 2)
        self.bus.set_torque(JOINT_IDS.values(), True)

    def _shutdown(self, sleep: bool) -> list[int]:
        """Torque off on every servo that answers (after the sleep pose, if asked)."""
        if sleep:
            try:
                self._move_joints(SLEEP_POSE)
            except BaseException as exc:  # torque off regardless of why the move failed
                log.error("could not reach the sleep pose: %s", exc)
        failed = self.bus.close(torque_off=True)
        self._healthy = False
        return failed

    @contextlib.contextmanager
    def _guarded(self, what: str) -> Iterator[None]:
        self._require_open(what)
        try:
            yield
        except LimitError:
            raise  # refused before anything was sent: the rig is as it was, keep it powered
        except KeyboardInterrupt:
            self._shutdown(sleep=False)
            self._closed = True
            raise
        except Exception as exc:
            failed = self._shutdown(sleep=False)
            self._closed = True
            note = f" (torque off failed on IDs {failed})" if failed else " (torque off)"
            if isinstance(exc, BackendError):
                raise type(exc)(f"{exc}{note}") from exc
            raise BackendError(f"{what}: {exc}{note}") from exc

    def _disconnect(self) -> None:
        failed = self._shutdown(sleep=self._healthy and self.config.sleep_on_close)
        if failed:
            log.error("torque could not be disabled on IDs %s", failed)
        self._close_cameras()

    def _close_cameras(self) -> None:
        if self.gelsight is not None:
            self.gelsight.close()
        if self._angle_capture is not None:
            self._angle_capture.release()

    # -- motion --
    def _present(self) -> dict[int, int]:
        rows = self.bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
        return {i: r[ct.PRESENT_POSITION] for i, r in rows.items()}

    def _run(
        self, joint_plan: JointPlan, on_sample: Callable[[int], None] | None = None
    ) -> Execution:
        following = round(self.config.max_following_error_rad / ct.RAD_PER_TICK)
        execution = run_plan(self.bus, joint_plan, self.gripper_id, on_sample, following)
        self.last_timing = execution.timing
        return execution

    def _ramp(self, targets: dict[int, int], gripper_current: int) -> Execution:
        """Move every servo linearly from where it is to `targets` at the move speed."""
        start = self._present()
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

    def _wait_arrival(self, targets: dict[int, int], tol_ticks: int = 3) -> None:
        """Wait until the arm joints reach their last goals (the servos lag the ramp)."""
        deadline = time.monotonic() + 2.0
        while True:
            present = self._present()
            if all(abs(present[i] - t) <= tol_ticks for i, t in targets.items()):
                return
            if time.monotonic() > deadline:
                late = {
                    self.bus.ids[i]: present[i] - t
                    for i, t in targets.items()
                    if abs(present[i] - t) > tol_ticks
                }
                raise BackendError(f"the arm did not reach its goal: {late} ticks off")
            time.sleep(0.005)

    def _move_joints(self, joints: dict[str, float], width_m: float | None = None) -> Execution:
        cal = self.calibration
        for name, q in joints.items():
            c = cal.joint(name)
            if not c.min_rad - 1e-9 <= q <= c.max_rad + 1e-9:
                raise LimitError(f"{name} {math.degrees(q):.1f} deg is outside its limits")
        present = self._present()
        targets = {JOINT_IDS[n]: cal.joint(n).to_tick(q) for n, q in joints.items()}
        targets[self.gripper_id] = (
            present[self.gripper_id] if width_m is None else cal.gripper.width_to_tick(width_m)
        )
        return self._ramp(targets, self._gripper_current_now())

    def _gripper_current_now(self) -> int:
        return ct.to_signed(self.bus.read(self.gripper_id, ct.GOAL_CURRENT), 2)

    def _home_joints(self) -> dict[str, float]:
        traj = Trajectory(1.0, np.zeros(1), np.zeros(1), np.full(1, 0.05), np.zeros(1))
        p = plan(traj, self.calibration, self.config.home, self.geometry, self.config.swing_sign)
        return {n: float(q[0]) for n, q in p.joints_rad.items()}

    def _gripper(self, width_m: float, force_n: float) -> Execution:
        check_gripper(np.array([width_m]), np.array([force_n]), self.calibration)
        g = self.calibration.gripper
        present = self._present()
        targets = dict(present)
        targets[self.gripper_id] = g.width_to_tick(width_m)
        execution = self._ramp(targets, g.force_to_current_units(force_n))
        # hold while the pads settle on the object
        hold = round(self.config.settle_s * self.config.control_rate_hz)
        if hold > 0:
            goals = {i: np.full(hold, v, np.int64) for i, v in targets.items()}
            current = np.full(hold, g.force_to_current_units(force_n), np.int64)
            held = self._run(JointPlan(self.config.control_rate_hz, {}, goals, current))
            execution = _concat(execution, held)
        return execution

    # -- measurements --
    def _read_angle_frame(self) -> np.ndarray:
        assert self._angle_capture is not None
        ok, frame = self._angle_capture.read()
        if not ok:
            raise CameraError(f"no frame from angle camera {self.config.angle_camera}")
        return frame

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
            execution = self._gripper(g.open_width_m, g.max_force_n / 2)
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
                rest[:] = [g.width_to_tick(float(w)) for w in hold_last(tail, len(rest))]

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
            self._gripper(g.open_width_m, g.max_force_n / 2)
            self._grasp_width = None
            dropped = True
            if self.angle_sensor is not None and self._angle_frames is not None:
                m = self.angle_sensor.measure(self._angle_frames())
                dropped = not (m.object_seen and self.angle_sensor.in_hand(m))
            self._move_joints(self._home_joints())
            return dropped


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
