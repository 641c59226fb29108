"""The box refiner: starts as the identity, learns to snap coarse boxes to the object in the pixels."""

from __future__ import annotations

import torch

from gcmp.model.pointer import first_prompts
from gcmp.model.refine import BoxRefiner, jitter_boxes


def _squares(n: int, size: int = 64, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """n images (3, size, size) of one bright rectangle on a dark background, and its normalised box."""
    g = torch.Generator().manual_seed(seed)
    images = torch.full((n, 3, size, size), -1.0)
    boxes = []
    for i in range(n):
        w, h = (torch.randint(8, 20, (2,), generator=g)).tolist()
        x, y = torch.randint(2, size - 22, (2,), generator=g).tolist()
        images[i, :, y:y + h, x:x + w] = 1.0
        boxes.append([x / size, y / size, (x + w) / size, (y + h) / size])
    return images, torch.tensor(boxes)


def test_refiner_starts_as_the_identity():
    images, boxes = _squares(4)
    coarse = jitter_boxes(boxes)
    out = BoxRefiner()(images, torch.arange(4), coarse)
    assert torch.allclose(out[:, :4], coarse, atol=1e-6)
    assert torch.allclose(out[:, 4:], (coarse[:, :2] + coarse[:, 2:]) / 2, atol=1e-6)


def test_refiner_learns_to_snap_jittered_boxes_to_the_object():
    torch.manual_seed(0)
    refiner = BoxRefiner(min_side=0.25)
    opt = torch.optim.AdamW(refiner.parameters(), lr=3e-3)
    for step in range(250):
        images, boxes = _squares(32, seed=step + 1)
        truth = torch.cat([boxes, (boxes[:, :2] + boxes[:, 2:]) / 2], 1)
        loss = refiner.loss(images, torch.arange(32), jitter_boxes(boxes), truth)
        opt.zero_grad()
        loss.backward()
        opt.step()
    images, boxes = _squares(64, seed=10_000)
    coarse = jitter_boxes(boxes)
    with torch.no_grad():
        refined = refiner(images, torch.arange(64), coarse)[:, :4]
    before = ((coarse - boxes).abs().mean() * 64).item()  # mean corner error in pixels
    after = ((refined - boxes).abs().mean() * 64).item()
    assert after < 0.5 * before, (before, after)


def test_first_prompt_of_each_image():
    assert first_prompts(None, 3, torch.device("cpu")).tolist() == [0, 1, 2]
    assert first_prompts(torch.tensor([0, 0, 1, 1, 1, 2]), 3, torch.device("cpu")).tolist() == [0, 2, 5]

