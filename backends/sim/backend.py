"""The sim backend: the MuJoCo rig behind the verbs of `backends.base.Backend`.

Speed comes from the paper's own insight: every stage is an open-loop trajectory fixed in
advance (its noise included, drawn from the trial's seed), so a whole trajectory runs in C
through `mujoco.rollout`, which returns the state and the sensors (the gel's snapshot) of every
step; Python steps sample by sample only while the recycle box still holds the object.
Results are bit-identical for the same seed, whatever ran before: `prepare` resets all
simulation state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import rollout

from backends import objects as obj
from backends.base import (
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
from backends.sim import contact, rig, scene, specimens
from backends.sim.angle_sensor import SimSensor, unwrap_near
from backends.sim.gelsight import GelSettings, Loads, MarkerModel
from backends.sim.specimens import Specimen, Tolerances

# the rig's joints and actuators by name (rig.build_xml); MjData is read through them
WRIST_Z, WRIST_ANGLE, GRIP_GEL, GRIP_RIGID = "wrist_z", "wrist_angle", "grip_gel", "grip_rigid"
OBJECT_FREE = "object_free"  # the object's free joint: position (3) then quaternion (4, wxyz)
OPEN_WIDTH = 0.03  # m: fully open
SAMPLE_RATE_HZ = 200.0  # trajectories of grasp and release
# What a seed gives: bumped with every change to the rig, the stages' motions or the gel model
# that changes the data, so that a dataset is never resumed across two physics.
PHYSICS_VERSION = 7  # 7: objects are specimens (backends.sim.specimens)
FEEDBACK_STREAM = 19  # the feedback sensor's noise: its own stream of the trial's seed, so
# that a loop which never acts leaves the trial bit-identical to the open-loop one


@dataclass(frozen=True)
class SimNoise:
    """Actuation noise of the simulated robot, drawn per trajectory from the trial's seed.

    The paper found timing the main error source of its robot: the whole trajectory runs a
    little fast or slow, and the gripper's channel lags or leads the wrist's."""

    rate_std: float = 0.02  # relative speed error of a trajectory
    gripper_lag_std_s: float = 0.003  # gripper channel offset against the wrist
    amplitude_std: float = 0.02  # relative gain error of the wrist motion
    servo_std_deg: float = 0.2  # wrist-angle tracking error, wandering slowly (below)
    servo_noise_s: float = 0.05  # its correlation time: a servo's error is not white
    grasp_offset_mm: float = 1.5  # std of where the handle sits between the pads (z, x)
    grasp_angle_deg: float = 2.0  # std of the handle's initial in-hand angle
    # The contact's friction, relative std per grasp: one pair of surfaces repeats its friction
    # coefficient only to 5-10 % between measurements, and each grasp lands on another patch
    # of the handle and of the gel's coating (around the specimen's own mu, which differs from
    # the material's by the specimen scatter: backends.sim.specimens). pp gets the material's
    # nominal mu; the shake,
    # which slips the handle, feels the grasp's own (10 % moves its mean field by 2-4
    # within-object standard deviations, measured on 3 training objects x 16 seeds).
    friction_std: float = 0.05

    def scaled(self, factor: float) -> SimNoise:
        """Every amplitude times `factor`; the correlation time is not an amplitude."""
        amps = {k: v * factor for k, v in self.__dict__.items() if k != "servo_noise_s"}
        return SimNoise(**amps, servo_noise_s=self.servo_noise_s)


@dataclass(frozen=True)
class SimConfig:
    noise: SimNoise = field(default_factory=SimNoise)
    gains: rig.ServoGains = field(default_factory=rig.ServoGains)
    gel: GelSettings = field(default_factory=GelSettings)  # the nominal gel
    render_frames: bool = False  # also draw the tactile frame as an image
    record_poses: bool = False  # keep body poses per sample (for 3D recordings)
    # the lab whose specimens (and gel) the rig holds: the recipe's seed; None: every object
    # exactly as drawn on the nominal gel (the ideal objects)
    specimen_seed: int | None = None
    # the lab's gel where its objects were built apart from it (the recipe's [sim]
    # specimen_seed): None, the specimens' seed
    gel_seed: int | None = None
    tolerances: Tolerances = field(default_factory=Tolerances)
    # This rig's surfaces (the recipe's [sim.physics]): each material's friction against the
    # gel and its contact's solref time constant on the nominal gel; a material left out keeps
    # its catalogue value (backends.objects.MATERIALS). The objects' drawings (what pp is
    # given) stay the catalogue's: these are what the rig really has.
    material_mu: dict[str, float] = field(default_factory=dict)
    material_timeconst_s: dict[str, float] = field(default_factory=dict)
    gel_timeconst_s: float = rig.GEL_TIMECONST  # the gel's share of the contact's time constant
    # the in-hand angle as a camera reports it: each sample shows the angle this long before
    angle_latency_s: float = 0.0
    # False: the trajectories read no marker field (zeros), drawing the marker noise all the
    # same, so that every later draw of the trial and its motion stay bit-identical: a replay
    # that needs only the motion (`swingctl sysid`) skips the gel model's cost
    read_fields: bool = True
    # the rig's pads against the sim's (the recipe's [sim.physics] width_offset_mm): a width
    # asked for (grasp, trajectories, feedback) runs at width - offset, a width measured is
    # reported + offset, so that a rig's recipe keeps the clearance it has on its own handle
    width_offset_m: float = 0.0

    def specimen(self, spec: ObjectSpec) -> Specimen:
        """`spec` as this rig holds it."""
        mu = self.material_mu.get(spec.material)
        if mu is not None and mu != spec.mu:
            spec = replace(spec, mu=mu)
        if self.specimen_seed is None:
            return specimens.nominal(spec)
        return specimens.specimen(spec, self.specimen_seed, self.tolerances)

    @property
    def gel_modulus_factor(self) -> float:
        """This rig's gel: its modulus over the nominal one."""
        if self.specimen_seed is None:
            return 1.0
        seed = self.specimen_seed if self.gel_seed is None else self.gel_seed
        return specimens.gel_modulus_factor(seed, self.tolerances)


