"""Builds the backend a command asked for from the recipe: the one way from a recipe to a rig.

The recipe's `backend` is the default; a command's `--backend` overrides it only when given
(`backend_name`). The hardware backend is built from the recipe's `[hardware]` table alone
(`HardwareConfig`, paths already resolved against the recipe's folder by `recipe.load`), and
its calibration file is read and checked before any servo is powered.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from backends.base import Backend
from swingctl.common.errors import UserError
from swingctl.config.recipe import PhysicsSettings, Recipe

if TYPE_CHECKING:
    from backends.sim.backend import SimConfig

BACKENDS = ("sim", "hardware")


def backend_name(recipe: Recipe, given: str | None) -> str:
    """`--backend` if given, else the recipe's; refuses an unknown name."""
    name = given if given is not None else recipe.backend
    if name not in BACKENDS:
        raise UserError(f"--backend must be sim or hardware, not {name!r}")
    return name


def sim_config(
    recipe: Recipe, *, record_poses: bool = False, render_frames: bool = False
) -> SimConfig:
    from backends.sim.backend import SimConfig  # MuJoCo: only for the sim

    return SimConfig(
        **physics_config(recipe.sim.physics, recipe.sim.noise_scale),
        render_frames=recipe.sim.render_frames or render_frames,
        record_poses=record_poses,
        specimen_seed=recipe.specimen_seed if recipe.sim.specimens else None,
        gel_seed=recipe.seed,
    )


def physics_config(p: PhysicsSettings, noise_scale: float = 1.0) -> dict[str, Any]:
    """The [sim.physics] table as the sim's SimConfig fields (the backend knows no recipe)."""
    from backends.sim.backend import SimNoise
    from backends.sim.gelsight import GelSettings
    from backends.sim.rig import ServoGains

    return {
        "noise": SimNoise(
            rate_std=p.rate_error_sd,
            gripper_lag_std_s=p.gripper_lag_sd_s,
            amplitude_std=p.wrist_gain_error_sd,
            servo_std_deg=p.servo_wander_sd_deg,
            servo_noise_s=p.servo_wander_s,
        ).scaled(noise_scale),
        "gains": ServoGains(
            wrist_z_kp=p.wrist_z_kp,
            wrist_z_kv=p.wrist_z_kv,
            wrist_angle_kp=p.wrist_angle_kp,
            wrist_angle_kv=p.wrist_angle_kv,
            pad_kp=p.pad_kp,
            pad_kv=p.pad_kv,
        ),
        "gel": GelSettings(young_modulus_pa=p.gel_modulus_pa, lag_s=p.gel_lag_s),
        "material_mu": {"foam": p.foam_mu, "plastic": p.plastic_mu, "tape": p.tape_mu},
        "material_timeconst_s": {
            "foam": p.foam_timeconst_s,
            "plastic": p.plastic_timeconst_s,
            "tape": p.tape_timeconst_s,
        },
        "gel_timeconst_s": p.gel_timeconst_s,
        "angle_latency_s": p.angle_latency_s,
        "width_offset_m": p.width_offset_mm / 1000,
    }


def hardware_calibration(recipe: Recipe) -> Any:
    """The recipe's calibration (or the defaults); a missing, malformed or too wide file is a
    UserError, raised before anything opens the bus."""
    from backends.hardware.calibration import Calibration, CalibrationError

    path = recipe.hardware.calibration
    try:
        return Calibration.load(path) if path else Calibration()
    except CalibrationError as exc:
        raise UserError(f"[hardware] calibration: {exc}") from None


def make_backend(
    recipe: Recipe,
    name: str | None = None,
    *,
    record_poses: bool = False,
    render_frames: bool = False,
) -> Backend:
    name = backend_name(recipe, name)
    if name == "sim":
        from backends.sim.backend import SimBackend

        return SimBackend(
            sim_config(recipe, record_poses=record_poses, render_frames=render_frames)
        )
    hardware_plan(recipe)  # a bad calibration or a trial over a limit: refused, nothing moved
    try:
        from backends.hardware.backend import HardwareBackend
    except ImportError as exc:  # pragma: no cover - the hardware backend ships with swingctl
        raise UserError(f"hardware backend unavailable ({exc})") from None
    return HardwareBackend(recipe.hardware)


def trial_stages(recipe: Recipe, only: str | None = None) -> list[tuple[str, Any]]:
    """A trial's stages on the rig, in order, as the hardware plans them: grasp, tilt, shake,
    the swing at the recipe's narrowest and widest widths, reset. `only`: grasp and that."""
    from backends.hardware.dry_run import GripperMove
    from stages import shake, swing, tilt

    g = recipe.grasp
    w, f = g.width_mm / 1000.0, g.force_n
    lo, hi = recipe.swing.width_range_mm
    out: list[tuple[str, Any]] = [("grasp", GripperMove(w, f))]
    if only in (None, "tilt"):
        out.append(("tilt", tilt.trajectory(recipe.tilt, w, f)))
    if only in (None, "shake"):
        out.append(("shake", shake.trajectory(recipe.shake, w, f)))
    if only in (None, "swing"):
        out.append((f"swing {lo:g} mm", swing.trajectory(recipe.swing, lo, w, f)))
        out.append((f"swing {hi:g} mm", swing.trajectory(recipe.swing, hi, w, f)))
    if only in (None, "reset"):
        cal = hardware_calibration(recipe)
        out.append(("reset", GripperMove(cal.gripper.open_width_m, cal.gripper.max_force_n / 2)))
    return out


def hardware_plan(recipe: Recipe, only: str | None = None) -> list[Any]:
    """The trial planned on the real rig, moving nothing (no bus is opened); a stage that
    would exceed a limit is a UserError that names it."""
    from backends.hardware.dry_run import plan_stages
    from backends.hardware.motion import LimitError

    cal = hardware_calibration(recipe)
    try:
        return plan_stages(trial_stages(recipe, only), recipe.hardware, cal)
    except LimitError as exc:
        why = str(exc).replace("; nothing was sent", "")
        raise UserError(f"the recipe's {why}: refused before the robot moves") from None
