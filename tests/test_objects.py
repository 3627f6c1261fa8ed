"""`swingctl objects RECIPE` lists what the recipe's object ids are; the manifest lists them."""

from __future__ import annotations

import json

from tests.conftest import RECIPES, run_cli


def test_objects_lists_ids_properties_and_split(home) -> None:
    r = run_cli(["objects", RECIPES / "smoke.toml", "--json"], home, timeout=60)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    ids = [row["object_id"] for row in rows]
    assert ids == ["foam-7.3g@115mm", "foam-14.5g@160mm", "tape-7.3g@115mm", "tape-14.5g@160mm"]
    by_id = {row["object_id"]: row for row in rows}
    assert by_id["foam-14.5g@160mm"]["split"] == "unseen test"
    assert by_id["tape-7.3g@115mm"]["split"] == "train"
    assert by_id["tape-7.3g@115mm"]["material"] == "tape"
    heavy, light = by_id["foam-14.5g@160mm"]["nominal"], by_id["foam-7.3g@115mm"]["nominal"]
    assert heavy["mass_g"] > light["mass_g"] > 15.6  # the rack alone weighs 15.6 g
    assert heavy["com_mm"] > light["com_mm"] and heavy["moi_gm2"] > light["moi_gm2"]
    assert heavy["thickness_mm"] == 10.0 and heavy["mu"] == 0.7
    table = run_cli(["objects", RECIPES / "smoke.toml"], home, timeout=60)
    assert table.returncode == 0 and all(i in table.stdout for i in ids)
    assert "specimens of seed 0" in table.stdout


def test_objects_shows_each_specimen_beside_its_drawing_and_off_when_turned_off(
    home, tmp_path
) -> None:
    rows = json.loads(run_cli(["objects", RECIPES / "smoke.toml", "--json"], home).stdout)
    for row in rows:
        nominal, actual = row["nominal"], row["actual"]
        assert actual != nominal  # every specimen is off its drawing somewhere
        assert abs(actual["thickness_mm"] - 10.0) < 1.0  # within a few tolerance bands
        assert abs(actual["mu"] / nominal["mu"] - 1) < 0.5
    assert len({r["actual"]["mu"] for r in rows}) == len(rows)  # no two specimens alike
    ideal = tmp_path / "ideal.toml"
    ideal.write_text((RECIPES / "smoke.toml").read_text() + "\n[sim]\nspecimens = false\n")
    off = run_cli(["objects", ideal, "--json"], home)
    assert off.returncode == 0, off.stderr
    assert all("actual" not in r for r in json.loads(off.stdout))


def test_close_matches_name_the_ids_a_typo_meant() -> None:
    from swingctl.config.recipe import close_matches

    known = ["foam-7.3g@115mm", "foam-14.5g@160mm", "tape-7.3g@115mm"]
    assert close_matches("foam-7g", known)[0] == "foam-7.3g@115mm"
    assert close_matches("tape-7.3g@115", known)[0] == "tape-7.3g@115mm"
    assert close_matches("lidar", known) == []


def test_the_manifest_lists_its_objects(tiny_dataset) -> None:
    out, _ = tiny_dataset
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["objects"] == [
        "foam-7.3g@115mm",
        "foam-14.5g@160mm",
        "tape-7.3g@115mm",
        "tape-14.5g@160mm",
    ]
    assert manifest["object_selection"] == []


def test_training_specs_are_every_object_but_the_unseen_test_ones(smoke_recipe) -> None:
    ids = [s.object_id for s in smoke_recipe.training_specs()]
    unseen = set(smoke_recipe.splits.unseen_test_objects)
    assert unseen and not unseen & set(ids)
    assert ids == [s.object_id for s in smoke_recipe.object_specs() if s.object_id not in unseen]


def test_an_unseen_test_object_named_twice_is_refused(home, tmp_path) -> None:
    """Named twice, the recipe would run with one test object fewer than it says."""
    text = (RECIPES / "smoke.toml").read_text()
    twice = tmp_path / "twice.toml"
    twice.write_text(
        text.replace(
            'unseen_test_objects = ["foam-14.5g@160mm"]',
            'unseen_test_objects = ["foam-14.5g@160mm", "foam-14.5g@160mm"]',
        )
    )
    assert twice.read_text() != text
    r = run_cli(["objects", twice], home, timeout=60)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "names 'foam-14.5g@160mm' twice" in lines[0] and lines[0].startswith("swingctl: error:")
