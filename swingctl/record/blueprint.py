"""The default Rerun layout sent with every recording (README, "Recordings").

Trial recordings (collect, stage, swing, eval-swing) put the tactile field beside the tactile
frame and the 3D rig on top, the wrist, gripper and object-angle series below, and a per-trial
summary at the bottom. A run has hundreds of trials on one time axis (trial k starts at
k x TRIAL_SLOT_S), so the series views show only a window of +-one slot around the time cursor,
and the summary views (one point per trial) plus the trial log are the trial selector: click a
point or a log line and every other view jumps to that trial. Training recordings show the loss
curves on `epoch` and, where eval logged them, the embeddings and the Fig. 6 PCA points.
"""

from __future__ import annotations

import rerun.blueprint as rrb

TRIAL_COMMANDS_WITH_DEPLOY = ("swing", "eval-swing")


def _window(time_name: str, slot_s: float) -> rrb.VisibleTimeRange:
    """+-one trial slot around the cursor: one trial in view, whichever is selected."""
    return rrb.VisibleTimeRange(
        time_name,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-slot_s),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=slot_s),
    )


def trial_blueprint(
    level: str, time_name: str, slot_s: float, *, deploy: bool = False
) -> rrb.Blueprint:
    window = _window(time_name, slot_s)
    tactile = rrb.Tabs(
        rrb.Spatial2DView(origin="tactile/markers", name="Marker field (arrows x8)"),
        rrb.TensorView(origin="tactile/field", name="Field tensor"),
        name="Tactile field",
    )
    top: list = [tactile]
    if level == "full":
        top.append(rrb.Spatial2DView(origin="tactile/frame", name="Tactile frame + markers"))
        top.append(
            rrb.Spatial3DView(
                origin="scene",
                name="Rig (3D)",
                # face-on to the swing plane (x-z), from the GelSight pad's side
                eye_controls=rrb.EyeControls3D(
                    position=[0.12, -0.55, 0.38], look_target=[0.0, 0.0, 0.27], eye_up=[0, 0, 1]
                ),
            )
        )
    if deploy:
        top.append(rrb.Spatial2DView(origin="deploy/plot", name="Predicted angle over width"))
    rows: list = [rrb.Horizontal(*top)]
    if level != "summary":
        rows.append(
            rrb.Horizontal(
                rrb.TimeSeriesView(
                    origin="robot/wrist", name="Wrist (z mm, angle deg)", time_ranges=window
                ),
                rrb.TimeSeriesView(
                    origin="robot/gripper", name="Gripper width (mm)", time_ranges=window
                ),
                rrb.TimeSeriesView(origin="object", name="Object angle (deg)", time_ranges=window),
            )
        )
    summary: list = [
        rrb.TimeSeriesView(
            origin="trial", contents="trial/final_angle", name="Per trial: final angle (deg)"
        ),
        rrb.TimeSeriesView(origin="trial", contents="trial/width", name="Per trial: width (mm)"),
    ]
    if deploy:
        summary.append(
            rrb.TimeSeriesView(
                origin="deploy",
                contents=["deploy/predicted_angle", "deploy/achieved_angle", "deploy/error"],
                name="Deploy: predicted / achieved / error (deg)",
            )
        )
    summary.append(
        rrb.Tabs(
            rrb.TextLogView(
                origin="trial", contents="trial/outcome", name="Trials (click one to select it)"
            ),
            rrb.TextLogView(origin="trial", contents="trial/stage", name="Stages"),
            rrb.TextDocumentView(origin="recipe", name="Recipe"),
        )
    )
    rows.append(rrb.Horizontal(*summary))
    shares = [3, 2, 2] if len(rows) == 3 else [3, 2]
    return rrb.Blueprint(
        rrb.Vertical(*rows, row_shares=shares),
        rrb.TimePanel(timeline=time_name),
        collapse_panels=False,
    )


def learning_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.TimeSeriesView(
                origin="/", contents=["train/loss", "val/loss"], name="Loss (per epoch)"
            ),
            rrb.Horizontal(
                rrb.Spatial2DView(origin="train/pca", name="Fig. 6: PCA of the embedding"),
                rrb.TensorView(origin="train/embedding", name="Embedding per trial"),
                rrb.TextDocumentView(origin="recipe", name="Recipe"),
            ),
            row_shares=[1, 1],
        ),
        rrb.TimePanel(timeline="epoch"),
    )


def blueprint_for(command: str, level: str, time_name: str, slot_s: float) -> rrb.Blueprint:
    if command.startswith(("train", "eval")) and command != "eval-swing":
        return learning_blueprint()
    return trial_blueprint(level, time_name, slot_s, deploy=command in TRIAL_COMMANDS_WITH_DEPLOY)
