"""A trial's frames as the dataset stores them: which stage, when, and what was commanded.

A swingctl dataset keeps, per trial, the tactile fields that the exploration read (`tilt`: one
field per tilt angle, each the mean over the end of its hold; `shake`: one per shake frame),
not the robot's series. So a trial's frames are those reads, in time order. Their times and
the command at each come from the recipe in the manifest, as the collect made them: the tilt
and shake trajectories (`stages.tilt.trajectory`, `stages.shake.trajectory`) are fixed by the
recipe alone (the same for every trial: exploration does not depend on the trial), and a field
is read after the trajectory sample `tactile_at` names. Times count from the start of the
tilt (the grasp before it lasts as long as the backend takes: the dataset does not say).

Since schema 5 a trial also keeps its swing, one value per control sample (`swing_time_s`,
`swing_angle_deg`, `swing_command`, `swing_measured`): those samples follow the exploration
as frames of their own (`swing_frames`), at the swing's control rate, timed from the end of
the shake's trajectory (the dataset keeps no gap between the two: none is assumed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from swingctl.common.errors import UserError

COMMAND_NAMES = ("wrist_z_m", "wrist_angle_rad", "gripper_width_m", "gripper_force_n")


@dataclass(frozen=True)
class FrameLayout:
    """The frames of one trial: tilt reads then shake reads."""

    stage: tuple[str, ...]  # per frame: "tilt" or "shake"
    time_s: np.ndarray  # (F,) float, from the start of the tilt
    command: np.ndarray  # (F, 4) float: wrist z (m), wrist angle (rad), width (m), force (N)
    fps: int  # the shake's frame rate: the rate of the stored series
    control_hz: float  # the trajectories' sample rate
    tilt_frames: int
    shake_frames: int
    shake_end_s: float = 0.0  # the end of the shake's trajectory: the swing's time 0
    force_n: float = 0.0  # the grasp's force: the swing's commanded force (the dataset omits it)
    swing_hz: float | None = None  # the recipe's swing control rate (None: not readable)


def layout(manifest: dict[str, Any], tilt_frames: int, shake_frames: int) -> FrameLayout:
    """The frames of a dataset's trials, from the recipe in its manifest; `tilt_frames` and
    `shake_frames`: the stored tensors' lengths (checked against the recipe's)."""
    from pydantic import ValidationError

    from stages import grasp, shake, tilt

    recipe = manifest.get("recipe")
    if not isinstance(recipe, dict):
        raise UserError("the dataset's manifest holds no recipe: its frames cannot be timed")
    try:  # only the tables that time the frames: the rest of an old recipe may have moved on
        g = grasp.GraspSettings.model_validate(recipe.get("grasp", {}))
        tilt_s = tilt.TiltSettings.model_validate(recipe.get("tilt", {}))
        shake_s = shake.ShakeSettings.model_validate(recipe.get("shake", {}))
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(map(str, first["loc"]))
        raise UserError(f"the dataset's recipe: {where}: {first['msg']}") from None
    width, force = g.width_mm / 1000.0, g.force_n
    t = tilt.trajectory(tilt_s, width, force)
    per_angle = tilt.frames_per_angle(tilt_s)
    tilt_at = np.asarray(t.tactile_at)[per_angle - 1 :: per_angle]  # the end of each window
    s = shake.trajectory(shake_s, width, force)
    shake_at = np.asarray(s.tactile_at)
    if len(tilt_at) != tilt_frames or len(shake_at) != shake_frames:
        raise UserError(
            f"the dataset stores {tilt_frames} tilt and {shake_frames} shake fields per trial, "
            f"its recipe reads {len(tilt_at)} and {len(shake_at)}"
        )
    shake_start = len(t.wrist_angle) / t.rate_hz
    times = np.concatenate([(tilt_at + 1) / t.rate_hz, shake_start + (shake_at + 1) / s.rate_hz])
    command = np.concatenate([_command(t, tilt_at), _command(s, shake_at)])
    per_frame = max(1, round(s.rate_hz / shake_s.frame_hz))
    swing_hz: float | None
    try:  # informative only: the swing's frames are timed by their stored times
        from stages import swing

        swing_hz = float(swing.SwingSettings.model_validate(recipe.get("swing", {})).rate_hz)
    except ValidationError:
        swing_hz = None
    return FrameLayout(
        stage=("tilt",) * len(tilt_at) + ("shake",) * len(shake_at),
        time_s=times,
        command=command,
        fps=max(1, round(s.rate_hz / per_frame)),
        control_hz=float(s.rate_hz),
        tilt_frames=len(tilt_at),
        shake_frames=len(shake_at),
        shake_end_s=shake_start + len(s.wrist_angle) / s.rate_hz,
        force_n=float(force),
        swing_hz=swing_hz,
    )


def _command(traj: Any, at: np.ndarray) -> np.ndarray:
    return np.stack(
        [
            np.asarray(traj.wrist_z)[at],
            np.asarray(traj.wrist_angle)[at],
            np.asarray(traj.gripper_width)[at],
            np.asarray(traj.gripper_force)[at],
        ],
        axis=1,
    )


def swing_frames(
    at: FrameLayout,
    time_s: np.ndarray,
    angle_deg: np.ndarray,
    command: np.ndarray,
    measured: np.ndarray,
) -> dict[str, np.ndarray]:
    """One trial's swing (its schema-5 series, S samples; S = 0 where no swing ran or the
    shard predates them) as frames: time from the start of the tilt, the measured state
    (S, 3), the in-hand angle (S,) in degrees, the command (S, 4) with the grasp's force."""
    n = len(time_s)
    force = np.full((n, 1), at.force_n, np.float32)
    return {
        "time_s": (at.shake_end_s + np.asarray(time_s, np.float64)).astype(np.float32),
        "state": np.asarray(measured, np.float32).reshape(n, 3),
        "angle_deg": np.asarray(angle_deg, np.float32).reshape(n),
        "command": np.concatenate([np.asarray(command, np.float32).reshape(n, 3), force], 1),
    }
