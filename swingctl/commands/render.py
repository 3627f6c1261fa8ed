"""What more than one command draws, drawn one way: the dry run's plan, the findings table.

Commands import this, never each other.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from swingctl.common.errors import UserError

if TYPE_CHECKING:
    from swingctl.config.recipe import Recipe


def show_plan(r: Recipe, backend: str, stage: str | None, as_json: bool) -> None:
    """--dry-run: the trial's motions on the rig, planned and checked, nothing moved."""
    if backend != "hardware":
        raise UserError("--dry-run plans the real rig's motions; it needs --backend hardware")
    from swingctl.rig.factory import hardware_plan

    print_plan(hardware_plan(r, stage), r.name, as_json)


def print_plan(plans: list, recipe_name: str, as_json: bool) -> None:
    """--dry-run's output: what each stage of a trial asks of the robot (nothing moved)."""
    rows = [p.as_dict() for p in plans]
    trial_s = round(sum(p.duration_s for p in plans), 2)
    if as_json:
        payload = {"recipe": recipe_name, "backend": "hardware", "dry_run": True}
        print(json.dumps(payload | {"trial_s": trial_s, "stages": rows}, indent=2))
        return
    table = Table(title=f"dry run of {recipe_name} on the robot (nothing moved): {trial_s} s")
    for col in ("stage", "s", "samples", "peak joint speed", "peak current", "closest limit"):
        table.add_column(col, justify="right" if col in ("s", "samples") else "left")
    for p in plans:
        table.add_row(
            p.stage,
            f"{p.duration_s:.2f}",
            str(p.samples),
            f"{p.peak_joint} {p.peak_joint_speed_rad_s:.2f} rad/s",
            f"{p.peak_current_a:.2f} A",
            f"{p.closest_limit} ({p.limit_use:.0%})",
        )
    Console().print(table)


VERDICT_STYLE = {
    "holds": "green",
    "fails": "red",
    "unresolved at this size": "yellow",
    "not tested": "dim",
    "equivalent": "cyan",
}


def findings_table(payload: dict[str, Any]) -> Table:
    """The paper's claims (a report's or reproduce's `findings`), each with its verdict from its
    95 % interval; below, what they rest on and pp's seen-to-unseen change."""
    t = Table(title="Findings (the paper's claims, here)", title_justify="left")
    basis, pp = payload.get("findings_basis"), payload.get("pp_seen_to_unseen")
    notes = ([f"Resting on {basis['text']}."] if basis else []) + (
        [f"Diagnostic: {pp['text']}."] if pp else []
    )
    if notes:
        t.caption, t.caption_justify = escape("\n".join(notes)), "left"
    t.add_column("claim")
    t.add_column("verdict")
    t.add_column("evidence (95 % interval)")
    for f in payload.get("findings") or []:
        verdict = f.get("verdict", "not tested")
        style = VERDICT_STYLE.get(verdict, "")
        evidence = f["evidence"] + (f"; but {f['untrained']}" if f.get("untrained") else "")
        t.add_row(escape(f["claim"]), f"[{style}]{escape(verdict)}[/]", escape(evidence))
    return t


def verdicts_table(verdicts: list[dict[str, Any]]) -> Table:
    """The family's verdicts (reproduce's `verdicts`): each claim raw (its own 95 % interval)
    and adjusted (Holm's step-down over the family), and the rule that decided it."""
    t = Table(
        title=f"Verdicts: {len(verdicts)} claims, Holm-adjusted over the family",
        title_justify="left",
    )
    for col in ("claim", "raw", "adjusted", "p (adjusted)", "decided by"):
        t.add_column(col)
    for v in verdicts:
        p = "-" if v["p_adjusted"] is None else f"{v['p_adjusted']:.3g}"
        cells = [VERDICT_STYLE.get(v[k], "") for k in ("raw", "adjusted")]
        t.add_row(
            escape(v["claim"]),
            f"[{cells[0]}]{escape(v['raw'])}[/]",
            f"[{cells[1]}]{escape(v['adjusted'])}[/]",
            p,
            escape(v["rule"]),
        )
    return t