FRAME_HW = (240, 280)  # px: 20 px per marker pitch both ways, the gel face's 21 x 18 mm


def render_frame(field: np.ndarray, size_hw: tuple[int, int] = FRAME_HW) -> np.ndarray:
    """The tactile frame of a field: dots on the gel at their displaced positions (BGR).

    Marker (row, col) rests at ((col + 0.5) W/14, (row + 0.5) H/12) px and moves by the field
    (pitches, right and down), the layout that swingctl.record.recording.frame_grid_px draws over.
    No image noise: it would take numbers from the trial's generator and change its data."""
    from backends.tactile_image import render_markers

    h, w = size_hw
    rows, cols = np.mgrid[0 : field.shape[0], 0 : field.shape[1]]
    pitch = np.array([w / field.shape[1], h / field.shape[0]])
    positions = (np.stack([cols, rows], -1) + 0.5 + field) * pitch
    return render_markers(positions, size_hw=size_hw)


@dataclass
class SimTrajectoryResult(TrajectoryResult):
    """A TrajectoryResult with the simulation steps it took."""

    steps: int = 0


def in_hand_angles(object_quat: np.ndarray, wrist_angle: np.ndarray) -> np.ndarray:
    """In-hand angle (rad) of the object about the grasp axis, from (rows of) the object's
    quaternion (wxyz, `..., 4`) and the wrist's angle."""
    w, x, y, z = (object_quat[..., i] for i in range(4))
    world = np.arctan2(2 * (x * z + w * y), 1 - 2 * (x * x + y * y))
    return world - wrist_angle


def _qpos_address(m: mujoco.MjModel, joint: str) -> int:
    return int(m.jnt_qposadr[m.joint(joint).id])


