"""A trial's frames as the dataset stores them: which stage, when, and what was commanded.

A swingctl dataset keeps, per trial, the tactile fields that the exploration read (`tilt`: one
field per tilt angle, each the mean over the end of its hold; `shake`: one per shake frame),
not the robot's series. So a trial's frames are those reads, in time order. Their times and
the command at each come from the recipe in the manifest, as the collect made them: the tilt
and shake trajectories (`stages.tilt.trajectory`, `stages.shake.trajectory`) are fixed by the
recipe alone (the same for every trial: exploration does not depend on the trial), and a field
is read after the trajectory sample `tactile_at` names. Times count from the start of the
tilt (the grasp before it lasts as long as the backend takes: the dataset does not say).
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
    return FrameLayout(
        stage=("tilt",) * len(tilt_at) + ("shake",) * len(shake_at),
        time_s=times,
        command=command,
        fps=max(1, round(s.rate_hz / per_frame)),
        control_hz=float(s.rate_hz),
        tilt_frames=len(tilt_at),
        shake_frames=len(shake_at),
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
