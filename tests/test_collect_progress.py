"""collect tells of every trial as it finishes (not per chunk), with workers too: the progress
bar's rate and ETA are real from the first trial on."""

from __future__ import annotations

from swingctl.config.recipe import load
from swingctl.record.recording import Recorder
from swingctl.rig.collect import CollectRequest, collect


def test_progress_per_trial_with_workers(tiny_recipe_file, tmp_path) -> None:
    r = load(tiny_recipe_file)
    r = r.model_copy(update={"trials_per_object": 3})
    objects = ["foam-7.3g@115mm", "tape-7.3g@115mm"]
    req = CollectRequest(recipe=r, out=tmp_path / "d", workers=2, objects=objects)
    calls: list[int] = []
    summary = collect(req, Recorder("collect", path=None), on_trials=calls.append)
    assert summary.trials_run == 6
    assert calls == [1] * 6  # one call per trial; chunks are per object (3 trials each)
    # a resume of a complete dataset: all its trials at once, nothing run
    req.resume = True
    again: list[int] = []
    assert collect(req, Recorder("collect", path=None), on_trials=again.append).trials_run == 0
    assert again == [6]
