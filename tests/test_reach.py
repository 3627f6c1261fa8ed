"""`swing` says why a target is unreachable: beyond the model's predictions, or beyond what the
object (an unseen one: its material's training objects) reached in the training data."""

from __future__ import annotations

import numpy as np

from backends.objects import make_object
from stages.deploy import Decision, SwingUp
from swingctl.deploy import swing_up as deploy
from swingctl.deploy.swing_up import BEYOND_DATA, BEYOND_MODEL, reach, unreachable_message


class FakePredictor:
    def __init__(self, root: str) -> None:
        self.config = {"dataset": {"root": root}, "split": "unseen"}


def _up(target: float, predictions: np.ndarray, reachable: bool) -> SwingUp:
    d = Decision(7.0, float(predictions.max()), 0.0, 0, reachable)
    z = np.zeros(1)
    return SwingUp(target, np.linspace(5, 9.7, 5), predictions, None, d, 0.0, "ok", z, z, {})


def test_beyond_the_data_or_beyond_the_model(monkeypatch) -> None:
    ranges = {"foam": (40.0, 150.0), "foam-3.7g@70mm": (40.0, 120.0)}
    monkeypatch.setattr(deploy, "_training_ranges", lambda root, unseen: ranges)
    foam = make_object("foam", 7.3, 115)  # unseen: judged by the foam training objects
    pred = np.array([50.0, 70.0, 90.0, 110.0, 120.0])
    why = reach(_up(180, pred, False), foam, FakePredictor("/nowhere"))
    assert why["unreachable_because"] == BEYOND_DATA
    assert why["training_range_deg"] == [40.0, 150.0] and why["predicted_range_deg"] == [50, 120]
    assert "beyond what the training data reached for the foam training objects (40-150" in (
        unreachable_message(180, foam, why)
    )
    why = reach(_up(140, pred, False), foam, FakePredictor("/nowhere"))
    assert why["unreachable_because"] == BEYOND_MODEL  # foam reached 150 in training
    assert "though the foam training objects reached 40-150 deg" in unreachable_message(
        140, foam, why
    )
    assert reach(_up(90, pred, True), foam, FakePredictor("/x"))["unreachable_because"] is None
    seen = make_object("foam", 3.7, 70)  # an object of the training data: its own range
    why = reach(_up(140, pred, False), seen, FakePredictor("/nowhere"))
    assert why["training_range_of"] == "this object" and why["unreachable_because"] == BEYOND_DATA


def test_training_ranges_leave_the_unseen_objects_out(tiny_dataset) -> None:
    ranges = deploy._training_ranges(str(tiny_dataset[0]), ("foam-14.5g@160mm",))
    assert set(ranges) == {"foam", "tape", "foam-7.3g@115mm", "tape-7.3g@115mm", "tape-14.5g@160mm"}
    lo, hi = ranges["foam"]
    assert (lo, hi) == ranges["foam-7.3g@115mm"] and 0 <= lo < hi <= 200
