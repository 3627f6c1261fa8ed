"""Shapes and gradients of every variant, and the tilt input layout."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.models import Dims, DisentangleHead, PropertyNet, build_model
from stages.train import shake_channels, tilt_channels
from stages.variants import ANGLE_VARIANTS, FRICTIONS, VARIANTS

DIMS = Dims(conv_channels=(4, 8, 8), tilt_dim=40, frame_dim=40, fusion_dim=16)


def batch(b: int = 5, t: int = 7) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {
        "tilt": torch.randn(b, 6, 12, 14, generator=g),
        "shake": torch.randn(b, t, 2, 12, 14, generator=g),
        "pp": torch.randn(b, 6, generator=g),
        "width": torch.randn(b, 1, generator=g),
    }


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_variant_has_output_shapes_and_gradients(variant: str) -> None:
    torch.manual_seed(0)
    model = build_model(variant, DIMS)
    b = batch()
    out = model(b)
    if isinstance(model, PropertyNet):
        props, logits = out
        assert props.shape == (5, 3) and logits.shape == (5, len(FRICTIONS))
        loss = props.square().sum() + logits.square().sum()
    else:
        assert out.shape == (5,)
        loss = out.square().sum()
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, f"{variant}: {name} gets no gradient"
        assert torch.isfinite(p.grad).all()
        assert p.grad.abs().sum() > 0, f"{variant}: {name} has an all-zero gradient"


def test_embedding_sizes_match_the_paper() -> None:
    model = build_model("combined", DIMS)
    b = batch()
    assert model.encoder.tilt(b["tilt"]).shape == (5, 40)
    assert model.encoder.shake(b["shake"]).shape == (5, 80)  # h and c of a 40-unit LSTM
    assert model.embed(b).shape == (5, DIMS.fusion_dim)
    assert build_model("none", DIMS).embed(b).shape == (5, 0)
    assert build_model("pp", DIMS).embed(b).shape == (5, 6)


def test_shake_encoder_takes_any_sequence_length() -> None:
    enc = build_model("shake", DIMS).encoder.shake
    assert enc(torch.randn(2, 3, 2, 12, 14)).shape == enc(torch.randn(2, 65, 2, 12, 14)).shape


def test_only_the_inputs_of_a_variant_matter() -> None:
    torch.manual_seed(0)
    for variant in ANGLE_VARIANTS:
        model = build_model(variant, DIMS).eval()
        b = batch()
        other = dict(b)
        if variant in ("none", "pp", "tilt"):
            other["shake"] = torch.randn_like(b["shake"])
        if variant in ("none", "pp", "shake"):
            other["tilt"] = torch.randn_like(b["tilt"])
        if variant != "pp":
            other["pp"] = torch.randn_like(b["pp"])
        assert torch.equal(model(b), model(other)), variant
        changed = {**b, "width": b["width"] + 1}
        assert not torch.equal(model(b), model(changed)), f"{variant} ignores the width"


def test_disentangle_head_splits_regression_and_classes() -> None:
    props, logits = DisentangleHead(16, 8)(torch.randn(4, 16))
    assert props.shape == (4, 3) and logits.shape == (4, 3)


def test_unknown_variant_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown variant"):
        build_model("lidar", DIMS)


def test_tilt_channels_are_the_three_angles_fields() -> None:
    tilt = np.zeros((1, 3, 12, 14, 2), np.float32)
    tilt[0, 0, ..., 0], tilt[0, 0, ..., 1] = 1.0, 2.0  # the upright field stays whole
    tilt[0, 1, ..., 0], tilt[0, 1, ..., 1] = 3.0, 4.0
    tilt[0, 2, 5, 7, 0], tilt[0, 2, ..., 1] = 5.0, 6.0
    ch = tilt_channels(tilt)
    assert ch.shape == (1, 6, 12, 14)
    assert [float(ch[0, c, 0, 0]) for c in range(6)] == [1.0, 2.0, 3.0, 4.0, 0.0, 6.0]
    assert ch[0, 4, 5, 7] == 5.0  # (angle, axis) channels, rows and columns in place
    shake = np.arange(2 * 3 * 12 * 14 * 2, dtype=np.float32).reshape(2, 3, 12, 14, 2)
    sc = shake_channels(shake)
    assert sc.shape == (2, 3, 2, 12, 14) and sc[1, 2, 1, 5, 7] == shake[1, 2, 5, 7, 1]
