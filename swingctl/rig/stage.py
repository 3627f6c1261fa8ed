"""`swingctl stage NAME`: one stage of the rig alone on one object (after the grasp it needs),
and what it prints of the trial that ran it; or the rig's scene written as MJCF."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from swingctl.common.errors import UserError

if TYPE_CHECKING:
    from backends.base import ObjectSpec
    from stages.trial import TrialRecord
    from swingctl.config.recipe import Recipe
    from swingctl.record.recording import Recorder

STAGES = ("grasp", "tilt", "shake", "swing", "reset", "scene")


def check_stage(name: str) -> None:
    if name not in STAGES:
        raise UserError(f"unknown stage {name!r} (one of: {', '.join(STAGES)})")


def stage_width(r: Recipe, name: str, width: float | None) -> float:
    """The swing width of the trial, mm: the given one (swing needs it, within the recipe's
    range), else the middle of the range."""
    lo, hi = r.swing.width_range_mm
    if name == "swing" and width is None:
        raise UserError(f"stage swing needs --width MM (the recipe's range is {lo:g}-{hi:g} mm)")
    w = (lo + hi) / 2 if width is None else width
    if name == "swing" and not lo <= w <= hi:
        raise UserError(f"--width {w:g} mm is outside the recipe's range {lo:g}-{hi:g} mm")
    return w


def run_stage(
    r: Recipe, backend_name: str, spec: ObjectSpec, seed: int, w: float, name: str, rec: Recorder
) -> dict[str, Any]:
    """The trial with only the grasp and stage `name`, logged to `rec`; what it measured."""
    from stages import trial
    from swingctl.data.dataset import trial_row
    from swingctl.rig.factory import make_backend

    full = rec.enabled and rec.level == "full"
    with make_backend(r, backend_name, record_poses=full, render_frames=full) as backend:
        record = trial.run(backend, r, spec, seed, w, only={"grasp", name})
    result = {"stage": name, "object_id": spec.object_id, "seed": seed}
    result |= stage_result(name, record)
    with rec:
        rec.log_trial(trial_row(record), record.stages)
    result["recording"] = str(rec.path) if rec.path else None
    return result


def stage_result(name: str, record: TrialRecord) -> dict[str, Any]:
    """What `stage NAME` prints of the trial that ran it."""
    grasp = record.stages["grasp"]
    if name == "grasp":
        return {"in_hand": grasp.in_hand, "width_mm": float(grasp.gripper_width[-1] * 1000)}
    if name in ("tilt", "shake"):
        import numpy as np

        fields = getattr(record.exploration, name)
        mag = np.linalg.norm(fields, axis=-1)
        measured = record.stages.get(name, grasp)
        return {
            "frames": int(len(fields)),
            "mean_displacement": [round(float(x), 5) for x in mag.mean(axis=(1, 2))],
            "in_hand": measured.in_hand,
        }
    if name == "swing":
        return {
            "width_mm": record.width_mm,
            "final_angle_deg": record.final_angle_deg,
            "outcome": record.outcome,
        }
    return {"reached_box": record.reached_box}


def write_scene(r: Recipe, spec: ObjectSpec, out: Path | None) -> None:
    """The rig with the object `spec`, as the recipe `r`'s sim holds it (its specimen, its
    gel), as an MJCF file `out` (never overwritten)."""
    import mujoco

    from backends.sim import rig
    from swingctl.rig.factory import sim_config

    if out is None:
        raise UserError("stage scene needs --out FILE.xml")
    if out.exists():
        raise UserError(f"{out}: exists; not overwriting")
    config = sim_config(r)
    model = rig.compile_model(config.specimen(spec), gel_modulus_factor=config.gel_modulus_factor)
    out.parent.mkdir(parents=True, exist_ok=True)
    mujoco.mj_saveLastXML(str(out), model)
