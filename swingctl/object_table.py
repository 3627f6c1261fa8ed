"""The recipe's objects as a user sees them (`swingctl objects`), and the one message for an
object id that is not there: it names the close matches, so ids can be found by mistake too."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from backends.base import ObjectSpec
    from swingctl.recipe import Recipe


def close_matches(name: str, known: Sequence[str], n: int = 3) -> list[str]:
    """The ids most like `name`: by difflib, else by a shared material (`foam-7g` -> foam-...)."""
    found = difflib.get_close_matches(name, known, n=n, cutoff=0.5)
    if not found:
        head = name.split("@")[0].split("-")[0]
        found = [k for k in known if k.startswith(head)][:n]
    return found


def unknown_object_message(name: str, known: Sequence[str], recipe_name: str) -> str:
    near = close_matches(name, known)
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    return (
        f"unknown object {name!r} in recipe {recipe_name!r}{hint} "
        f"(`swingctl objects RECIPE` lists all {len(known)})"
    )


def _properties(s: ObjectSpec) -> dict[str, float]:
    return {
        "mu": round(s.mu, 3),
        "thickness_mm": round(s.handle_thickness_m * 1000, 2),
        "mass_g": round(s.mass_kg * 1000, 2),
        "com_mm": round(s.com_m * 1000, 1),
        "moi_gm2": round(s.moi_kgm2 * 1000, 3),
    }


def specimens_on(recipe: Recipe) -> bool:
    """Whether the recipe's rig holds specimens (the sim with `[sim] specimens`)."""
    return recipe.backend == "sim" and recipe.sim.specimens


def object_rows(recipe: Recipe) -> list[dict[str, Any]]:
    """One row per object: id, material, its nominal mu, thickness, mass, centre of mass and
    moment of inertia, and (where the rig holds specimens) the specimen's actual ones, split."""
    from swingctl.backend_factory import sim_config

    unseen = set(recipe.splits.unseen_test_objects)
    config = sim_config(recipe)
    rows = []
    for s in recipe.object_specs():
        row: dict[str, Any] = {"object_id": s.object_id, "material": s.material}
        row["nominal"] = _properties(s)
        if specimens_on(recipe):
            row["actual"] = _properties(config.specimen(s).actual)
        row["split"] = "unseen test" if s.object_id in unseen else "train"
        rows.append(row)
    return rows


def gel_line(recipe: Recipe) -> str:
    """What the rig's gel is, in one line."""
    from swingctl.backend_factory import sim_config

    if not specimens_on(recipe):
        return "objects as drawn, nominal gel ([sim] specimens = false, or the real rig)"
    factor = sim_config(recipe).gel_modulus_factor
    return (
        f"specimens of seed {recipe.seed} (nominal -> actual); "
        f"the gel's modulus {factor:.3f} x nominal"
    )
