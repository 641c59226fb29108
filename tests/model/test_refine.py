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


def test_embed_crops_the_box_enlarged_by_the_embed_context():
    """`embed_context` (`model.pointer.crop_context`): `embed` reads the box enlarged that many times,
    while `forward` keeps the refiner's own crops; 0 (the default) is the refiner's context."""
    torch.manual_seed(0)
    images, boxes = _squares(3)
    index = torch.arange(3)
    default = BoxRefiner(embed_dim=8)
    assert default.embed_context == default.context == 2.0
    assert torch.equal(default.embed_regions(boxes), default.regions(boxes))
    tight = BoxRefiner(embed_dim=8, embed_context=1.25, min_side=0.05)
    region = tight.embed_regions(boxes)
    assert torch.allclose(region[:, 2:] - region[:, :2], (boxes[:, 2:] - boxes[:, :2]) * 1.25)
    assert torch.equal(tight.embed(images, index, boxes), tight.embed_crops(tight.crops(images, index, region)))
    wide = tight.embed_crops(tight.crops(images, index, tight.regions(boxes)))
    assert not torch.allclose(tight.embed(images, index, boxes), wide)
    same = BoxRefiner(embed_dim=8, min_side=0.05)  # the same weights, crops at twice the box
    same.load_state_dict(tight.state_dict())
    assert torch.equal(tight(images, index, boxes), same(images, index, boxes))  # refinement: twice the box


def test_first_prompt_of_each_image():
    assert first_prompts(None, 3, torch.device("cpu")).tolist() == [0, 1, 2]
    assert first_prompts(torch.tensor([0, 0, 1, 1, 1, 2]), 3, torch.device("cpu")).tolist() == [0, 2, 5]



def test_refine_grow_trains_from_a_one_cell_box_at_any_of_the_objects_cells_towards_its_box():
    """`model.pointer.refine_grow`: a third proposal per object, the dense head's box at a random cell
    whose box target is the object's (`random_own_cells`), moved a random part of the way to the truth."""
    from gcmp.model.pointer_head import (CENTRE, MASK, PointerConfig, PointerHead, cell_boxes, dense_targets,
                                         own_cells, random_own_cells)

    grid, w, h = (4, 4), 64, 64
    zone, line, cup = [0, 2, 56, 44], [0, 20, 56, 28], [44, 46, 60, 62]
    objects = [{"bbox": b, "point": [(b[0] + b[2]) / 2, (b[1] + b[3]) / 2], "referable": True}
               for b in (zone, line, cup)]
    targets = dense_targets(objects, w, h, grid, owned=True)[None]
    image, cell = ((targets[..., CENTRE] > 0) & (targets[..., MASK] > 0)).nonzero(as_tuple=True)
    truth = cell_boxes(targets[image, cell][:, 2:8], cell, 1.0, 1.0, grid)[:, :4]
    mine = [set(own_cells(targets[0], (t * w).tolist(), w, h, grid).tolist()) for t in truth]
    assert sorted(len(m) for m in mine) == [1, 4, 8]  # the cup, the line, the zone around the line
    torch.manual_seed(0)
    drawn = [set() for _ in mine]
    for _ in range(60):
        for k, c in enumerate(random_own_cells(targets, image, truth, grid).tolist()):
            drawn[k].add(c)
    assert drawn == mine  # every own cell, and no other

    head = PointerHead(16, PointerConfig(enabled=True, refine=True))
    one_cell = torch.tensor([-0.5, -0.5, 0.5, 0.5, 0.0, 0.0]).repeat(1, 16, 1)  # the dense head's usual box
    out = torch.cat([torch.zeros(1, 16, 1), one_cell], -1)
    seen = {}

    def record(pixel_values, image_index, proposals, wanted, weights=None):
        seen["proposals"], seen["wanted"], seen["weights"] = proposals, wanted, weights
        return proposals.sum()

    head.refiner.loss = record
    pixels = torch.zeros(1, 3, h, w)
    head.refine_loss(pixels, out, targets, grid)
    assert len(seen["proposals"]) == 2 * len(truth) and seen["weights"] is None  # every proposal weighs 1
    weighted = targets.clone()
    weighted[0, int(cell[0]), MASK] = 4.0  # `held_weight` at the first object's centre cell
    head.refine_loss(pixels, out, weighted, grid, weigh_held=True)
    assert seen["weights"].tolist() == ([4.0] + [1.0] * (len(truth) - 1)) * 2  # per proposal, both kinds
    head.refine_loss(pixels, out, weighted, grid)
    assert seen["weights"] is None  # `held_weight` 1: the plain mean, whatever the column holds
    head.refine_loss(pixels, out, targets, grid, grow=True)
    k = len(truth)
    assert len(seen["proposals"]) == 3 * k and torch.equal(seen["wanted"][2 * k:, :4], truth)
    starts = cell_boxes(one_cell[0], torch.arange(16), 1.0, 1.0, grid)[:, :4]
    parts, away = [], 0
    for _ in range(20):
        head.refine_loss(pixels, out, targets, grid, grow=True)
        for p, t, m, centre in zip(seen["proposals"][2 * k:], truth, mine, cell.tolist()):
            on_path = []  # on the way from one of its cells' boxes to it
            for c in m:
                d = t - starts[c]
                part = float((p - starts[c]) @ d / (d @ d))
                if 0 <= part <= 1 and torch.allclose(starts[c] + part * d, p, atol=1e-6):
                    on_path.append((c, part))
            assert on_path
            parts += [part for _, part in on_path]
            away += all(c != centre for c, _ in on_path)
    assert away > 0  # not always the centre cell's box
    assert min(parts) < 0.25 and max(parts) > 0.75 and any(0.1 < x < 0.9 for x in parts)  # all the way along

    # refine_from_cell: every start box is centred on its cell, its size kept; the grow proposals go
    # from there towards the truth
    from gcmp.model.pointer_head import centred_on_cells
    cell_centres = torch.stack([(cell % grid[1] + 0.5) / grid[1], (cell // grid[1] + 0.5) / grid[0]], 1)
    torch.manual_seed(1)
    head.refine_loss(pixels, out, targets, grid, grow=True)
    torch.manual_seed(1)
    head.refine_loss(pixels, out, targets, grid, grow=True, from_cell=True)
    coarse, jittered = seen["proposals"][:k], seen["proposals"][k:2 * k]
    assert torch.equal(coarse, centred_on_cells(starts[cell], cell, grid))
    for boxes in (coarse, jittered):  # tolerance: float32 rounding of the centre, (x1 + x2) / 2
        assert torch.allclose((boxes[:, :2] + boxes[:, 2:]) / 2, cell_centres, atol=1e-6)
    torch.manual_seed(1)
    head.refine_loss(pixels, out, targets, grid, grow=True)
    unmoved = seen["proposals"][k:2 * k]
    assert torch.allclose(jittered[:, 2:] - jittered[:, :2], unmoved[:, 2:] - unmoved[:, :2], atol=1e-6)
    torch.manual_seed(1)
    head.refine_loss(pixels, out, targets, grid, grow=True, from_cell=True)
    for p, t, m in zip(seen["proposals"][2 * k:], truth, mine):  # on the way from a centred own cell's box
        on_path = False
        for c in m:
            start = centred_on_cells(starts[[c]], torch.tensor([c]), grid)[0]
            d = t - start
            part = float((p - start) @ d / (d @ d))
            on_path |= bool(torch.allclose(start + part * d, p, atol=1e-5))
        assert on_path