def gel_loads(snapshots: np.ndarray, friction: float = np.inf, edge_m: float = 0.0) -> Loads:
    """The handle's net load on the gel face from rows of `SimBackend._gel_snapshot`: the
    time, then the sensors (the gel's and the handle's position and axes, the contacts);
    `friction` and `edge_m` describe the contact patch (gelsight.Loads).

    The contact sensor reports the force that the gel (geom1) exerts on the handle in the
    contact frame; the gel feels the opposite. Everything goes into the pad's frame, whose x
    and z span the gel face and whose +y looks at the handle; in-plane torques are
    counter-clockwise in (x, z), that is about the pad's -y."""
    pad_pos = snapshots[:, 1:4]
    pad_axes = snapshots[:, 4:13].reshape(-1, 3, 3)  # rows: the pad's x, y, z in the world
    to_face = pad_axes[:, [0, 2]].transpose(0, 2, 1)  # (F, 3, 2): world -> gel face (x, z)
    pad_normal = pad_axes[:, 1, :, None]  # (F, 3, 1)
    handle_pos = snapshots[:, 13:16]
    handle_axes = snapshots[:, 16:25].reshape(-1, 3, 3)[:, [0, 2]]  # its width and length
    c = snapshots[:, 25:].reshape(len(snapshots), rig.GEL_CONTACTS, rig.CONTACT_FIELDS)
    found = (np.arange(rig.GEL_CONTACTS)[None, :] < c[:, :1, 0]).astype(float)  # (F, K)
    f, normal, tangent = c[..., 1:4], c[..., 10:13], c[..., 13:16]
    binormal = np.cross(normal, tangent)
    on_gel = -(f[..., :1] * normal + f[..., 1:2] * tangent + f[..., 2:3] * binormal)
    on_gel *= found[..., None]
    force = on_gel @ to_face  # (F, K, 2) on the face
    point = (c[..., 7:10] - pad_pos[:, None]) @ to_face
    centre = ((handle_pos - pad_pos)[:, None] @ to_face)[:, 0]
    arm = point - centre[:, None]
    spin = c[..., 4] * (normal @ pad_normal)[..., 0] * found
    torsion = (arm[..., 0] * force[..., 1] - arm[..., 1] * force[..., 0]).sum(-1) + spin.sum(-1)
    normal_force = -(on_gel @ pad_normal)[..., 0].sum(-1)
    return Loads(
        normal=normal_force,
        tangential=force.sum(1),
        torsion=torsion,
        handle_centre=centre,
        handle_axes=handle_axes @ to_face,  # rows: the handle's axes on the face
        handle_half=(obj.HANDLE_HALF[0], obj.HANDLE_HALF[2]),
        friction=friction,
        edge_m=edge_m,
    )


class _Run(NamedTuple):
    """One trajectory to step: per sample its controls and grip force limit, the physics
    steps per sample, and the buffers each sample's state (time, qpos) and sensors go to."""

    ctrl: np.ndarray
    force: np.ndarray
    nstep: int
    states: np.ndarray
    sensors: np.ndarray


