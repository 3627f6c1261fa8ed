"""The exported dataset's card (README.md): LeRobot's YAML header (the `LeRobot` tag, the
`robotics` task, the `data/*/*.parquet` config the Hub's viewer reads), the mapping from the
swingctl dataset, `meta/info.json`, then the source dataset's own card, carried over."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from swingctl.data import card as source_card

MAPPING = "\n".join(
    [
        "| LeRobot | per | from the swingctl dataset |",
        "|---|---|---|",
        "| `observation.tactile` float32 (12, 14, 2) | frame | a tilt field, then each shake "
        "frame (`tilt`, `shake`), bit for bit |",
        "| `action` float32 (4,) | frame | the recipe's command at the frame: wrist z (m), "
        "wrist angle (rad), gripper width (m), gripper force (N) |",
        "| `stage` string | frame | `tilt` or `shake` |",
        "| `timestamp` float32 | frame | the read's time (s) from the start of the tilt |",
        "| `frame_index`, `index`, `episode_index`, `task_index` int64 | frame | LeRobot's "
        "indices; episodes are the explored trials in `trial_id` order |",
        "| `tasks` | episode | the trial's stage sequence (`meta/tasks.parquet`) |",
        "| `trial_id` ... `actual_handle_thickness_m` | episode | every scalar column of the "
        "trial: the object, nominal and actual, the grasp, `width_mm`, `final_angle_deg`, "
        "`outcome` |",
    ]
)


def render(source: Path, manifest: dict[str, Any], info: dict[str, Any]) -> str:
    name = manifest.get("recipe_name") or source.name
    tags = ["LeRobot", "tactile", "gelsight", "swing-up", "swingbot", "swingctl"]
    head = [
        "---",
        "license: other",
        "task_categories:",
        "- robotics",
        "tags:",
        *(f"- {json.dumps(t)}" for t in tags),
        "configs:",
        "- config_name: default",
        "  data_files: data/*/*.parquet",
        "---",
    ]
    skipped = info["swingctl"]["skipped_trials"]
    left_out = (
        ", ".join(f"{n} {k} trial(s)" for k, n in skipped.items()) + " left out (no frame read)"
        if skipped
        else "every trial exported"
    )
    body = f"""
# SwingBot tactile swing-up trials: `{name}` (LeRobotDataset v3.0)

Exported from a swingctl dataset with `swingctl dataset export DIR --format lerobot --out OUT`.
One episode per explored trial ({info["total_episodes"]} episodes, {left_out}), its frames the
tactile marker fields the exploration read: the tilt fields (one per tilt angle, each the mean
over the end of its hold), then every shake frame, at {info["fps"]} fps (the shake's frame
rate; the trajectories ran at {info["swingctl"]["control_rate_hz"]:g} Hz). A swingctl dataset
keeps no measured joint series and no camera frames: there is no `observation.state` and no
`videos/`; `action` is the commanded trajectory, recomputed from the dataset's recipe.

```python
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("swingbot/{name}", root="OUT")
ds[0]["observation.tactile"].shape  # torch.Size([12, 14, 2])
ds.meta.episodes["final_angle_deg"][:5]
```

## Mapping

{MAPPING}
## meta/info.json

```json
{json.dumps(info, indent=2)}
```

## The source dataset's card

"""
    return "\n".join(head) + "\n" + body + _source_body(source, manifest)


def _source_body(source: Path, manifest: dict[str, Any]) -> str:
    """The swingctl card without its YAML header (its files are the source's shards)."""
    path = source / source_card.CARD
    text = path.read_text() if path.is_file() else source_card.render(source, manifest)
    if text.startswith("---"):
        end = text.find("\n---", 3)
        if end != -1:
            text = text[end + 4 :].lstrip("\n")
    return re.sub(r"^(#+) ", r"##\1 ", text, flags=re.MULTILINE)  # its headings under ours
