"""Projector from vision width to the language model's width (LLaVA's `mlp2x_gelu` or `linear`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torch import nn


@dataclass
class ProjectorConfig:
    """Args:
    kind: `mlp2x_gelu` (Linear-GELU-Linear) or `linear`.
    layer_norm: put a LayerNorm over the vision tokens in front.
    freeze: keep the projector frozen.
    """

    kind: Literal["mlp2x_gelu", "linear"] = "mlp2x_gelu"
    layer_norm: bool = False
    freeze: bool = False


def build_projector(cfg: ProjectorConfig, in_dim: int, out_dim: int) -> nn.Sequential:
    """The projector module for `cfg`, mapping (..., in_dim) to (..., out_dim)."""
    layers: list[nn.Module] = [nn.LayerNorm(in_dim)] if cfg.layer_norm else []
    if cfg.kind == "linear":
        layers.append(nn.Linear(in_dim, out_dim))
    else:
        layers += [nn.Linear(in_dim, out_dim), nn.GELU(), nn.Linear(out_dim, out_dim)]
    projector = nn.Sequential(*layers)
    projector.requires_grad_(not cfg.freeze)
    return projector
