"""The networks of the paper's Section III-C, and the variants of its Tables I and II.

Inputs arrive already normalised and laid out channels-first (see `stages.train.Stats`):
  tilt   (B, 6, 12, 14)     the 0, 20 and 45 degree fields, (dx, dy) each
  shake  (B, T, 2, 12, 14)  every shaking frame
  pp     (B, 6)             friction one-hot (3) and mass, com, moi standardised (PP variant only)
  width  (B, 1)             the gripper width at the impulse, standardised
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from backends.base import FIELD_COLS, FIELD_ROWS
from stages.numerics import active as numerics_pinned
from stages.numerics import native_lstm
from stages.variants import (
    ANGLE_VARIANTS,
    FRICTIONS,
    PROPERTIES,
    PROPERTY_VARIANTS,
    VARIANTS,
)


@dataclass(frozen=True)
class Dims:
    """Layer sizes; `stages.train_settings.TrainSettings` holds the user-facing copy of these."""

    conv_channels: tuple[int, int, int] = (8, 16, 32)
    tilt_dim: int = 40
    frame_dim: int = 40  # per shaking frame; the LSTM state (h, c) doubles it
    fusion_dim: int = 32
    fusion_hidden: int = 64
    predictor_hidden: int = 64
    head_hidden: int = 64
    dropout: float = 0.1


class Dropout(nn.Module):
    """nn.Dropout whose mask is drawn with torch.rand, under the numerics policy: torch's own
    dropout draws it with `bernoulli_`, which PyTorch builds with MKL have taken from MKL's
    random stream on Intel CPUs and from torch's generator elsewhere (a vendor test in
    ATen's bernoulli kernel), so the same seed dropped other units on Intel and AMD. `rand`
    reads torch's generator on every CPU. Under SWINGCTL_NUMERICS=native: F.dropout."""

    def __init__(self, p: float) -> None:
        super().__init__()
        self.p = float(p)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        if not numerics_pinned():
            return nn.functional.dropout(x, self.p, True)
        keep = torch.rand(x.shape, dtype=x.dtype, device=x.device) >= self.p
        return x * (keep.to(x.dtype) * (1.0 / (1.0 - self.p)))

    def extra_repr(self) -> str:
        return f"p={self.p}"


def uses_tilt(variant: str) -> bool:
    return variant in ("tilt", "combined", "end-to-end")


def uses_shake(variant: str) -> bool:
    return variant in ("shake", "combined", "end-to-end")


class FieldCNN(nn.Module):
    """Kernels 5x5, 3x3, 2x2 (no padding: 12x14 -> 8x10 -> 6x8 -> 5x7), then FC."""

    def __init__(self, in_channels: int, channels: tuple[int, int, int], out_dim: int) -> None:
        super().__init__()
        c1, c2, c3 = channels
        h, w = FIELD_ROWS - 4 - 2 - 1, FIELD_COLS - 4 - 2 - 1
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, c1, 5),
            nn.ReLU(),
            nn.Conv2d(c1, c2, 3),
            nn.ReLU(),
            nn.Conv2d(c2, c3, 2),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(c3 * h * w, out_dim),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class TiltEncoder(nn.Module):
    """The three angles' fields (0, 20, 45 degrees): 6 channels -> 40."""

    def __init__(self, dims: Dims) -> None:
        super().__init__()
        self.cnn = FieldCNN(6, dims.conv_channels, dims.tilt_dim)
        self.out_dim = dims.tilt_dim

    def forward(self, tilt: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.cnn(tilt))


class ShakeEncoder(nn.Module):
    """The same CNN on every frame, an LSTM from zero state; the last (h, c) -> 80."""

    def __init__(self, dims: Dims) -> None:
        super().__init__()
        self.cnn = FieldCNN(2, dims.conv_channels, dims.frame_dim)
        self.lstm = nn.LSTM(dims.frame_dim, dims.frame_dim, batch_first=True)
        self.out_dim = 2 * dims.frame_dim

    def forward(self, shake: torch.Tensor) -> torch.Tensor:
        b, t = shake.shape[:2]
        # All frames of the batch through the CNN at once: one big conv beats T small ones.
        frames = torch.relu(self.cnn(shake.reshape(b * t, *shake.shape[2:]))).reshape(b, t, -1)
        with native_lstm():  # not oneDNN's RNN: its sums follow the CPU's cache (numerics.py)
            _, (h, c) = self.lstm(frames)  # zero initial state is nn.LSTM's default
        return torch.cat([h[-1], c[-1]], dim=1)


