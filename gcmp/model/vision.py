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
    conv_stem: widths of 3x3 stride-2 convolutions (each followed by a GELU, then a 1x1 convolution
      to the embedding width) that replace a ViT's linear patch embedding, one per halving of the
      patch size (4 for 16 px patches): the "early convolutions" of Xiao et al. (2021). A patch
      embedding reads each 16 px square on its own, so an object of one patch's size that
      straddles four of them is split; the convolutions see it whole wherever it lies. Empty
      (the default): timm's patch embedding. Only for an encoder trained from scratch.
    """

    name: str = "vit_tiny_patch16_224"
    pretrained: bool = False
    checkpoint_path: str | None = None
    layer: int = -2
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    freeze: bool = True
    conv_stem: list[int] = field(default_factory=list)

    def validate(self) -> None:
        if self.pretrained and self.checkpoint_path:
            raise config_error("model.vision.checkpoint_path", "set either pretrained or checkpoint_path, not both")
        if self.conv_stem and (self.pretrained or self.checkpoint_path):
            raise config_error("model.vision.conv_stem", "replaces the pretrained patch embedding: only for an "
                               "encoder trained from scratch (pretrained: false, no checkpoint_path)")
        if any(int(c) < 1 for c in self.conv_stem):
            raise config_error("model.vision.conv_stem", f"widths must be positive, got {list(self.conv_stem)}")

    @property
    def is_reference(self) -> bool:
        """Whether the weights can be re-created from this config alone (frozen and loaded from a source)."""
        return self.freeze and (self.pretrained or bool(self.checkpoint_path))


def conv_stem(widths, patch_size: tuple[int, int], embed_dim: int) -> nn.Sequential:
    """3x3 stride-2 convolutions of `widths` (GELU after each) and a 1x1 one to `embed_dim`: a drop-in
    for a ViT patch embedding's projection of `patch_size` (square, 2 ** len(widths))."""
    if patch_size[0] != patch_size[1] or 2 ** len(widths) != patch_size[0]:
        raise config_error("model.vision.conv_stem", f"needs one width per halving of the patch size {patch_size[0]} "
                           f"(log2: {patch_size[0].bit_length() - 1}), got {len(widths)}: {list(widths)}")
    layers: list[nn.Module] = []
    c_in = 3
    for width in widths:
        layers += [nn.Conv2d(c_in, int(width), 3, stride=2, padding=1), nn.GELU()]
        c_in = int(width)
    return nn.Sequential(*layers, nn.Conv2d(c_in, embed_dim, 1))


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
        if cfg.conv_stem:
            proj = getattr(getattr(self.model, "patch_embed", None), "proj", None)
            if not isinstance(proj, nn.Conv2d):
                raise config_error("model.vision.conv_stem", f"'{cfg.name}' has no patch embedding to replace")
            self.model.patch_embed.proj = conv_stem(cfg.conv_stem, tuple(proj.stride), proj.out_channels)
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
