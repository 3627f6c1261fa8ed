"""The `[sweep]` table of a recipe: what an Optuna sweep may change (read without Optuna).

Every searchable setting is one of
- a distribution: `{low = .., high = .., log = true}` (a range) or `{choices = [...]}`;
- a plain value: fixed at that value (it is written into every trial and into best.toml);
so a recipe can narrow, widen or switch off any part of the space. Whether a range is
suggested as an int or a float follows the type of the setting it fills (epochs: int).

    [sweep.model]      lr, tilt_dim, frame_dim, fusion_dim, fusion_hidden, predictor_hidden,
                       dropout, batch_size, epochs              -> the recipe's [train]
    [sweep.sampling]   candidates, sampling, strategy, risk, width_trim_low/high
                                                                -> the recipe's [deploy]

`width_trim_low/high` cut a fraction of the swing's width range from either end: the deploy
candidates then cover [lo + trim_low * span, hi - trim_high * span]. The Optuna
distributions these become are built in swingctl.sweep.space, where optuna is imported.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from stages.settings import Settings

Scalar = float | int | str | bool
SPACES = ("model", "sampling", "both")


class Dist(Settings):
    """A range (`low`, `high`, optional `log`, `step`) or a list of `choices`."""

    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = Field(None, gt=0)
    choices: list[Scalar] | None = None

    @model_validator(mode="after")
    def _shape(self) -> Dist:
        if self.choices is not None:
            if self.low is not None or self.high is not None:
                raise ValueError("give either choices or low/high, not both")
            if not self.choices:
                raise ValueError("choices must not be empty")
            return self
        if self.low is None or self.high is None:
            raise ValueError("a range needs low and high (or give choices)")
        if not self.low < self.high:
            raise ValueError(f"low must be below high, got {self.low} and {self.high}")
        if self.log and self.low <= 0:
            raise ValueError("a log range needs low > 0")
        return self


Param = Dist | int | float | str


def _r(low: float, high: float, log: bool = False) -> Dist:
    return Dist(low=low, high=high, log=log)


def _c(*choices: Scalar) -> Dist:
    return Dist(choices=list(choices))


class ModelSpace(Settings):
    """Ranges of the model's [train] settings (defaults: around the paper-scale defaults)."""

    lr: Param = _r(3e-4, 1e-2, log=True)
    tilt_dim: Param = _c(16, 24, 40, 64)
    frame_dim: Param = _c(16, 24, 40, 64)
    fusion_dim: Param = _c(8, 16, 32, 64)
    fusion_hidden: Param = _c(32, 64, 128)
    predictor_hidden: Param = _c(32, 64, 128)
    dropout: Param = _r(0.0, 0.4)
    batch_size: Param = _c(32, 64, 128)
    epochs: Param = _r(10, 40)


class SamplingSpace(Settings):
    """Ranges of the width sampling ([deploy]): how many candidates, where, which rule."""

    candidates: Param = _r(10, 2000, log=True)
    sampling: Param = _c("uniform", "random")
    strategy: Param = _c("closest", "confident")
    risk: Param = _r(0.0, 2.0)
    width_trim_low: Param = _r(0.0, 0.3)
    width_trim_high: Param = _r(0.0, 0.3)


class SweepSettings(Settings):
    """The `[sweep]` table: the search space and how trials are scored (swingctl.sweep.study)."""

    variant: Literal["none", "tilt", "shake", "combined"] = "combined"
    folds: int = Field(3, ge=2, le=20, description="object-level cross-validation folds")
    targets_deg: list[float] = Field(
        default_factory=lambda: [45.0, 90.0, 135.0, 180.0], min_length=1
    )
    ensemble: int | None = Field(
        None, ge=2, le=32, description="seeds behind the confident spread (default: deploy's)"
    )
    pruner_startup_trials: int = Field(3, ge=0)
    pruner_warmup_steps: int = Field(3, ge=0, description="epochs before a trial may be pruned")
    seed: int | None = Field(None, description="sampler seed: leave unset with several workers")
    model: ModelSpace = Field(default_factory=ModelSpace)
    sampling: SamplingSpace = Field(default_factory=SamplingSpace)