class PhysicalEncoder(nn.Module):
    """Tilt and/or shake encoders, concatenated, fused by an MLP into the physical embedding.

    Single-action variants go through the same fusion MLP, so that every variant hands the
    predictor an embedding of the same size and only the exploration inputs differ.
    """

    def __init__(self, dims: Dims, tilt: bool, shake: bool) -> None:
        super().__init__()
        if not (tilt or shake):
            raise ValueError("a physical encoder needs tilt, shake or both")
        self.tilt = TiltEncoder(dims) if tilt else None
        self.shake = ShakeEncoder(dims) if shake else None
        width = (self.tilt.out_dim if self.tilt else 0) + (self.shake.out_dim if self.shake else 0)
        self.fusion = nn.Sequential(
            nn.Linear(width, dims.fusion_hidden),
            nn.ReLU(),
            Dropout(dims.dropout),
            nn.Linear(dims.fusion_hidden, dims.fusion_dim),
        )
        self.out_dim = dims.fusion_dim

    def forward(self, tilt: torch.Tensor | None, shake: torch.Tensor | None) -> torch.Tensor:
        parts = []
        if self.tilt is not None:
            parts.append(self.tilt(tilt))
        if self.shake is not None:
            parts.append(self.shake(shake))
        return self.fusion(torch.cat(parts, dim=1))


def mlp(in_dim: int, hidden: int, out_dim: int, dropout: float) -> nn.Sequential:
    """Three linear layers, as the paper's disentangle network; also the angle predictor."""
    return nn.Sequential(
        nn.Linear(in_dim, hidden),
        nn.ReLU(),
        Dropout(dropout),
        nn.Linear(hidden, hidden),
        nn.ReLU(),
        Dropout(dropout),
        nn.Linear(hidden, out_dim),
    )


class SwingNet(nn.Module):
    """Final-angle predictor of every Table I variant: (embedding, width) -> angle.

    `none` sees only the width; `pp` sees the nominal (drawn) properties in place of an embedding.
    """

    def __init__(self, variant: str, dims: Dims) -> None:
        super().__init__()
        if variant not in ANGLE_VARIANTS:
            raise ValueError(f"unknown angle variant {variant!r}; known: {ANGLE_VARIANTS}")
        self.variant = variant
        self.encoder = (
            PhysicalEncoder(dims, uses_tilt(variant), uses_shake(variant))
            if variant in ("tilt", "shake", "combined")
            else None
        )
        self.embed_dim = {"none": 0, "pp": len(FRICTIONS) + len(PROPERTIES)}.get(
            variant, dims.fusion_dim
        )
        self.predictor = mlp(self.embed_dim + 1, dims.predictor_hidden, 1, dims.dropout)

    def embed(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.encoder is not None:
            return self.encoder(batch.get("tilt"), batch.get("shake"))
        if self.variant == "pp":
            return batch["pp"]
        return batch["width"].new_zeros(batch["width"].shape[0], 0)

    def predict(self, embedding: torch.Tensor, width: torch.Tensor) -> torch.Tensor:
        """Normalised angle, (B,), from an embedding (B, E) and a normalised width (B, 1)."""
        return self.predictor(torch.cat([embedding, width], dim=1)).squeeze(1)

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.predict(self.embed(batch), batch["width"])


class DisentangleHead(nn.Module):
    """Three-layer MLP: embedding -> (mass, com, moi) on a 0-1 scale and friction logits."""

    def __init__(self, in_dim: int, hidden: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.net = mlp(in_dim, hidden, len(PROPERTIES) + len(FRICTIONS), dropout)

    def forward(self, embedding: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(embedding)
        return out[:, : len(PROPERTIES)], out[:, len(PROPERTIES) :]


class PropertyNet(nn.Module):
    """The End-to-End row of Table II: tilt + shake encoders trained on the properties."""

    def __init__(self, dims: Dims) -> None:
        super().__init__()
        self.variant = "end-to-end"
        self.encoder = PhysicalEncoder(dims, tilt=True, shake=True)
        self.head = DisentangleHead(self.encoder.out_dim, dims.head_hidden, dims.dropout)

    def embed(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.encoder(batch["tilt"], batch["shake"])

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        return self.head(self.embed(batch))


def build_model(variant: str, dims: Dims) -> SwingNet | PropertyNet:
    if variant in ANGLE_VARIANTS:
        return SwingNet(variant, dims)
    if variant in PROPERTY_VARIANTS:
        return PropertyNet(dims)
    raise ValueError(f"unknown variant {variant!r}; known: {', '.join(VARIANTS)}")
