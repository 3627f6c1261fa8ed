"""The `[train]` settings of a recipe: plain pydantic, so that reading a recipe needs no torch
(a collect worker never trains)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field

if TYPE_CHECKING:
    from stages.models import Dims


class TrainSettings(BaseModel):
    """The `[train]` table of a recipe. Defaults fit a paper-scale run in ~3 min on 2 cores."""

    model_config = ConfigDict(extra="forbid")

    seed: int = 0
    lr: float = Field(1e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    # The unseen split validates on a few whole objects, so its loss is noisy: in the paper
    # reproduce with 40 epochs and patience 8, `combined` was still improving at epoch 40 and
    # `shake` stopped at 11 on a dip at epoch 3 (validation curves only, no test numbers).
    epochs: int = Field(60, ge=1)
    batch_size: int = Field(64, ge=1)
    patience: int = Field(15, ge=1, description="epochs without a better val loss before stopping")
    lr_patience: int = Field(3, ge=1, description="epochs on a plateau before halving the lr")
    val_fraction: float = Field(0.1, gt=0, lt=1, description="seen: of every object's trials")
    # The unseen split validates on whole training objects, and a few of them make a poor
    # judge: on six training objects held out as the unseen split holds out its test objects
    # (benchmarks/dev_split.py, no test trial used), with 10 % (2 validation objects) every
    # `combined` seed stopped at epochs 2-6 and erred 24-31° on the held-out objects; with 25 %
    # two of three seeds trained to epochs 54-59 and erred 12.1-12.5° (pp: 10.0-11.4°).
    val_objects_fraction: float = Field(
        0.25, gt=0, lt=1, description="unseen (and sweep folds): of the training objects"
    )
    loss: Literal["huber", "mse", "l1"] = "huber"
    huber_beta: float = Field(0.1, gt=0, description="on the standardised angle")
    conv_channels: tuple[int, int, int] = (8, 16, 32)
    tilt_dim: int = Field(40, ge=1)
    frame_dim: int = Field(40, ge=1, description="per shake frame; the LSTM's (h, c) is twice it")
    fusion_dim: int = Field(32, ge=1, description="size of the physical embedding")
    fusion_hidden: int = Field(64, ge=1)
    predictor_hidden: int = Field(64, ge=1)
    head_hidden: int = Field(64, ge=1, description="disentangle MLP (Table II)")
    head_epochs: int = Field(300, ge=1)
    head_lr: float = Field(3e-3, gt=0)
    dropout: float = Field(0.1, ge=0, lt=1)

    def val_fraction_for(self, split: str) -> float:
        """The validation share of `split`: trials per object (seen) or whole objects."""
        return self.val_fraction if split == "seen" else self.val_objects_fraction

    def dims(self) -> Dims:
        from stages.models import Dims  # torch: only once a model is built

        c1, c2, c3 = self.conv_channels
        return Dims(
            conv_channels=(c1, c2, c3),
            tilt_dim=self.tilt_dim,
            frame_dim=self.frame_dim,
            fusion_dim=self.fusion_dim,
            fusion_hidden=self.fusion_hidden,
            predictor_hidden=self.predictor_hidden,
            head_hidden=self.head_hidden,
            dropout=self.dropout,
        )
