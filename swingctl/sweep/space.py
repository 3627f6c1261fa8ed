"""The `[sweep]` table as Optuna's search space, and the tuned recipe written back as TOML.

What the table may hold (distributions, plain values, the width trims) is described once, in
swingctl.config.sweep_table, which reads it without Optuna.
"""

from __future__ import annotations

import json
import math
from typing import Any

import optuna
from optuna.distributions import (
    BaseDistribution,
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)

from stages.deploy import DeploySettings
from stages.settings import Settings
from stages.train_settings import TrainSettings
from swingctl.common.errors import UserError
from swingctl.config.sweep_table import SPACES, Dist, SweepSettings

# --- the Optuna space -------------------------------------------------------------------------

_TRAIN_FIELDS = TrainSettings.model_fields
_DEPLOY_INT = {"candidates"}
_TRIMS = ("width_trim_low", "width_trim_high")


def _is_int(group: str, name: str) -> bool:
    if group == "sampling":
        return name in _DEPLOY_INT
    return _TRAIN_FIELDS[name].annotation in (int, "int")


def _distribution(group: str, name: str, d: Dist) -> BaseDistribution:
    if d.choices is not None:
        return CategoricalDistribution(d.choices)
    assert d.low is not None and d.high is not None
    if _is_int(group, name):
        if d.low != int(d.low) or d.high != int(d.high):
            raise UserError(f"sweep.{group}.{name}: an integer setting needs integer low/high")
        step = 1 if d.log else int(d.step or 1)
        return IntDistribution(int(d.low), int(d.high), log=d.log, step=step)
    return FloatDistribution(d.low, d.high, log=d.log, step=None if d.log else d.step)


def groups_of(space: str) -> tuple[str, ...]:
    if space not in SPACES:
        raise UserError(f"unknown --space {space!r}; choose one of: {', '.join(SPACES)}")
    return ("model", "sampling") if space == "both" else (space,)


def search_space(settings: SweepSettings, space: str) -> dict[str, BaseDistribution]:
    """The Optuna distributions of `space`, keyed `model.lr`, `sampling.strategy`, ...

    Raises UserError when nothing is left to search (every setting fixed)."""
    out: dict[str, BaseDistribution] = {}
    for group in groups_of(space):
        block: Settings = getattr(settings, group)
        for name in type(block).model_fields:
            value = getattr(block, name)
            if isinstance(value, Dist):
                out[f"{group}.{name}"] = _distribution(group, name, value)
    if not out:
        raise UserError(
            f"the {space!r} search space is empty: every setting of [sweep] for it is fixed"
        )
    return out


def space_signature(dists: dict[str, BaseDistribution], **extra: Any) -> str:
    """A canonical JSON text of the space (stored on the study, compared when joining it)."""
    body = {k: optuna.distributions.distribution_to_json(v) for k, v in sorted(dists.items())}
    return json.dumps({"distributions": body, **extra}, sort_keys=True)


def fixed_values(settings: SweepSettings, space: str) -> dict[str, Any]:
    """The plain (fixed) values of the groups in `space`, keyed like `search_space`."""
    out: dict[str, Any] = {}
    for group in groups_of(space):
        block = getattr(settings, group)
        for name in type(block).model_fields:
            value = getattr(block, name)
            if not isinstance(value, Dist):
                out[f"{group}.{name}"] = value
    return out


def baseline(
    dists: dict[str, BaseDistribution], train: TrainSettings, deploy: DeploySettings
) -> dict[str, Any]:
    """The recipe's own values of the searched parameters, where they lie in the space: the
    first trial of a new study, so that a sweep never reports worse than where it started."""
    current = {f"model.{k}": v for k, v in train.model_dump().items()}
    current |= {f"sampling.{k}": v for k, v in deploy.model_dump().items()}
    current |= {f"sampling.{name}": 0.0 for name in _TRIMS}  # untrimmed: the full range
    out: dict[str, Any] = {}
    for key, dist in dists.items():
        value = current.get(key)
        if value is None:
            continue
        if isinstance(dist, CategoricalDistribution):
            if value in dist.choices:
                out[key] = value
        elif isinstance(dist, (FloatDistribution, IntDistribution)) and (
            dist.low <= value <= dist.high
        ):
            out[key] = value
    return out


def suggest(trial: optuna.Trial, dists: dict[str, BaseDistribution]) -> dict[str, Any]:
    """Ask the trial for every parameter; `risk` only matters (and is asked) when confident."""
    params: dict[str, Any] = {}
    for key, dist in dists.items():
        if key == "sampling.risk" and params.get("sampling.strategy", "confident") != "confident":
            continue
        params[key] = _ask(trial, key, dist)
    return params


def _ask(trial: optuna.Trial, key: str, dist: BaseDistribution) -> Any:
    if isinstance(dist, CategoricalDistribution):
        return trial.suggest_categorical(key, dist.choices)
    if isinstance(dist, IntDistribution):
        return trial.suggest_int(key, dist.low, dist.high, step=dist.step, log=dist.log)
    assert isinstance(dist, FloatDistribution)
    return trial.suggest_float(key, dist.low, dist.high, step=dist.step, log=dist.log)


def apply(
    train: TrainSettings,
    deploy: DeploySettings,
    swing_range_mm: tuple[float, float],
    values: dict[str, Any],
) -> tuple[TrainSettings, DeploySettings]:
    """The [train] and [deploy] settings with `values` (search + fixed) written in."""
    t = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("model.")}
    d = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("sampling.")}
    lo, hi = swing_range_mm
    if any(name in d for name in _TRIMS):
        span = hi - lo
        low = lo + float(d.pop("width_trim_low", 0.0)) * span
        high = hi - float(d.pop("width_trim_high", 0.0)) * span
        if not 0 < low < high:
            raise UserError(f"width trims leave no width range ({low:.3g}-{high:.3g} mm)")
        d["width_range_mm"] = (round(low, 4), round(high, 4))
    try:
        train = TrainSettings.model_validate({**train.model_dump(), **t})
        deploy = DeploySettings.model_validate({**deploy.model_dump(), **d})
    except ValueError as exc:
        raise UserError(f"sweep parameters do not make valid settings: {exc}") from None
    return train, deploy


# --- writing a recipe back as TOML ------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        inner = ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items() if x is not None)
        return "{" + inner + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _is_table(v: Any) -> bool:
    # A distribution reads best inline: `lr = {low = 0.0003, high = 0.01, log = true}`.
    return isinstance(v, dict) and not set(v) <= set(Dist.model_fields)


def _inline(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: x for k, x in v.items() if x is not None and not (k == "log" and x is False)}
    return v


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def to_toml(data: dict[str, Any], header: str = "") -> str:
    """TOML text of a recipe's JSON dump: scalars and arrays first, then one table per dict.

    None has no TOML form: such keys are left out, which holds because every optional recipe
    setting defaults to None. Dicts inside arrays are written inline."""
    lines = [f"# {h}" for h in header.splitlines()]

    def table(path: list[str], d: dict[str, Any]) -> None:
        plain = {k: _inline(v) for k, v in d.items() if v is not None and not _is_table(v)}
        subs = {k: v for k, v in d.items() if _is_table(v)}
        if path and (plain or not subs):
            lines.append("")
            lines.append("[" + ".".join(_key(p) for p in path) + "]")
        lines.extend(f"{_key(k)} = {_toml_value(v)}" for k, v in plain.items())
        for k, v in subs.items():
            table([*path, k], v)

    table([], data)
    return "\n".join(lines).lstrip("\n") + "\n"
