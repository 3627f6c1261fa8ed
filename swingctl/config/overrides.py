"""A recipe file as a command runs it: loaded, with the command line's overrides applied."""

from __future__ import annotations

from pathlib import Path

from swingctl.common.errors import UserError


def load_recipe(
    path: Path,
    *,
    seed: int | None = None,
    trials_per_object: int | None = None,
    train_seed: int | None = None,
):
    from swingctl.config import recipe as recipes

    r = recipes.load(path)
    update: dict = {}
    if seed is not None:
        update["seed"] = seed
    if train_seed is not None:  # learning only: the dataset stays the recipe's
        update["train"] = {**r.as_dict()["train"], "seed": train_seed}
    if trials_per_object is not None:
        if trials_per_object < 1:
            raise UserError("--trials-per-object must be at least 1")
        update["trials_per_object"] = trials_per_object
    return recipes.from_dict({**r.as_dict(), **update}, str(path)) if update else r
