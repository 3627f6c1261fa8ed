"""Run in the LeRobot environment (.venv-lerobot), not swingctl's: open an export with LeRobot's
own reader and check it against what tests/test_lerobot_export.py expects.

    .venv-lerobot/bin/python tests/lerobot_reader.py OUT EXPECTED.npz EPISODE

Prints one JSON object (what was checked); exits non-zero with the first mismatch. Imports
nothing of swingctl.
"""

from __future__ import annotations

import json
import sys
from importlib import metadata

import numpy as np
import torch
from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def main(root: str, expected_path: str, episode: int) -> dict:
    exp = np.load(expected_path, allow_pickle=False)
    ds = LeRobotDataset("swingbot/test", root=root)
    meta = ds.meta
    assert meta.info["codebase_version"] == "v3.0", meta.info["codebase_version"]
    assert ds.num_episodes == int(exp["episodes"]), (ds.num_episodes, exp["episodes"])
    assert ds.num_frames == int(exp["frames"]), (ds.num_frames, exp["frames"])
    shapes = {
        "observation.tactile": (torch.float32, (12, 14, 2)),
        "observation.tactile_valid": (torch.bool, ()),
        "observation.state": (torch.float32, (3,)),
        "observation.object_angle": (torch.float32, ()),
        "observation.state_valid": (torch.bool, ()),
        "action": (torch.float32, (4,)),
        "timestamp": (torch.float32, ()),
        "frame_index": (torch.int64, ()),
        "episode_index": (torch.int64, ()),
        "index": (torch.int64, ()),
        "task_index": (torch.int64, ()),
    }
    per_episode: dict[int, dict[str, list]] = {}
    for i in range(len(ds)):  # every frame, through __getitem__
        item = ds[i]
        for key, (dtype, shape) in shapes.items():
            v = item[key]
            assert v.dtype == dtype and tuple(v.shape) == shape, (i, key, v.dtype, v.shape)
        assert int(item["index"]) == i, (i, int(item["index"]))
        assert isinstance(item["stage"], str) and isinstance(item["task"], str)
        e = int(item["episode_index"])
        ep = per_episode.setdefault(e, {k: [] for k in (*shapes, "stage")})
        for k in ep:
            ep[k].append(item[k])
    assert sorted(per_episode) == list(range(ds.num_episodes))
    # one episode's values against the swingctl dataset's
    got = per_episode[episode]
    tactile = torch.stack(got["observation.tactile"]).numpy()
    assert np.array_equal(tactile, exp["tactile"]), "tactile differs"
    assert np.array_equal(torch.stack(got["action"]).numpy(), exp["action"]), "action differs"
    for key in ("tactile_valid", "state", "object_angle", "state_valid"):  # the swing's frames
        have = torch.stack(got[f"observation.{key}"]).numpy()
        assert np.array_equal(have, exp[key]), f"{key} differs"
    assert np.array_equal(torch.stack(got["timestamp"]).numpy(), exp["timestamp"]), "timestamps"
    assert got["stage"] == [str(s) for s in exp["stage"]], "stages differ"
    assert [int(f) for f in got["frame_index"]] == list(range(len(tactile))), "frame_index"
    row = meta.episodes[episode]
    for key in ("trial_id", "width_mm", "final_angle_deg", "mass_kg", "actual_mass_kg"):
        a, b = float(row[key]), float(exp[key])
        assert a == b or (np.isnan(a) and np.isnan(b)), (key, a, b)
    for key in ("object_id", "outcome"):
        assert row[key] == str(exp[key]), (key, row[key], str(exp[key]))
    # the stats, recomputed by LeRobot's own functions from the frames it read
    features = meta.features
    ep_stats = []
    for e in range(ds.num_episodes):
        buf = {k: np.stack([np.asarray(v) for v in per_episode[e][k]]) for k in shapes}
        ep_stats.append(compute_episode_stats(buf, features))
    want = aggregate_stats(ep_stats)
    checked = 0
    for key, st in want.items():
        for name, value in st.items():
            have = np.asarray(meta.stats[key][name])
            assert have.shape == np.asarray(value).shape, (key, name, have.shape, value.shape)
            assert np.allclose(have, value, rtol=1e-5, atol=1e-7), (key, name, have, value)
            checked += 1
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=16)))
    assert tuple(batch["observation.tactile"].shape) == (16, 12, 14, 2)
    return {
        "lerobot": metadata.version("lerobot"),
        "episodes": ds.num_episodes,
        "frames": ds.num_frames,
        "fps": ds.fps,
        "robot_type": meta.robot_type,
        "tasks": list(meta.tasks.index),
        "stats_checked": checked,
    }


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], sys.argv[2], int(sys.argv[3]))))
