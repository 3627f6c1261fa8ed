"""The recipe's objects as the rig builds them (`swingctl objects`): nominal, and where the
sim makes specimens, actual. An unknown id's message is the recipe's (unknown_object_message)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from backends.base import ObjectSpec
    from swingctl.config.recipe import Recipe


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
    from swingctl.rig.factory import sim_config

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
    from swingctl.rig.factory import sim_config

    if not specimens_on(recipe):
        return "objects as drawn, nominal gel ([sim] specimens = false, or the real rig)"
    factor = sim_config(recipe).gel_modulus_factor
    return (
        f"specimens of seed {recipe.specimen_seed} (nominal -> actual); "
        f"the gel's modulus {factor:.3f} x nominal"
    )
