"""The recipes' test splits stay fresh (issue 35): the quick and the decisive recipe's specimens
are in no other recipe's test split, and no other recipe or sister grid holds theirs; every
unseen object of the decisive recipe has its (mass, position) in training in another material."""

from __future__ import annotations

from pathlib import Path

import pytest

from swingctl.config.recipe import Recipe, load

ROOT = Path(__file__).resolve().parents[1]
SIM_RECIPES = [p for p in sorted((ROOT / "recipes").glob("*.toml")) if p.stem != "hardware"]
SISTERS = sorted((ROOT / "benchmarks").glob("sister_grid*.toml"))


def specimens(r: Recipe) -> set[tuple[str, int]]:
    """Every object as the specimen it is: (object id, the seed that built it)."""
    return {(s.object_id, r.specimen_seed) for s in r.objects.specs()}


def held_out(r: Recipe) -> set[tuple[str, int]]:
    return {(o, r.specimen_seed) for o in r.splits.unseen_test_objects}


@pytest.mark.parametrize("name", ["quick", "decisive"])
def test_a_fresh_recipe_shares_no_specimen_with_a_test_split(name: str) -> None:
    mine = load(ROOT / "recipes" / f"{name}.toml")
    assert held_out(mine), name
    for path in [*SIM_RECIPES, *SISTERS]:
        if path.stem == name:
            continue
        other = load(path)
        assert not specimens(mine) & held_out(other), (name, path.name)
        assert not held_out(mine) & specimens(other), (name, path.name)


def test_the_decisive_unseen_objects_are_new_combinations_of_known_parts() -> None:
    r = load(ROOT / "recipes" / "decisive.toml")
    specs = {s.object_id: s for s in r.objects.specs()}
    unseen = set(r.splits.unseen_test_objects)
    assert len(unseen) == 24 and len(specs) == 72
    train = [s for k, s in specs.items() if k not in unseen]
    for k in unseen:
        s = specs[k]
        pair = [
            t for t in train if (t.disk_mass_kg, t.disk_pos_m) == (s.disk_mass_kg, s.disk_pos_m)
        ]
        assert {t.material for t in pair} == {"foam", "tape", "plastic"} - {s.material}, k
    materials = sorted(specs[k].material for k in unseen)
    assert materials.count("foam") == materials.count("tape") == materials.count("plastic") == 8
