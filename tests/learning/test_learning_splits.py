"""The seen and unseen splits and their validation carve."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swingctl.common.errors import UserError
from swingctl.data.splits import make_split
from swingctl.learn.train import load_dataset
from tests.learning.conftest import make_dataset


def test_seen_split_takes_ten_percent_of_every_object(small_dataset: Path) -> None:
    data = load_dataset(small_dataset)
    s = make_split(data, "seen", 0.1)
    assert len(np.intersect1d(s.test, np.union1d(s.train, s.val))) == 0
    assert len(np.intersect1d(s.train, s.val)) == 0
    assert len(s.train) + len(s.val) + len(s.test) == len(data)
    objects = data["object_id"]
    for obj in set(objects.tolist()):
        assert (objects[s.test] == obj).sum() == 3  # 10% of 30 trials
        assert (objects[s.val] == obj).sum() == 3  # 10% of the 27 training trials


def test_splits_are_deterministic(small_dataset: Path) -> None:
    a = make_split(load_dataset(small_dataset), "seen", 0.1)
    b = make_split(load_dataset(small_dataset), "seen", 0.1)
    for part in ("train", "val", "test"):
        assert np.array_equal(getattr(a, part), getattr(b, part))


def test_a_different_recipe_seed_gives_a_different_split(tmp_path: Path) -> None:
    a = make_split(load_dataset(make_dataset(tmp_path / "a", seed=1)), "seen", 0.1)
    b = make_split(load_dataset(make_dataset(tmp_path / "b", seed=2)), "seen", 0.1)
    assert not np.array_equal(a.test, b.test)


def test_unseen_split_holds_out_whole_objects(small_dataset: Path) -> None:
    data = load_dataset(small_dataset)
    held = data.manifest["recipe"]["splits"]["unseen_test_objects"]
    s = make_split(data, "unseen", 0.1)
    objects = data["object_id"]
    assert set(objects[s.test].tolist()) == set(held)
    assert not set(objects[np.union1d(s.train, s.val)].tolist()) & set(held)
    # validation is whole training objects: none of them is also in training
    assert not set(objects[s.val].tolist()) & set(objects[s.train].tolist())
    assert len(s.val) > 0


def test_unseen_split_naming_missing_objects_is_a_user_error(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "d", unseen=["foam-99.0g@999mm"])
    with pytest.raises(UserError, match="foam-99.0g@999mm"):
        make_split(load_dataset(root), "unseen", 0.1)


def test_unknown_split_is_a_user_error(small_dataset: Path) -> None:
    with pytest.raises(UserError, match="unknown split"):
        make_split(load_dataset(small_dataset), "half", 0.1)
