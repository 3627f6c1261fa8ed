"""Synthetic datasets for the learning tests: small, seeded, with a known signal.

The final angle is a sigmoid of the width whose midpoint moves with the object's mass; the
mass shows in the tilt fields (a gravity-torque pattern growing with the tilt angle), and the
friction class shows in the shake amplitude. A width-only model cannot know the midpoint.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from swingctl.data.dataset import SCHEMA_VERSION, SPECIMEN_COLUMNS, write_json, write_shard

FRICTIONS = ("foam", "tape", "plastic")
TINY_TRAIN = {
    "epochs": 40,
    "batch_size": 32,
    "patience": 40,
    "lr": 3e-3,
    "conv_channels": [4, 8, 8],
    "tilt_dim": 8,
    "frame_dim": 8,
    "fusion_dim": 8,
    "fusion_hidden": 16,
    "predictor_hidden": 32,
    "head_hidden": 16,
    "head_epochs": 100,
    "dropout": 0.0,
}


def object_specs(n_objects: int) -> list[dict[str, Any]]:
    specs = []
    for k in range(n_objects):
        mass = 0.02 + 0.02 * (k % 4)  # 4 masses, so the unseen split has masses seen in train
        com = 0.08 + 0.01 * (k % 3)
        specs.append(
            {
                "object_id": f"{FRICTIONS[k % 3]}-{1000 * mass:.1f}g@{1000 * com:.0f}mm",
                "friction": FRICTIONS[k % 3],
                "mu": 0.3 + 0.2 * (k % 3),
                "mass_kg": mass,
                "com_m": com,
                "moi_kgm2": mass * com**2,
            }
        )
    return specs


def make_dataset(
    root: Path,
    n_objects: int = 8,
    trials: int = 30,
    frames: int = 6,
    seed: int = 0,
    noise_deg: float = 2.0,
    train: dict[str, Any] | None = None,
    unseen: list[str] | None = None,
) -> Path:
    rng = np.random.default_rng(seed)
    specs = object_specs(n_objects)
    yy, xx = np.mgrid[0:12, 0:14]
    pattern = np.stack([(xx - 6.5) / 7, (yy - 5.5) / 6], axis=-1).astype(np.float32)
    rows = []
    tid = 0
    for spec in specs:
        for _ in range(trials):
            width = rng.uniform(10, 40)
            mid = 10 + 500 * spec["mass_kg"]  # 20..50 mm
            angle = 20 + 160 / (1 + np.exp(-(width - mid) / 3)) + rng.normal(0, noise_deg)
            tilt = rng.normal(0, 0.02, (3, 12, 14, 2)).astype(np.float32)
            for a, deg in enumerate((0, 20, 45)):
                tilt[a] += 10 * spec["mass_kg"] * np.sin(np.radians(deg)) * pattern
            amp = 0.1 + 0.2 * FRICTIONS.index(spec["friction"])
            t = np.arange(frames)[:, None, None, None]
            shake = amp * np.sin(t) * pattern[None] + rng.normal(0, 0.02, (frames, 12, 14, 2))
            rows.append(
                {
                    **spec,
                    "trial_id": tid,
                    "seed": int(rng.integers(1 << 30)),
                    "width_mm": width,
                    "final_angle_deg": float(angle),
                    "outcome": "ok",
                    "grasp_offset_mm": 0.0,
                    "contact_mu": spec["mu"],
                    "steps": 100,
                    # the specimen as built: its nominal description (NaN where it has none)
                    **{c: spec.get(a, float("nan")) for c, a in SPECIMEN_COLUMNS.items()},
                    "tilt": tilt,
                    "shake": shake.astype(np.float32),
                }
            )
            tid += 1
    # One dropped trial: must be ignored by training and evaluation.
    rows.append({**rows[0], "trial_id": tid, "outcome": "dropped", "final_angle_deg": 0.0})
    half = len(rows) // 2
    write_shard(root, 0, rows[:half], frames)
    write_shard(root, 1, rows[half:], frames)
    recipe = {
        "name": "synthetic",
        "seed": seed,
        "splits": {
            "seen_test_fraction": 0.1,
            "unseen_test_objects": unseen
            if unseen is not None
            else [specs[1]["object_id"], specs[6]["object_id"]],
        },
        "swing": {"width_range_mm": [10, 40]},
        "train": {**TINY_TRAIN, **(train or {})},
    }
    write_json(root / "manifest.json", {"schema_version": SCHEMA_VERSION, "recipe": recipe})
    return root


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("ds") / "data")
