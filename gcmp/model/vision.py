"""Vision encoder: any timm model by name, returning the patch tokens of one layer.

ViT/EVA blocks give patch tokens directly (prefix/class tokens dropped); a
convolutional stage's feature map is flattened to tokens. The default layer is the
second-to-last, as LLaVA and BLIP-2 use. A frozen encoder stays in eval mode and
runs under `no_grad`, so its features can also be cached on disk.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import timm
import torch
from torch import nn

from gcmp.config import config_error
from gcmp.errors import GcmpError


@dataclass
class VisionConfig:
    """Args:
    name: timm model name (e.g. `eva_giant_patch14_clip_224`, `vit_tiny_patch16_224`).
    pretrained: load timm's pretrained weights (from the local Hugging Face cache when offline).
    checkpoint_path: a local weights file (.pth/.bin/.safetensors, e.g. the downloaded timm/EVA-CLIP
      weights) loaded through timm's pretrained path instead of the hub.
    layer: which block/stage to take tokens from (negative counts from the end).
    model_kwargs: keyword overrides passed to `timm.create_model` (img_size, depth, embed_dim, ...).
    freeze: keep the encoder frozen (eval mode, no gradients).
    """

    name: str = "vit_tiny_patch16_224"
    pretrained: bool = False
    checkpoint_path: str | None = None
    layer: int = -2
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    freeze: bool = True

    def validate(self) -> None:
        if self.pretrained and self.checkpoint_path:
            raise config_error("model.vision.checkpoint_path", "set either pretrained or checkpoint_path, not both")

    @property
    def is_reference(self) -> bool:
        """Whether the weights can be re-created from this config alone (frozen and loaded from a source)."""
        return self.freeze and (self.pretrained or bool(self.checkpoint_path))


def create_timm_model(cfg: VisionConfig, load_weights: bool = True) -> nn.Module:
    """`timm.create_model` with errors that name the model and the weights source."""
    if not timm.is_model(cfg.name):
        raise GcmpError(f"vision encoder '{cfg.name}' is not a timm model name")
    kwargs = dict(cfg.model_kwargs)
    kwargs.setdefault("num_classes", 0)
    pretrained = cfg.pretrained and load_weights
    checkpoint = cfg.checkpoint_path if load_weights else None
    if checkpoint and not Path(checkpoint).is_file():
        raise GcmpError(f"vision checkpoint_path not found: {checkpoint}")
    if checkpoint:
        # timm's pretrained path applies the model's checkpoint filter (format conversion, head removal)
        kwargs["pretrained_cfg_overlay"] = dict(file=str(checkpoint))
    try:
        return timm.create_model(cfg.name, pretrained=pretrained or bool(checkpoint), **kwargs)
    except (OSError, RuntimeError, ValueError, TypeError) as exc:
        source = f"checkpoint {checkpoint}" if checkpoint else ("pretrained weights" if pretrained else "config")
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GcmpError(f"cannot create vision encoder '{cfg.name}' from {source} (offline?): {first}") from None


class VisionEncoder(nn.Module):
    """A timm model that maps images (B,3,S,S) to tokens (B,N,C) of the configured layer.

    The layers after that one (and the final norm and head) are pruned from `model`.
    """

    def __init__(self, cfg: VisionConfig, model: nn.Module | None = None):
        super().__init__()
        self.cfg = cfg
        self.model = model if model is not None else create_timm_model(cfg)
        if not hasattr(self.model, "forward_intermediates"):
            raise GcmpError(f"vision encoder '{cfg.name}' has no forward_intermediates in this timm version")
        info = self.model.feature_info
        self.layer_index = cfg.layer if cfg.layer >= 0 else len(info) + cfg.layer
        if not 0 <= self.layer_index < len(info):
            raise GcmpError(f"model.vision.layer {cfg.layer} is out of range for '{cfg.name}' ({len(info)} layers)")
        self.width = int(info[self.layer_index]["num_chs"])
        data_cfg = timm.data.resolve_model_data_config(self.model)
        patch_embed = getattr(self.model, "patch_embed", None)
        size = getattr(patch_embed, "img_size", None) or data_cfg["input_size"][1:]
        self.image_size = (int(size[0]), int(size[1]))
        self.mean = tuple(float(v) for v in data_cfg["mean"])
        self.std = tuple(float(v) for v in data_cfg["std"])
        reduction = int(info[self.layer_index]["reduction"])
        self.grid = (self.image_size[0] // reduction, self.image_size[1] // reduction)
        self.num_tokens = self.grid[0] * self.grid[1]
        if hasattr(self.model, "prune_intermediate_layers"):
            # drop the layers after the one we read: less compute, and no unused parameters under DDP
            self.model.prune_intermediate_layers([self.layer_index], prune_norm=True, prune_head=True)
        if cfg.freeze:
            self.model.requires_grad_(False)
            self.model.eval()

    def train(self, mode: bool = True) -> "VisionEncoder":
        """Switch mode; a frozen encoder always stays in eval mode."""
        super().train(mode)
        if self.cfg.freeze:
            self.model.eval()
        return self

    def _tokens(self, pixel_values: torch.Tensor) -> torch.Tensor:
        feats = self.model.forward_intermediates(
            pixel_values, indices=[self.layer_index], intermediates_only=True, stop_early=True
        )[0]
        if feats.ndim == 4:  # NCHW map (ViT grids too) -> (B, H*W, C)
            feats = feats.flatten(2).transpose(1, 2)
        return feats

    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """Tokens (B, N, C) of the configured layer."""
        if self.cfg.freeze:
            with torch.no_grad():
                return self._tokens(pixel_values)
        return self._tokens(pixel_values)
