"""The recipe's objects as a user sees them (`swingctl objects`), and the one message for an
object id that is not there: it names the close matches, so ids can be found by mistake too."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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


def object_rows(recipe: Recipe) -> list[dict[str, Any]]:
    """One row per object: id, material, mu, mass, centre of mass, moment of inertia, split."""
    unseen = set(recipe.splits.unseen_test_objects)
    return [
        {
            "object_id": s.object_id,
            "material": s.material,
            "mu": s.mu,
            "mass_g": round(s.mass_kg * 1000, 2),
            "com_mm": round(s.com_m * 1000, 1),
            "moi_gm2": round(s.moi_kgm2 * 1000, 3),
            "split": "unseen test" if s.object_id in unseen else "train",
        }
        for s in recipe.object_specs()
    ]
