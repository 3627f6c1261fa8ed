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
        "frame (`tilt`, `shake`), bit for bit; zeros on swing frames |",
        "| `observation.tactile_valid` bool | frame | true on tilt and shake frames |",
        "| `observation.state` float32 (3,) | frame | swing frames: `swing_measured`, wrist z "
        "(m), wrist angle (rad), gripper width (m); zeros elsewhere |",
        "| `observation.object_angle` float32 | frame | swing frames: `swing_angle_deg`, the "
        "in-hand angle (deg); zeros elsewhere |",
        "| `observation.state_valid` bool | frame | true on swing frames |",
        "| `action` float32 (4,) | frame | tilt, shake: the recipe's command at the frame; "
        "swing: `swing_command` and the grasp's force: wrist z (m), wrist angle (rad), gripper "
        "width (m), gripper force (N) |",
        "| `stage` string | frame | `tilt`, `shake` or `swing` |",
        "| `timestamp` float32 | frame | the frame's time (s) from the start of the tilt; the "
        "swing's from the end of the shake's trajectory |",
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
    hz = info["swingctl"].get("swing_rate_hz")
    swing_rate = f"{hz:g} Hz" if hz else "its stored times"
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
rate; the trajectories ran at {info["swingctl"]["control_rate_hz"]:g} Hz); then, where the
dataset stores it (schema 5; {info["swingctl"]["episodes_with_swing"]} episodes), one frame per
control sample of the swing at the swing's own rate ({swing_rate}), which `fps` does not
describe: use `timestamp`. Swing frames carry the measured `observation.state` and
`observation.object_angle` and no tactile field (zeros, `observation.tactile_valid` false);
exploration frames no state (zeros, `observation.state_valid` false). `action` is the
commanded trajectory: recomputed from the recipe for the exploration, as stored for the
swing. A swingctl dataset keeps no camera frames: there is no `videos/`.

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
