"""The small interface every backend offers, so that a stage never asks which one it has.

Units are SI throughout (m, rad, N, s, kg). Angles about the grasp axis (the pads' normal)
are positive in the swing-up direction; an in-hand angle of 0 means the object hangs
straight down from the grasp point.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Self

import numpy as np

FIELD_ROWS = 12  # H: marker rows of the model's tactile grid (paper: W=14, H=12)
FIELD_COLS = 14  # W


class BackendError(RuntimeError):
    """A failure of the robot or the simulation that a stage cannot recover from."""


@dataclass(frozen=True)
class ObjectSpec:
    """A template object: a handle of one material, the rack, and one disk on the rack."""

    object_id: str
    material: str  # foam | tape | plastic
    mu: float  # sliding friction of the handle surface against the pads
    disk_mass_kg: float
    disk_pos_m: float  # distance of the disk centre below the grasp point
    mass_kg: float  # whole object
    com_m: float  # centre of mass below the grasp point
    moi_kgm2: float  # moment of inertia about the grasp axis through the grasp point
    handle_thickness_m: float = 0.010  # across the pads, coating included


@dataclass(frozen=True)
class Trajectory:
    """A time-parameterised command for the wrist and the gripper together.

    Sampled at `rate_hz`; the backend executes it whole (the paper buffered trajectories
    on the controller because streaming sample by sample added actuation noise).
    `tactile_at` lists the sample indices after which a tactile field is read.
    `quasi_static` says the motion is slow and the object held firmly throughout, so nothing
    in it happens faster than the sample rate: a simulator may integrate it with coarser steps.
    """

    rate_hz: float
    wrist_z: np.ndarray  # (N,) m, vertical offset of the wrist from its home height
    wrist_angle: np.ndarray  # (N,) rad, rotation about the grasp axis
    gripper_width: np.ndarray  # (N,) m, goal width between the pads
    gripper_force: np.ndarray  # (N,) N, force (current) limit of the gripper
    tactile_at: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    quasi_static: bool = False

    def __post_init__(self) -> None:
        n = len(self.wrist_z)
        for name in ("wrist_angle", "gripper_width", "gripper_force"):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f"trajectory: {name} has {len(getattr(self, name))} samples, not {n}"
                )
        if len(self.tactile_at) and (self.tactile_at.min() < 0 or self.tactile_at.max() >= n):
            raise ValueError("trajectory: tactile_at indexes past the trajectory")

    @property
    def n_samples(self) -> int:
        return len(self.wrist_z)

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.rate_hz


@dataclass
class TactileReading:
    """The marker displacement field (H x W x 2, in marker pitches) and, if any, the frame."""

    field: np.ndarray  # float32 (FIELD_ROWS, FIELD_COLS, 2)
    frame: np.ndarray | None = None  # uint8 (h, w, 3) image of the gel, where there is one
    time_s: float = 0.0  # when it was read, from the start of the trajectory that read it


@dataclass(frozen=True)
class Shape:
    """One solid of the rig in its body's frame, for a 3D view. `size` as MuJoCo gives it:
    half sizes for a box, (radius, half length) along z for a capsule or a cylinder."""

    body: str  # "" for the world
    name: str
    kind: str  # box | capsule | cylinder
    pos: tuple[float, ...]  # (3,) m
    size: tuple[float, ...]
    quat_wxyz: tuple[float, ...]
    rgba: tuple[float, ...]  # 0-1


@dataclass
class TrajectoryResult:
    """What was measured along a trajectory, one row per sample."""

    time_s: np.ndarray  # (N,) achieved sample times from the trajectory start
    wrist_z: np.ndarray  # (N,) m
    wrist_angle: np.ndarray  # (N,) rad
    gripper_width: np.ndarray  # (N,) m
    object_angle: np.ndarray  # (N,) rad, in-hand angle (continuous, not wrapped)
    tactile: list[TactileReading]  # one per index of Trajectory.tactile_at
    in_hand: bool  # False if the object left the hand during the trajectory
    # body name -> (N, 7) pos+quat (wxyz), where the backend knows its bodies' poses (the sim
    # when asked for them: SimConfig.record_poses); None elsewhere
    poses: dict[str, np.ndarray] | None = None
    # the solids those bodies carry (this object's own, where it is a specimen); with poses
    scene: tuple[Shape, ...] | None = None


@dataclass(frozen=True)
class SensorSpec:
    """An in-hand angle sensor for feedback during a trajectory: what it sees and how late.

    `kind`: "camera" (an external camera that sees the object and the gripper: the rig's ArUco
    angle camera) or "tactile" (the rotation the gel's markers show). `latency_s` is from the
    instant a reading is true to the instant the controller has it; `noise_rad` its standard
    deviation. A simulator imposes these; the real rig has its own and only reports them."""

    kind: str
    rate_hz: float
    latency_s: float
    noise_rad: float


@dataclass(frozen=True)
class AngleReading:
    """One reading of the in-hand angle: when it was true, when it arrived, its value."""

    true_at_s: float  # from the start of the trajectory
    arrived_s: float
    angle_rad: float


def hold_last(tail: np.ndarray, n: int) -> np.ndarray:
    """The first `n` samples of `tail`, its last value held past its end (a feedback tail
    laid over the samples a trajectory has left)."""
    tail = np.asarray(tail, float)
    return np.concatenate([tail[:n], np.full(max(0, n - len(tail)), tail[-1])])


class Feedback(ABC):
    """A controller that watches a trajectory while it runs and may re-tighten the gripper.

    The backend reads `sensor` at its rate and, after every sample of the trajectory, calls
    `observe` with the readings that arrived since the last call. A returned array replaces
    the gripper width commands of the remaining samples, from the next one on (the command a
    controller decides at a sample reaches the servo with the next sample's goal write)."""

    sensor: SensorSpec

    @abstractmethod
    def observe(self, sample: int, now_s: float, readings: list[AngleReading]) -> np.ndarray | None:
        """Readings that arrived by `now_s` (sample `sample`); a new width tail (m) or None."""


@dataclass(frozen=True)
class TrialState:
    """What the backend knows of the trial since the last `prepare`; NaN or 0 where it cannot
    know it (the real rig does not measure where the handle sits, nor its friction)."""

    grasp_offset_mm: float = float("nan")  # the handle's random offset from the nominal grasp
    contact_mu: float = float("nan")  # this grasp's friction coefficient at the pad
    # the object as built, where the backend knows it (the sim's specimen; None on hardware,
    # whose objects are what they are): its actual mu, mass, centre of mass, inertia, thickness
    actual: ObjectSpec | None = None
    steps: int = 0  # simulation steps taken since `prepare` (0 on hardware)


class Backend(ABC):
    """The verbs that stages use; both backends implement them, a stage never asks which.

    Lifecycle: `connect()` opens the robot (hardware: cameras, then the bus and torque; the
    sim: nothing to open); the first verb on a backend not yet connected connects it. `close()`
    shuts down safely and may be called any number of times; any verb after it is refused
    with a BackendError. `with backend:` connects and closes around a block.
    """

    name: str
    _connected: bool = False
    _closed: bool = False

    # --- lifecycle -------------------------------------------------------------------
    def connect(self) -> None:
        """Open the robot; refused after `close()`, nothing to do when already open."""
        if self._closed:
            raise BackendError(f"the {self.name} backend is closed; cannot connect")
        if not self._connected:
            self._connect()
            self._connected = True

    def close(self) -> None:
        """Shut down safely (hardware: torque off on every servo). Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._connected:
            self._disconnect()

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _require_open(self, what: str) -> None:
        """Refuse a verb after `close()`; connect a backend not yet connected."""
        if self._closed:
            raise BackendError(f"the {self.name} backend is closed; cannot {what}")
        self.connect()

    @abstractmethod
    def _connect(self) -> None:
        """Open what the backend drives (called once, by `connect`)."""

    @abstractmethod
    def _disconnect(self) -> None:
        """Shut down what `_connect` opened (called once, by `close`)."""

    # --- the verbs -------------------------------------------------------------------
    @abstractmethod
    def prepare(self, obj: ObjectSpec, seed: int) -> None:
        """Present `obj` at the pick-up pose (sim: build or re-seat it; hardware: wait)."""

    @abstractmethod
    def grasp(self, width_m: float, force_n: float) -> TrajectoryResult:
        """Close the gripper to `width_m` with the force limit `force_n` and hold."""

    @abstractmethod
    def execute(self, trajectory: Trajectory, feedback: Feedback | None = None) -> TrajectoryResult:
        """Run a whole trajectory and return what was measured along it; with `feedback`, read
        its sensor while the trajectory runs and apply the gripper widths it returns."""

    @abstractmethod
    def reset(self) -> bool:
        """Drop the object into the recycle box and return it to the pick-up pose.

        Returns whether the object reached the box (a reset that found the object
        already gone still succeeds)."""

    @abstractmethod
    def trial_state(self) -> TrialState:
        """What the backend knows of the trial since the last `prepare`."""
