"""Box refinement from pixels: a second look at the image around each coarse box.

The pointer's dense head reads a box from one image patch (16 px at the tiny recipe's
128x128), so its corners are a few pixels off on objects of about 18 px. The refiner
crops the *input image* around the coarse box (RoI-align of the box enlarged by
`context`, sampled at `size` x `size`), runs a small CNN on the crop and regresses the
box corners and the point as offsets from where the coarse box sits in the crop
(in crop units, so the loss is relative to the object's size, like IoU). It is the
"finer offset" after a patch-index token, as a two-stage detector's box head.

Training proposals come from two places for every object whose centre cell the dense
targets mark: the dense head's own (detached) box at that cell, which is what the
refiner sees at prediction time, and the true box jittered in position and size,
which is informative from the first step when the dense head's boxes are still noise.
"""

from __future__ import annotations

import torch
from torch import nn
from torchvision.ops import roi_align


class BoxRefiner(nn.Module):
    """Refine normalised boxes (x1, y1, x2, y2 in [0, 1]) from a crop of the pixels around them.

    Args:
        size: the crop is resampled to size x size (RoI-align).
        context: the crop is the box enlarged this many times around its centre.
        min_side: the crop's side is at least this (normalised image units).
        channels: widths of the CNN's conv layers (each after the first halves the resolution).
        embed_dim: with a positive width, `embed` maps the CNN's features of a crop to a vector of
            it (`gcmp.model.pointer_head.PointerConfig.crops`).
        embed_context: `embed`'s crops are the box enlarged this many times (0: `context`;
            `gcmp.model.pointer_head.PointerConfig.crop_context`).
    """

    def __init__(self, size: int = 32, context: float = 2.0, min_side: float = 0.125,
                 channels: tuple[int, ...] = (16, 32, 64, 64), embed_dim: int = 0, embed_context: float = 0.0):
        super().__init__()
        self.size, self.context, self.min_side = size, context, min_side
        self.embed_context = embed_context or context
        layers: list[nn.Module] = []
        c_in = 3
        for i, c in enumerate(channels):
            layers += [nn.Conv2d(c_in, c, 3, stride=1 if i == 0 else 2, padding=1), nn.GELU()]
            c_in = c
        self.cnn = nn.Sequential(*layers)
        side = size // 2 ** (len(channels) - 1)
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(c_in * side * side, 128), nn.GELU(), nn.Linear(128, 6))
        nn.init.zeros_(self.fc[-1].weight)  # start as the identity: refined = coarse
        nn.init.zeros_(self.fc[-1].bias)
        self.embedding = nn.Sequential(nn.Flatten(), nn.Linear(c_in * side * side, embed_dim)) if embed_dim else None

    def regions(self, boxes: torch.Tensor, context: float | None = None) -> torch.Tensor:
        """(K, 4) crop regions of normalised boxes (K, 4): enlarged by `context` (default the
        refiner's), at least `min_side`."""
        centre = (boxes[:, :2] + boxes[:, 2:]) / 2
        side = ((boxes[:, 2:] - boxes[:, :2]).abs() * (context or self.context)).clamp(min=self.min_side, max=1.0)
        return torch.cat([centre - side / 2, centre + side / 2], 1)

    def crops(self, pixel_values: torch.Tensor, image_index: torch.Tensor, region: torch.Tensor) -> torch.Tensor:
        """(K, 3, size, size) RoI-aligned crops of normalised `region`s (K, 4) on `pixel_values[image_index]`."""
        h, w = pixel_values.shape[-2:]
        scale = torch.tensor([w, h, w, h], dtype=region.dtype, device=region.device)
        rois = torch.cat([image_index[:, None].to(region.dtype), region * scale], 1)
        return roi_align(pixel_values.float(), rois, self.size, spatial_scale=1.0, sampling_ratio=2, aligned=True)

    def embed_regions(self, boxes: torch.Tensor) -> torch.Tensor:
        """(K, 4) regions `embed` crops around normalised boxes (K, 4): enlarged by `embed_context`."""
        return self.regions(boxes, self.embed_context)

    def embed(self, pixel_values: torch.Tensor, image_index: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        """(K, embed_dim) embeddings of the crops around normalised `boxes` (K, 4) (`embed_regions`; with
        `embed_context` at `context`, the same crops as `forward`)."""
        return self.embed_crops(self.crops(pixel_values, image_index, self.embed_regions(boxes.detach().float())))

    def embed_crops(self, crops: torch.Tensor) -> torch.Tensor:
        """(K, embed_dim) embeddings of `crops` (K, 3, size, size) as `crops` cuts them."""
        return self.embedding(self.cnn(crops))

    def forward(self, pixel_values: torch.Tensor, image_index: torch.Tensor, boxes: torch.Tensor,
                points: torch.Tensor | None = None) -> torch.Tensor:
        """(K, 6) refined [x1, y1, x2, y2, px, py] (normalised) of coarse `boxes` (K, 4) on images
        `pixel_values[image_index]`; `points` (K, 2) are the coarse points (default: box centres)."""
        boxes = boxes.detach().float()
        if points is None:
            points = (boxes[:, :2] + boxes[:, 2:]) / 2
        region = self.regions(boxes)
        crops = self.crops(pixel_values, image_index, region)
        origin, extent = region[:, :2].repeat(1, 3), (region[:, 2:] - region[:, :2]).repeat(1, 3)
        coarse = (torch.cat([boxes, points.detach().float()], 1) - origin) / extent  # in crop units
        return origin + (coarse + self.fc(self.cnn(crops))) * extent

    def loss(self, pixel_values: torch.Tensor, image_index: torch.Tensor, proposals: torch.Tensor,
             targets: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
        """Mean L1 (in crop units) of the refined proposals (K, 4) against targets (K, 6) [box, point];
        with `weights` (K,), the mean over proposals weighted by them."""
        if len(proposals) == 0:
            return pixel_values.new_zeros(()) + 0.0 * sum(p.sum() for p in self.parameters())
        refined = self(pixel_values, image_index, proposals)
        region = self.regions(proposals.detach().float())
        extent = (region[:, 2:] - region[:, :2]).repeat(1, 3)
        error = ((refined - targets) / extent).abs()
        if weights is None:
            return error.mean()
        return (error.mean(1) * weights).sum() / weights.sum()


def jitter_boxes(boxes: torch.Tensor, shift: float = 0.15, scale: float = 0.2,
                 generator: torch.Generator | None = None) -> torch.Tensor:
    """Normalised boxes (K, 4) moved by N(0, `shift`) of their size and resized by exp(N(0, `scale`))
    (noise from `generator`, default torch's global one)."""
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2
    size = (boxes[:, 2:] - boxes[:, :2]).clamp(min=1e-3)
    noise = torch.randn(len(boxes), 4, generator=generator).to(boxes.device) if generator is not None \
        else torch.randn(len(boxes), 4, device=boxes.device)
    centre = centre + noise[:, :2] * shift * size
    size = size * torch.exp(noise[:, 2:] * scale)
    return torch.cat([centre - size / 2, centre + size / 2], 1)