class SimBackend(Backend):
    """The simulated rig. One instance serves any number of trials and objects."""

    name = "sim"

    def __init__(self, config: SimConfig = SimConfig()):
        self.config = config
        self._models: dict[str, mujoco.MjModel] = {}
        self._specimens: dict[str, Specimen] = {}
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.rng = np.random.default_rng(0)
        self.steps = 0  # every step this backend took
        self._steps_at_prepare = 0
        self.spec: ObjectSpec | None = None
        self.specimen: Specimen | None = None
        self.grasp_offset_mm = 0.0
        self.contact_mu = float("nan")
        self._seed = 0
        self._gel_factor = config.gel_modulus_factor
        # this rig's gel: a stiffer gel shows a smaller field for the same load
        self.gel = replace(
            config.gel, young_modulus_pa=config.gel.young_modulus_pa * self._gel_factor
        )
        self.markers = MarkerModel(rig.PAD_HALF[0], rig.PAD_HALF[2], self.gel)
        # benchmarks set a list here to get every executed control sequence back
        self.control_log: list[tuple[np.ndarray, np.ndarray, int, float]] | None = None

    # --- lifecycle -------------------------------------------------------------------
    def _connect(self) -> None:
        """Nothing to open: models are compiled per object by `prepare`."""

    def _disconnect(self) -> None:
        self.model = self.data = None
        self._models.clear()
        self._specimens.clear()

    def _sim(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The current object's model and data (set by `prepare`)."""
        if self.model is None or self.data is None:
            raise BackendError("the sim backend has no object; call prepare first")
        return self.model, self.data

    def _specimen(self) -> Specimen:
        """The specimen of the object `prepare` set."""
        if self.specimen is None:
            raise BackendError("the sim backend has no object; call prepare first")
        return self.specimen

    def trial_state(self) -> TrialState:
        return TrialState(
            grasp_offset_mm=self.grasp_offset_mm,
            contact_mu=self.contact_mu,
            actual=None if self.specimen is None else self.specimen.actual,
            steps=self.steps - self._steps_at_prepare,
        )

    def prepare(self, spec: ObjectSpec, seed: int) -> None:
        self._require_open("prepare")
        if spec.object_id not in self._models:
            self._specimens[spec.object_id] = self.config.specimen(spec)
            self._models[spec.object_id] = rig.compile_model(
                self._specimens[spec.object_id],
                self.config.gains,
                self._gel_factor,
                self.config.material_timeconst_s.get(spec.material),
                self.config.gel_timeconst_s,
            )
        if self.model is not self._models[spec.object_id]:
            self.model = self._models[spec.object_id]
            self.data = mujoco.MjData(self.model)
            m = self.model
            self._geom_gel = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, rig.GEL_GEOM)
            self._geom_rigid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, rig.RIGID_GEOM)
            self._geom_handle = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, rig.HANDLE_GEOM)
            self._body_names = [m.body(i).name for i in range(1, m.nbody)]
            self._scene = scene.shapes(m)
            self._grip_actuators = [m.actuator(GRIP_GEL).id, m.actuator(GRIP_RIGID).id]
            # columns of qpos rows (the states that `mujoco.rollout` returns)
            self._q_wrist_z = _qpos_address(m, WRIST_Z)
            self._q_wrist_angle = _qpos_address(m, WRIST_ANGLE)
            self._q_grip = [_qpos_address(m, GRIP_GEL), _qpos_address(m, GRIP_RIGID)]
            q_obj = _qpos_address(m, OBJECT_FREE)
            self._q_obj_quat = slice(q_obj + 3, q_obj + 7)
        self.spec = spec
        self.specimen = self._specimens[spec.object_id]
        self._edge_m = contact.edge_length(
            self.gel.thickness_m,
            self.gel.young_modulus_pa,
            self.gel.poisson,
            self.specimen.layer_thickness_m,
            self.specimen.material.layer_modulus_pa,
        )
        self.rng = np.random.default_rng(seed)
        self._seed = seed
        self._steps_at_prepare = self.steps
        m, d = self._sim()
        mujoco.mj_resetData(m, d)
        self._seat_object()
        mujoco.mj_forward(m, d)
        self.markers.reset(d.time)

    def _seat_object(self) -> None:
        """The recycle box returns the object to the pick-up pose, never exactly."""
        n = self.config.noise
        m, d = self._sim()
        dz, dx = self.rng.normal(0.0, n.grasp_offset_mm, 2) / 1000.0
        angle = np.deg2rad(self.rng.normal(0.0, n.grasp_angle_deg))
        self.grasp_offset_mm = float(dz * 1000.0)
        specimen = self._specimen()
        self.contact_mu = specimen.actual.mu * max(0.5, 1.0 + self.rng.normal(0.0, n.friction_std))
        m.geom_friction[self._geom_handle] = rig.handle_friction(self.contact_mu)
        gel, rigid, free = d.joint(GRIP_GEL), d.joint(GRIP_RIGID), d.joint(OBJECT_FREE)
        gel.qpos[0] = rigid.qpos[0] = specimen.half_thickness_m + 0.003  # open
        free.qpos[:3] = (dx, 0.0, rig.HOME_Z + dz)
        free.qpos[3:] = (np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0)
        d.actuator(WRIST_Z).ctrl[0] = d.actuator(WRIST_ANGLE).ctrl[0] = 0.0
        d.actuator(GRIP_GEL).ctrl[0] = gel.qpos[0]
        d.actuator(GRIP_RIGID).ctrl[0] = rigid.qpos[0]
        # the object is held up by the box's return mechanism until the pads close on it
        self._hold_object = True

    # --- motion ----------------------------------------------------------------------
    def _noisy(self, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """The controls the servos actually follow: timing and gain errors, servo noise."""
        n = self.config.noise
        t = np.arange(traj.n_samples) / traj.rate_hz
        rate = 1.0 + self.rng.normal(0.0, n.rate_std)
        lag = self.rng.normal(0.0, n.gripper_lag_std_s)
        gain = 1.0 + self.rng.normal(0.0, n.amplitude_std)
        ts = t * rate
        z = np.interp(ts, t, traj.wrist_z)
        a0 = traj.wrist_angle[0]
        angle = a0 + gain * (np.interp(ts, t, traj.wrist_angle) - a0)
        angle = angle + np.deg2rad(n.servo_std_deg) * self._wander(traj.n_samples, traj.rate_hz)
        width = np.interp(ts - lag, t, traj.gripper_width)
        force = np.interp(ts - lag, t, traj.gripper_force)
        ctrl = np.stack([z, angle, width / 2, width / 2], axis=1)
        return ctrl, force

    def _wander(self, n: int, rate_hz: float) -> np.ndarray:
        """Unit-variance noise correlated over `servo_noise_s` (a stationary AR(1) process).

        White noise on every sample would shake the wrist at 200 Hz, and the inertial torques
        of that shaking would drown the gravity torque the tilt is there to read."""
        a = np.exp(-1.0 / (rate_hz * max(self.config.noise.servo_noise_s, 1e-9)))
        kick = self.rng.normal(0.0, 1.0, n) * np.sqrt(1 - a * a)
        kick[0] /= np.sqrt(1 - a * a)  # start in the stationary distribution
        out = np.empty(n)
        level = 0.0
        for i, k in enumerate(kick):
            level = a * level + k
            out[i] = level
        return out

    def execute(self, traj: Trajectory, feedback: Feedback | None = None) -> SimTrajectoryResult:
        self._require_open("execute a trajectory")
        off = self.config.width_offset_m
        if off:
            traj = replace(traj, gripper_width=traj.gripper_width - off)
        return self._execute(traj, feedback)

    def _execute(self, traj: Trajectory, feedback: Feedback | None = None) -> SimTrajectoryResult:
        """`traj` with the sim's own widths; the result's widths are the rig's."""
        m, d = self._sim()
        m.opt.timestep = rig.COARSE_TIMESTEP if traj.quasi_static else rig.TIMESTEP
        nstep = max(1, round(1.0 / (traj.rate_hz * m.opt.timestep)))
        ctrl, force = self._noisy(traj)
        if self.control_log is not None:
            self.control_log.append((ctrl, force, nstep, m.opt.timestep))
        n = traj.n_samples
        t0 = d.time
        # per sample: the time and qpos, and the sensors (the gel's snapshot, which the lag
        # needs at every sample of a trajectory that reads the gel; fields come at the reads)
        states = np.empty((n, 1 + m.nq))
        sensors = np.empty((n, m.nsensordata))
        poses = np.empty((n, len(self._body_names), 7)) if self.config.record_poses else None
        run = _Run(ctrl, force, nstep, states, sensors)
        if feedback is not None:
            if feedback.sensor.kind == "tactile" and len(traj.tactile_at):
                raise BackendError("a tactile feedback sensor cannot share the gel with reads")
            self._step_loop(run, poses, self._feedback_hook(feedback, run, t0))
        elif self._hold_object or poses is not None:
            self._step_loop(run, poses)
        else:
            self._rollout(run)
        self.steps += n * nstep
        qpos = states[:, 1:]
        tactile = []
        if len(traj.tactile_at) and not self.config.read_fields:
            shape = (len(traj.tactile_at), *self.markers.kernel_shape)
            self.rng.normal(0.0, self.gel.noise, shape)  # the draws a read would take
            reads = states[traj.tactile_at, 0] - t0
            tactile = [TactileReading(np.zeros(shape[1:], np.float32), t) for t in reads]
        elif len(traj.tactile_at):
            tactile = self._fields(np.c_[states[:, :1], sensors], t0, traj.tactile_at)
        wrist_angle = qpos[:, self._q_wrist_angle]
        angles = np.unwrap(in_hand_angles(qpos[:, self._q_obj_quat], wrist_angle))
        if self.config.angle_latency_s > 0:  # the camera's view lags the object
            t = states[:, 0] - t0
            angles = np.interp(t - self.config.angle_latency_s, t, angles)
        gel, rigid = self._q_grip
        return SimTrajectoryResult(
            time_s=states[:, 0] - t0,
            wrist_z=qpos[:, self._q_wrist_z].copy(),
            wrist_angle=wrist_angle.copy(),
            gripper_width=qpos[:, gel] + qpos[:, rigid] + self.config.width_offset_m,
            object_angle=angles,
            tactile=tactile,
            in_hand=self.object_in_hand(),
            steps=n * nstep,
            poses=None
            if poses is None
            else dict(zip(self._body_names, poses.transpose(1, 0, 2), strict=True)),
            scene=None if poses is None else self._scene,
        )

    def _step_loop(
        self,
        run: _Run,
        poses: np.ndarray | None,
        after_sample: Callable[[int], None] | None = None,
    ) -> None:
        """Sample by sample from Python: while the box still holds the object, for poses, or
        for a feedback controller (`after_sample`, called once the sample's state is stored)."""
        m, d = self._sim()
        ctrl, force, nstep, states, sensors = run
        last_force = None
        for i in range(len(ctrl)):
            d.ctrl[:] = ctrl[i]
            if force[i] != last_force:
                last_force = force[i]
                m.actuator_forcerange[self._grip_actuators] = (-last_force, last_force)
            if self._hold_object:
                self._hold_object = self._support_until_gripped()
            mujoco.mj_step(m, d, nstep)
            states[i, 0] = d.time
            states[i, 1:] = d.qpos
            sensors[i] = d.sensordata
            if poses is not None:
                poses[i, :, :3] = d.xpos[1:]
                poses[i, :, 3:] = d.xquat[1:]
            if after_sample is not None:
                after_sample(i)

    def _feedback_hook(self, feedback: Feedback, run: _Run, t0: float) -> Callable[[int], None]:
        """After each sample: the sensor captures and delivers, the controller may replace the
        gripper's remaining width commands (from the next sample: one goal write later)."""
        _, d = self._sim()
        spec = feedback.sensor
        if spec.kind not in ("camera", "tactile"):
            raise BackendError(f"the sim has no {spec.kind!r} sensor (camera or tactile)")
        sensor = SimSensor(spec, np.random.default_rng([self._seed, FEEDBACK_STREAM]))
        angle = self.object_angle()  # the camera's last reading, to unwrap the next against
        captured = -1  # the markers' last capture: their lag runs through every sample since

        def capture(i: int) -> float:
            nonlocal angle, captured
            if spec.kind == "camera":
                angle = unwrap_near(self.object_angle(), angle)
                return angle
            rows = slice(captured + 1, i + 1)
            captured = i
            snaps = np.c_[run.states[rows, :1], run.sensors[rows]]
            loads = gel_loads(snaps, self.contact_mu, self._edge_m)
            seen = self.markers.read(loads, snaps[:, 0], sensor.rng, np.array([len(snaps) - 1]))
            return self.markers.rotation(seen[0])

        def after(i: int) -> None:
            now = d.time - t0
            tail = feedback.observe(i, now, sensor.step(now, lambda: capture(i)))
            rest = run.ctrl[i + 1 :, 2:4]
            if tail is not None and len(rest):
                width = hold_last(tail, len(rest)) - self.config.width_offset_m
                rest[:] = width[:, None] / 2

        return after

    def _rollout(self, run: _Run) -> None:
        """The same steps in C (`mujoco.rollout`, bit-identical to the loop), one call per run
        of samples with one force limit; it leaves `data` at the final state."""
        m, d = self._sim()
        ctrl, force, nstep, states, sensors = run
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel
        start = np.empty(mujoco.mj_stateSize(m, spec))
        cuts = [0, *(np.flatnonzero(np.diff(force)) + 1), len(ctrl)]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            m.actuator_forcerange[self._grip_actuators] = (-force[a], force[a])
            mujoco.mj_getState(m, d, start, spec)
            state, sensed = rollout.rollout(
                m,
                d,
                start,
                np.repeat(ctrl[a:b], nstep, axis=0)[None],
                initial_warmstart=d.qacc_warmstart[None],
            )
            states[a:b] = state[0, nstep - 1 :: nstep, : 1 + m.nq]
            sensors[a:b] = sensed[0, nstep - 1 :: nstep]

    def _support_until_gripped(self) -> bool:
        """Until both pads touch the handle, the box's return mechanism holds it still."""
        _, d = self._sim()
        if self._pad_contacts() == (True, True):
            return False
        free = d.joint(OBJECT_FREE)
        free.qvel[:] = 0.0
        free.qacc_warmstart[:] = 0.0
        return True

    def _ramp(self, width: float, force: float, seconds: float, hold: float) -> Trajectory:
        _, d = self._sim()
        start = d.joint(GRIP_GEL).qpos[0] + d.joint(GRIP_RIGID).qpos[0]
        n_ramp = max(1, int(seconds * SAMPLE_RATE_HZ))
        n_hold = int(hold * SAMPLE_RATE_HZ)
        w = np.concatenate([np.linspace(start, width, n_ramp), np.full(n_hold, width)])
        n = len(w)
        return Trajectory(
            rate_hz=SAMPLE_RATE_HZ,
            wrist_z=np.full(n, d.actuator(WRIST_Z).ctrl[0]),
            wrist_angle=np.full(n, d.actuator(WRIST_ANGLE).ctrl[0]),
            gripper_width=w,
            gripper_force=np.full(n, force),
            quasi_static=True,
        )

    def grasp(self, width_m: float, force_n: float) -> SimTrajectoryResult:
        self._require_open("grasp")
        width = width_m - self.config.width_offset_m
        return self._execute(self._ramp(width, force_n, 0.08, 0.12))

    def release(self) -> SimTrajectoryResult:
        self._require_open("release")
        return self._execute(self._ramp(OPEN_WIDTH, 5.0, 0.05, 0.0))

    def reset(self) -> bool:
        """Open the gripper and let the object fall into the recycle box."""
        self._require_open("reset")
        self._hold_object = False
        self.release()
        m, d = self._sim()
        m.opt.timestep = rig.COARSE_TIMESTEP  # a free fall: nothing to resolve
        per_check = round(0.01 / m.opt.timestep)
        height = d.joint(OBJECT_FREE).qpos[2:3]  # a view: follows the steps
        for _ in range(40):  # at most 0.4 s of fall
            mujoco.mj_step(m, d, per_check)
            self.steps += per_check
            if height[0] < rig.HOME_Z - 0.1:
                return True
        return False

    # --- sensing ---------------------------------------------------------------------
    def _pad_contacts(self) -> tuple[bool, bool]:
        _, d = self._sim()
        geoms = d.contact.geom[: d.ncon]
        handle = (geoms == self._geom_handle).any(axis=1)
        gel = handle & (geoms == self._geom_gel).any(axis=1)
        rigid = handle & (geoms == self._geom_rigid).any(axis=1)
        return bool(gel.any()), bool(rigid.any())

    def object_in_hand(self) -> bool:
        return any(self._pad_contacts())

    def object_angle(self) -> float:
        _, d = self._sim()
        return float(in_hand_angles(d.joint(OBJECT_FREE).qpos[3:], d.joint(WRIST_ANGLE).qpos[0]))

    def _gel_snapshot(self) -> np.ndarray:
        """What the marker model needs of this instant: the time and the sensors."""
        _, d = self._sim()
        return np.concatenate([[d.time], d.sensordata])

    def _fields(
        self, snapshots: np.ndarray, t0: float, reads: np.ndarray | None = None
    ) -> list[TactileReading]:
        """The fields at `reads` (indices into `snapshots`; None: every snapshot is a read)."""
        times = snapshots[:, 0]
        loads = gel_loads(snapshots, self.contact_mu, self._edge_m)
        fields = self.markers.read(loads, times, self.rng, reads)
        read_times = times if reads is None else times[reads]
        out = [
            TactileReading(field=f, time_s=t - t0) for f, t in zip(fields, read_times, strict=True)
        ]
        if self.config.render_frames:
            for r in out:
                r.frame = render_frame(r.field)
        return out

    def read_tactile(self) -> TactileReading:
        _, d = self._sim()
        return self._fields(self._gel_snapshot()[None], d.time)[0]
