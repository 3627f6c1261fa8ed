"""`swingctl swing`: one deployed swing-up (explore, choose the width, swing, and with the
closed loop re-tighten on feedback), logged, and what it prints."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swingctl.common import console
from swingctl.config.recipe import Recipe
from swingctl.deploy.swing_up import (
    Predictor,
    check_sensor,
    check_target_angle,
    load_predictor,
    log_swing,
    reach,
    recipe_of,
    result_dict,
    swing_up,
    unreachable_message,
)


def prepare(
    run: Path,
    target: float,
    recipe: Path | None,
    variant: str | None,
    device: str,
    closed_loop: bool,
) -> tuple[Predictor, Recipe]:
    """Everything refused before the robot moves: the target, the run, the recipe, the sensor."""
    check_target_angle(target)
    predictor = load_predictor(run, variant, device=device)
    r = recipe_of(predictor, recipe)
    if closed_loop:
        check_sensor(r, "--closed-loop")
    return predictor, r


def pick_object(r: Recipe, object_id: str | None):
    """The object asked for, else the first unseen test object, else the recipe's first."""
    if object_id:
        return r.object(object_id)
    return r.object((r.splits.unseen_test_objects or [r.object_specs()[0].object_id])[0])


def run_swing(
    r: Recipe,
    predictor: Predictor,
    obj,
    target: float,
    seed: int,
    backend: str,
    strategy: str | None,
    closed_loop: bool,
    rec,
) -> dict[str, Any]:
    """The swing-up on `backend`, logged to `rec`; its result (with why a target looks
    unreachable, printed as a warning)."""
    from swingctl.rig.factory import make_backend

    settings = r.deploy if strategy is None else r.deploy.model_copy(update={"strategy": strategy})
    with make_backend(r, backend) as robot:
        up = swing_up(robot, r, obj, seed, target, predictor, settings, closed_loop)
    why = reach(up, obj, predictor)
    result = result_dict(up, obj, settings.strategy) | why
    result |= {
        "variant": predictor.variant,
        "seed": seed,
        "recording": str(rec.path) if rec.path else None,
    }
    with rec:
        log_swing(rec, up, 0)
    if not up.decision.reachable:
        from rich.markup import escape

        console.err.print(f"[yellow]{escape(unreachable_message(target, obj, why))}[/]")
    return result
