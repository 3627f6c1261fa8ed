"""A fit's folder: FIT/fitted.toml (the recipe with the estimates), FIT/report.md, FIT/fit.json,
and the Rerun recording of measured against simulated angles on the held-out trials."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swingctl.config.recipe import PhysicsSettings, Recipe
from swingctl.data.schema import atomic_write_bytes, write_json
from swingctl.record.recording import Recorder
from swingctl.sysid.fit import FitResult, Residuals
from swingctl.sysid.params import NOT_FITTED
from swingctl.sysid.replay import Replayed, Trials, with_physics


def fitted_toml(recipe: Recipe, physics: PhysicsSettings, source: str) -> str:
    from swingctl.sweep.space import to_toml

    data = with_physics(recipe, physics).as_dict()
    return to_toml(data, f"{recipe.name}, its [sim.physics] fitted by `swingctl sysid` to {source}")


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def residual_rows(before: Residuals, after: Residuals | None) -> list[str]:
    def cell(r: Residuals, key: str) -> str:
        v = getattr(r, key)
        return "-" if v is None else _fmt(v)

    head = ["| held-out residual | before | after |", "|---|---|---|"]
    keys = [
        ("final-angle MAE (deg)", "final_mae_deg"),
        ("angle-trajectory RMSE (deg)", "angle_rmse_deg"),
        ("tactile field RMSE (marker pitches)", "tactile_rmse"),
        ("replays that dropped the object", "dropped"),
        ("trials", "trials"),
    ]
    return head + [
        f"| {label} | {cell(before, k)} | {'-' if after is None else cell(after, k)} |"
        for label, k in keys
    ]


def markdown(result: FitResult, source: str, recipe_name: str) -> str:
    lines = [
        f"# System identification: `{source}` against the recipe `{recipe_name}`",
        "",
        f"Fitted on {len(result.train_objects)} objects ({', '.join(result.train_objects)}); "
        f"held out: {', '.join(result.heldout_objects) or 'none (the residuals are the fit own)'}.",
        "",
        "| parameter | where | start | estimate | 95 % interval | at a bound | identifiable |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in result.estimates:
        lo, hi = e.value - e.half_width, e.value + e.half_width
        interval = f"[{_fmt(lo)}, {_fmt(hi)}]" if np.isfinite(e.half_width) else "unbounded"
        lines.append(
            f"| `{e.name}` | {e.where} | {_fmt(e.start)} | {_fmt(e.value)} | {interval} | "
            f"{'yes' if e.at_bound else 'no'} | {'yes' if e.identifiable else 'no'} |"
        )
    lines += ["", *residual_rows(result.before, result.after), ""]
    for stage, ident in result.identifiability.items():
        sv = ", ".join(f"{v:.3g}" for v in ident.singular_values)
        lines.append(f"**Identifiability ({stage}).** Jacobian singular values / largest: {sv}.")
        pairs = ident.confounded()
        if pairs:
            lines.append(
                "Confounded (|correlation| >= 0.9): "
                + "; ".join(f"`{a}` and `{b}` ({r:+.2f})" for a, b, r in pairs)
                + "."
            )
        else:
            lines.append("No pair correlates at |r| >= 0.9.")
        lines.append("")
    lines += [
        "Not fitted (noise spreads, not values a trajectory shows): "
        + ", ".join(f"`{n}`" for n in NOT_FITTED)
        + ".",
        "",
        f"Evaluations: {result.evaluations}; seconds: "
        + ", ".join(f"{k} {v:.1f}" for k, v in result.seconds.items())
        + ".",
        "",
    ]
    return "\n".join(lines)


def record(path: Path, trials: Trials, runs: dict[str, Replayed], recipe_name: str) -> None:
    """Measured and simulated in-hand angle (and wrist angle) per held-out trial, on the
    trial's own swing time: `sysid/trial_<id>/angle/{measured,<run>}`."""
    import rerun as rr

    with Recorder("sysid", path=path, recipe_name=recipe_name) as rec:
        for i in range(len(trials)):
            tid = int(trials.trial_id[i])
            base = f"sysid/trial_{tid}"
            series = {"measured": (trials.angle_deg[i], trials.wrist_deg[i])}
            series.update({k: (r.angle_deg[i], r.wrist_deg[i]) for k, r in runs.items()})
            t = np.asarray(trials.time_s[i], float)
            for name, (angle, wrist) in series.items():
                idx = [rr.TimeColumn("swing_time", duration=t)]
                rec.send_columns(f"{base}/angle/{name}", idx, rr.Scalars.columns(scalars=angle))
                rec.send_columns(f"{base}/wrist/{name}", idx, rr.Scalars.columns(scalars=wrist))
            rec.log(
                f"{base}/object",
                rr.TextDocument(f"{trials.object_id[i]}, width {trials.width_mm[i]:.2f} mm"),
                static=True,
            )


def write(
    out: Path,
    recipe: Recipe,
    result: FitResult,
    source: str,
    *,
    recording: bool = True,
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "fitted.toml", fitted_toml(recipe, result.physics, source).encode())
    atomic_write_bytes(out / "report.md", markdown(result, source, recipe.name).encode())
    payload = result.as_dict()
    write_json(out / "fit.json", payload)
    if recording and result.held_replay is not None and result.held is not None:
        before, after = result.held_replay
        rec_path = out / "sysid.rrd"
        rec_path.unlink(missing_ok=True)
        record(rec_path, result.held, {"sim_start": before, "sim_fitted": after}, recipe.name)
    return payload
