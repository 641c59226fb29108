"""Pointer location tokens: dense targets, pointer labels, joint logits, decoding, save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gcmp.errors import ConfigError
from gcmp.model import GCMP, BoxCodec
from gcmp.model.pointer_head import (CENTRE, MASK, RELATIVE_FEATURES, cell_boxes, cell_sizes, centre_cell,
                                     dense_targets, pointer_cells, proposal_groups, read_boxes)
from gcmp.train.data import Collator

POINTER = {"pointer.enabled": True}


def _obj(bbox, point=None, referable=True):
    return {"bbox": bbox, "point": point or [(bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2],
            "referable": referable}


def test_dense_targets_read_back_to_the_objects_boxes():
    # 64x32 image, 4x2 grid of 16x16 cells
    big = _obj([0, 0, 36, 30], point=[10, 20])      # cells 0,1,4,5 (cell centres x 8,24 / y 8,24); centre in 1
    small = _obj([17, 17, 30, 30], point=[25, 25])  # cell 5 only: smaller, wins there; centre in 5
    hidden = _obj([48, 0, 64, 16], referable=False)
    t = dense_targets([big, small, hidden], 64, 32, (2, 4))
    assert t[:, MASK].tolist() == [1, 1, 0, 0, 1, 1, 0, 0]
    assert t[:, CENTRE].nonzero().flatten().tolist() == [1, 5]
    boxes, points = read_boxes(t[:, 1:8], [1, 5], 64, 32, (2, 4))  # dense outputs laid out as the targets
    assert np.allclose(boxes, [[0, 0, 36, 30], [17, 17, 30, 30]], atol=1e-5)
    assert np.allclose(points, [[10, 20], [25, 25]], atol=1e-5)


def test_centre_cells_and_pointer_order():
    assert centre_cell([0, 0, 10, 10], 64, 32, (2, 4)) == 0
    assert centre_cell([60, 30, 64, 32], 64, 32, (2, 4)) == 7  # clamped into the grid
    assert pointer_cells([[50, 20, 60, 30], [0, 0, 10, 10], [2, 2, 8, 8]], 64, 32, (2, 4)) == [0, 7]


def test_a_small_object_between_cell_centres_still_gets_its_centre_cell():
    t = dense_targets([_obj([1, 1, 6, 6])], 32, 32, (2, 2))  # no cell centre (8 or 24) inside
    assert t[:, MASK].tolist() == [1, 0, 0, 0] and t[0, CENTRE] == 1


def test_owned_cells_point_where_the_dense_box_is_the_targets_own():
    """A zone with a line across its middle: the line, smaller, wins the zone's centre cell, so
    the box target there is the line's. With `owned`, the zone's pointer goes to the cell it owns
    nearest its centre, the centre map marks that cell, and an object covered everywhere gets its
    centre cell back. Without it, the targets are as before."""
    from gcmp.model.pointer_head import mirror_dense, owned_cell

    grid, w, h = (4, 4), 64, 64  # 16 px cells, centres at 8, 24, 40, 56
    zone, line = [0, 2, 56, 44], [0, 20, 56, 28]  # the line covers the cell centres of row 1
    plain = dense_targets([_obj(zone), _obj(line)], w, h, grid)
    owned = dense_targets([_obj(zone), _obj(line)], w, h, grid, owned=True)
    c = centre_cell(zone, w, h, grid)
    assert c == 5 and np.allclose(read_boxes(plain[:, 1:8], [c], w, h, grid)[0], [line])  # taken by the line
    cell = owned_cell(owned, zone, w, h, grid)
    assert cell == 1  # the zone's cell nearest its centre (28, 23): (24, 8) rather than (24, 40)
    assert np.allclose(read_boxes(owned[:, 1:8], [cell], w, h, grid)[0], [zone], atol=1e-4)
    assert owned[cell, CENTRE] == 1 and plain[cell, CENTRE] == 0 and plain[c, CENTRE] == 1
    assert torch.equal(plain[:, [MASK, 2, 3, 4, 5, 6, 7]], owned[:, [MASK, 2, 3, 4, 5, 6, 7]])
    assert pointer_cells([zone], w, h, grid) == [c] and pointer_cells([zone], w, h, grid, owned) == [cell]
    assert owned_cell(owned, [1, 1, 2, 2], w, h, grid) == 0  # a box no cell has: its centre cell
    # mirrored (the training data's hflip): the mirrored cell
    mirrored = [w - zone[2], zone[1], w - zone[0], zone[3]]
    assert owned_cell(mirror_dense(owned, grid), mirrored, w, h, grid) == 2
    # a big object whose four cells a smaller one inside it takes gets its centre cell back
    big, small = [0, 0, 36, 36], [4, 4, 30, 30]
    covered = dense_targets([_obj(big), _obj(small)], w, h, grid)
    assert owned_cell(covered, big, w, h, grid) == centre_cell(big, w, h, grid) == 5
    assert np.allclose(read_boxes(covered[:, 1:8], [5], w, h, grid)[0], [small])
    fixed = dense_targets([_obj(big), _obj(small)], w, h, grid, owned=True)
    assert np.allclose(read_boxes(fixed[:, 1:8], [5], w, h, grid)[0], [big])
    assert owned_cell(fixed, small, w, h, grid) == 1 and fixed[1, CENTRE] == 1 and fixed[5, CENTRE] == 1
    # ... unless that cell is all the smaller one has
    alone = dense_targets([_obj([18, 18, 30, 30]), _obj([20, 20, 28, 28])], w, h, grid, owned=True)
    assert np.allclose(read_boxes(alone[:, 1:8], [5], w, h, grid)[0], [[20, 20, 28, 28]])


def test_held_weight_weighs_the_cells_of_an_object_lying_on_another():
    """`model.pointer.held_weight`: the cells a held object owns (`held`: its point inside a lower
    object's box at least twice its area) carry the weight in the targets' first column, and the
    dense loss and the refiner's loss are means weighted by it; at 1 the targets are as before."""
    from gcmp.model.pointer_head import PointerConfig, PointerHead
    from gcmp.model.refine import BoxRefiner

    grid, w, h = (4, 4), 64, 64  # cell centres at 8, 24, 40, 56
    bowl = {**_obj([0, 0, 36, 36]), "position": [0.0, 0.0, 0.0]}       # cells 0, 1, 4, 5
    heart = {**_obj([14, 14, 26, 26]), "position": [0.0, 0.0, 0.02]}   # in the bowl: wins cell 5
    cup = {**_obj([44, 44, 60, 60]), "position": [0.1, 0.1, 0.0]}      # cell 15, on the table
    scene = [bowl, heart, cup]
    plain = dense_targets(scene, w, h, grid, owned=True)
    weighted = dense_targets(scene, w, h, grid, owned=True, held_weight=5.0)
    assert torch.equal(dense_targets(scene, w, h, grid, owned=True, held_weight=1.0), plain)
    assert plain[:, MASK].tolist() == [1, 1, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]
    assert weighted[:, MASK].tolist() == [1, 1, 0, 0, 1, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]  # the heart's cell
    assert torch.equal(weighted[:, 1:], plain[:, 1:])  # boxes, points and centres unchanged
    lower = {**heart, "position": [0.0, 0.0, -0.01]}  # below the bowl's position: not lying in it
    assert dense_targets([bowl, lower, cup], w, h, grid, owned=True, held_weight=5.0)[:, MASK].max() == 1
    assert torch.equal(dense_targets(scene, w, h, grid, held_weight=5.0)[:, MASK], weighted[:, MASK])  # not owned too

    head = PointerHead(16, PointerConfig(enabled=True))
    out = torch.zeros(1, 16, 7)
    l1 = (out[0, :, 1:7] - plain[:, 2:8]).abs().mean(-1)
    on = plain[:, MASK] > 0
    assert torch.allclose(head.dense_loss(out, plain[None], 1.0, 0.0), l1[on].mean())
    weights = weighted[:, MASK]
    assert torch.allclose(head.dense_loss(out, weighted[None], 1.0, 0.0), (l1 * weights).sum() / weights.sum())
    assert not torch.allclose(head.dense_loss(out, weighted[None], 1.0, 0.0), l1[on].mean())

    torch.manual_seed(0)
    refiner = BoxRefiner()
    pixels = torch.rand(1, 3, h, w)
    proposals = torch.tensor([[0.1, 0.1, 0.5, 0.5], [0.6, 0.6, 0.9, 0.9]])
    wanted = torch.tensor([[0.2, 0.2, 0.4, 0.4, 0.3, 0.3], [0.7, 0.7, 0.95, 0.95, 0.8, 0.8]])
    index = torch.zeros(2, dtype=torch.long)
    each = torch.stack([refiner.loss(pixels, index[:1], proposals[[k]], wanted[[k]]) for k in range(2)])
    assert torch.allclose(refiner.loss(pixels, index, proposals, wanted), each.mean())
    assert torch.allclose(refiner.loss(pixels, index, proposals, wanted, torch.tensor([3.0, 1.0])),
                          (3 * each[0] + each[1]) / 4)


@pytest.mark.parametrize("bad", [0, -1.0, float("inf"), True])
def test_held_weight_must_be_a_positive_number(tiny_config, bad):
    with pytest.raises(ConfigError, match="pointer.held_weight"):
        tiny_config(**POINTER, **{"pointer.held_weight": bad})


@pytest.mark.parametrize("bad", [-1.0, float("inf"), float("nan")])
def test_crop_context_must_be_a_positive_number_with_crops(tiny_config, bad):
    with pytest.raises(ConfigError, match="model.pointer.crop_context"):
        tiny_config(**CROPS, **{"pointer.crop_context": bad})
    with pytest.raises(ConfigError, match="model.pointer.crop_context"):  # nothing to crop without crops
        tiny_config(**POINTER, **{"pointer.refine": True, "pointer.crop_context": 1.25})
    assert tiny_config(**CROPS, **{"pointer.crop_context": 1.25}).pointer.crop_context == 1.25


def test_pointer_labels_joint_logits_and_loss(tiny_config, tokenizer, images):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER), tokenizer)
    n, offset = model.vision.num_tokens, model.pointer_offset
    collate = Collator(tokenizer, 32, 32, pointer_offset=offset)
    pixels = model.preprocess(images)
    items = [
        {"prompt": "box: the red block", "target": "", "pointer_cells": [3, 9], "pixel_values": pixels[0]},
        {"prompt": "box: the leftmost object", "target": BoxCodec.none_text, "pointer_cells": [],
         "pixel_values": pixels[1]},
    ]
    batch = collate(items)
    eos = tokenizer.eos_token_id
    assert batch["labels"][0].tolist()[:3] == [offset + 3, offset + 9, eos]
    none_ids = tokenizer(BoxCodec.none_text)["input_ids"]
    assert [t for t in batch["labels"][1].tolist() if t != -100] == none_ids
    dense = torch.stack([dense_targets([_obj([1, 1, 20, 20])], 60, 40, model.vision.grid)] * 2)
    out = model(**batch, dense_targets=dense)
    assert out.logits.shape[-1] == offset + n
    loss = torch.nn.functional.cross_entropy(out.logits.transpose(1, 2), batch["labels"], ignore_index=-100)
    (loss + out.pointer_loss).backward()
    head = model.pointer_head
    assert head.key.weight.grad.abs().sum() > 0 and head.embed.weight.grad.abs().sum() > 0
    assert head.dense[0].weight.grad.abs().sum() > 0
    assert any(p is head.key.weight for p in model.parameter_groups()["projector"])


@pytest.mark.parametrize("extra", [{}, {"pointer.word_match": True, "pointer.dense_skip": True},
                                   {"pointer.refine": True, "pointer.word_match": True, "pointer.step_gate": True,
                                    "pointer.word_match_heads": 2}],
                         ids=["plain", "word_match+dense_skip", "refine+2_gated_heads"])
def test_pointer_model_overfits_one_example_and_decodes_its_box(tiny_config, tokenizer, images, tmp_path, extra):
    """Labels -> joint logits -> greedy pointer decoding -> box read from the dense head, end to end."""
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **extra), tokenizer)
    grid, offset = model.vision.grid, model.pointer_offset
    box = [20.0, 5.0, 44.0, 30.0]  # in the 60x40 images
    cell = pointer_cells([box], 60, 40, grid)
    collate = Collator(tokenizer, 32, 32, pointer_offset=offset)
    pixels = model.preprocess(images[:1])
    batch = collate([{"prompt": "box: the red block", "target": "", "pointer_cells": cell, "pixel_values": pixels[0]}])
    dense = dense_targets([_obj(box)], 60, 40, grid)[None]
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    model.train()
    for _ in range(150):
        out = model(**batch, dense_targets=dense)
        loss = torch.nn.functional.cross_entropy(out.logits.transpose(1, 2), batch["labels"], ignore_index=-100)
        opt.zero_grad()
        (loss + out.pointer_loss + out.get("refine_loss", 0.0)).backward()
        opt.step()
    assert ("refine_loss" in out) == bool(extra.get("pointer.refine"))
    pred = model.predict(images[:1], ["the red block"], mode="box")[0]
    assert len(pred.boxes) == 1 and pred.scores[0] > 0.5
    assert np.allclose(pred.boxes[0], box, atol=3.0)
    assert BoxCodec.decode(pred.raw_text, 60, 40) and np.allclose(BoxCodec.decode(pred.raw_text, 60, 40)[0], box, atol=3.0)
    point = model.predict(images[:1], ["the red block"], mode="point")[0]
    assert point.boxes == [] and np.allclose(point.points[0], [32, 17.5], atol=3.0)
    if extra.get("pointer.refine"):  # predict reads its boxes through the refiner
        bias = model.pointer_head.refiner.fc[-1].bias
        kept = bias.detach().clone()
        with torch.no_grad():
            bias[0] += 0.1  # x1 0.1 crop widths further right
        moved = model.predict(images[:1], ["the red block"], mode="box")[0].boxes[0]
        assert moved[0] > pred.boxes[0][0] + 1.0 and np.allclose(moved[1:], pred.boxes[0][1:])
        with torch.no_grad():
            bias.copy_(kept)

    model.save_pretrained(tmp_path / "m")
    assert (tmp_path / "m" / "pointer.safetensors").is_file()
    loaded = GCMP.from_pretrained(tmp_path / "m")
    again = loaded.predict(images[:1], ["the red block"], mode="box")[0]
    assert again.boxes == pred.boxes and again.scores == pred.scores


@pytest.mark.parametrize("relative", [False, True], ids=["anchors", "anchors+relative"])
def test_anchor_pointers_come_first_and_are_not_answers(tiny_config, tokenizer, images, relative):
    """An anchored example: labels [anchor pointer, target pointer, </s>]; predict answers the target only."""
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"pointer.anchors": True, "pointer.word_match": True,
                                                 "pointer.relative": relative}), tokenizer)
    grid, n = model.vision.grid, model.vision.num_tokens
    assert model.anchor_offset == model.pointer_offset + n
    target, anchor = [2.0, 22.0, 20.0, 38.0], [40.0, 2.0, 58.0, 18.0]  # in the 60x40 images
    collate = Collator(tokenizer, 32, 32, pointer_offset=model.pointer_offset, anchor_offset=model.anchor_offset)
    item = {"prompt": "box: the block left of the ball", "target": "", "pixel_values": model.preprocess(images[:1])[0],
            "pointer_cells": pointer_cells([target], 60, 40, grid), "anchor_cells": pointer_cells([anchor], 60, 40, grid)}
    batch = collate([item])
    assert batch["labels"][0].tolist()[:3] == [model.anchor_offset + item["anchor_cells"][0],
                                               model.pointer_offset + item["pointer_cells"][0], tokenizer.eos_token_id]
    dense = dense_targets([_obj(target), _obj(anchor)], 60, 40, grid)[None]
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    model.train()
    for _ in range(150):
        out = model(**batch, dense_targets=dense)
        assert out.logits.shape[-1] == model.pointer_offset + 2 * n
        loss = torch.nn.functional.cross_entropy(out.logits.transpose(1, 2), batch["labels"], ignore_index=-100)
        opt.zero_grad()
        (loss + out.pointer_loss).backward()
        opt.step()
    assert model.pointer_head.anchor_role.grad.abs().sum() > 0
    if relative:
        assert model.pointer_head.relative.weight.grad.abs().sum() > 0
    for set_decoding in (False, True):
        model.config.pointer.set_decoding = set_decoding
        pred = model.predict(images[:1], ["the block left of the ball"], mode="box")[0]
        assert len(pred.boxes) == 1 and np.allclose(pred.boxes[0], target, atol=3.0)


def test_relative_position_term_follows_the_anchors_pointed_so_far(tiny_config, tokenizer):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"pointer.relative": True}), tokenizer)
    head, grid = model.pointer_head, model.vision.grid  # 4x4 cells
    states = torch.randn(1, 3, 32)
    anchors = torch.tensor([[-1, 6, -1]])  # decoder input 1 is an anchor pointer to cell 6 (row 1, col 2)
    assert head.relative_logits(states, anchors, grid).abs().max() == 0  # zero-initialised: no term yet
    with torch.no_grad():
        head.relative.bias[3] = 10.0  # weight on relu(-dx): "left of the anchor"
    term = head.relative_logits(states, anchors, grid)[0]
    assert term[0].abs().max() == 0  # step 0 has seen no anchor
    left, right = [4, 5, 12], [7, 15]  # columns 0-1 / 3 of the cells
    for step in (1, 2):
        assert (term[step, left] > 0).all() and (term[step, right] == 0).all() and term[step, 6] == 0
    assert term[1, 4] > term[1, 5]  # further left, larger
    # only the last steps' rows when the states are the last step alone (decoding)
    assert torch.allclose(head.relative_logits(states[:, -1:], anchors, grid)[0, 0], term[2])


def test_size_feature_tells_each_cells_box_size_against_the_scenes(tiny_config, tokenizer, images):
    """"The small X": the position term's size column weighs the log area of each cell's read box
    less the centre-weighted mean, so a negative weight prefers the smaller of two objects."""
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"pointer.relative": True, "pointer.size_feature": True}), tokenizer)
    head, grid, n = model.pointer_head, model.vision.grid, model.vision.num_tokens  # 4x4 cells
    dense = torch.zeros(1, n, 7)
    dense[..., 0] = -30.0  # no object but at cells 0 and 5
    dense[0, 0, :5] = torch.tensor([30.0, -1.0, -1.0, 1.0, 1.0])  # two cells wide and high
    dense[0, 5, :5] = torch.tensor([30.0, -0.25, -0.25, 0.25, 0.25])  # half a cell
    sizes = cell_sizes(dense, grid)
    assert torch.allclose(sizes[0, 0], -sizes[0, 5]) and torch.allclose(sizes[0, 0] - sizes[0, 5], torch.tensor(16.0).log())
    states, anchors = torch.randn(1, 2, 32), torch.full((1, 2), -1)
    assert head.relative.out_features == RELATIVE_FEATURES + 1
    assert head.relative_logits(states, anchors, grid, sizes).abs().max() == 0  # zero-initialised
    with torch.no_grad():
        head.relative.bias[RELATIVE_FEATURES] = -2.0  # "small"
    term = head.relative_logits(states, anchors, grid, sizes)[0]
    assert (term[:, 5] > 0).all() and (term[:, 0] < 0).all() and torch.equal(term[0], term[1])
    # trained end to end: the size column gets a gradient, and predict reads the sizes too
    collate = Collator(tokenizer, 32, 32, pointer_offset=model.pointer_offset)
    small, large = [2.0, 2.0, 10.0, 10.0], [30.0, 10.0, 58.0, 38.0]
    batch = collate([{"prompt": "box: the small block", "target": "", "pixel_values": model.preprocess(images[:1])[0],
                      "pointer_cells": pointer_cells([small], 60, 40, grid)}])
    out = model(**batch, dense_targets=dense_targets([_obj(small), _obj(large)], 60, 40, grid)[None])
    torch.nn.functional.cross_entropy(out.logits.transpose(1, 2), batch["labels"], ignore_index=-100).backward()
    assert head.relative.weight.grad[RELATIVE_FEATURES].abs().sum() > 0
    assert torch.isfinite(model(**batch).lm_loss)  # the validation loss: no dense targets, the sizes still read
    seen, relative = [], head.relative_logits
    head.relative_logits = lambda *args: seen.append(args[3]) or relative(*args)  # (states, anchors, grid, sizes)
    model.predict(images[:1], ["the small block"], mode="box")
    del head.relative_logits
    assert seen and all(sizes is not None and sizes.shape == (1, n) for sizes in seen)  # predict reads them too
    with pytest.raises(ConfigError, match="model.pointer.size_feature"):
        tiny_config(**POINTER, **{"pointer.size_feature": True})


def test_pointer_decoding_respects_max_targets(tiny_config, tokenizer, images):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"pointer.max_targets": 2}), tokenizer).eval()
    with torch.no_grad():  # make every pointer far likelier than any word, end-of-sequence included
        model.pointer_head.query.bias.fill_(5.0)
        model.pointer_head.key.bias.fill_(5.0)
    preds = model.predict(images, ["every yellow object"] * 3, mode="box", max_new_tokens=10)
    assert all(len(p.boxes) == 2 and len(p.scores) == 2 for p in preds)


def test_set_decoding_points_when_the_cells_together_beat_the_best_word(tiny_config, tokenizer, images):
    torch.manual_seed(0)
    greedy = GCMP.build(tiny_config(**POINTER), tokenizer).eval()
    with torch.no_grad():  # every word logit 0, every cell logit -1: each cell < a word, all cells > a word
        greedy.base_lm.lm_head.weight.zero_()
        head = greedy.pointer_head
        for layer in (head.query, head.key):
            layer.weight.zero_()
            layer.bias.fill_(1.0)
        head.query.bias.fill_(-(32**0.5) / 32)
    assert greedy.predict(images[:1], ["every object"], mode="box", max_new_tokens=12)[0].boxes == []
    greedy.config.pointer.set_decoding = True
    pred = greedy.predict(images[:1], ["every object"], mode="box", max_new_tokens=12)[0]
    assert len(pred.boxes) == greedy.config.pointer.max_targets



def test_set_more_goes_on_to_further_targets_only_after_the_first(tiny_config, tokenizer):
    """`model.pointer.set_more`: after an answer's first target, a pointer wins against a word that
    is likelier than the cells' total by less than 1 / set_more; before it, the plain rule."""
    model = GCMP.build(tiny_config(**{**POINTER, "pointer.set_decoding": True}), tokenizer).eval()
    offset, n = model.pointer_offset, model.vision.num_tokens
    probs = torch.zeros(2, offset + n)
    probs[:, model.base_lm.config.eos_token_id] = 0.6
    probs[:, offset + 3], probs[:, offset + 5] = 0.25, 0.15  # the cells together: 0.4
    pointed = torch.tensor([False, True])
    eos = model.base_lm.config.eos_token_id
    assert model._next_tokens(probs, pointed).tolist() == [eos, eos]  # set_more 1: 0.6 > 0.4
    model.config.pointer.set_more = 0.5
    assert model._next_tokens(probs, pointed).tolist() == [eos, offset + 3]  # 0.3 < 0.4 after a target
    model.config.pointer.set_more = 0.7
    assert model._next_tokens(probs, pointed).tolist() == [eos, eos]  # 0.42 > 0.4: stop
    with pytest.raises(ConfigError, match="model.pointer.set_more"):
        tiny_config(**{**POINTER, "pointer.set_more": 0.0})


def test_step_gate_scales_the_word_match_per_decoding_step(tiny_config, tokenizer):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"pointer.word_match": True, "pointer.step_gate": True}), tokenizer)
    head = model.pointer_head
    states, patches, bias = torch.randn(2, 3, 32), torch.randn(2, 5, 32), torch.randn(2, 1, 5)
    plain = head.logits(states, patches)
    gated = head.logits(states, patches, bias)
    assert torch.allclose(gated - plain, torch.sigmoid(torch.tensor(3.0)) * bias.expand(-1, 3, -1), atol=1e-5)
    with torch.no_grad():
        head.step_gate.weight[0, 0] = 50.0  # a gate that depends on the state: differs per step
    gates = (head.logits(states, patches, bias) - plain) / bias
    assert not torch.allclose(gates[:, 0], gates[:, 1])


def test_word_match_heads_each_gate_the_words_and_the_steps(tiny_config, tokenizer, images):
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"pointer.word_match": True, "pointer.step_gate": True,
                                                 "pointer.word_match_heads": 2}), tokenizer)
    head = model.pointer_head
    image, embeds, states = torch.randn(2, 5, 32), torch.randn(2, 4, 32), torch.randn(2, 4, 32)
    mask = torch.tensor([[1, 1, 1, 1], [1, 1, 0, 0]])
    bias = head.word_match(image, embeds, states, mask)
    assert bias.shape == (2, 2, 5) and not torch.allclose(bias[:, 0], bias[:, 1])
    with torch.no_grad():  # head 0 only: the sum over its gated words
        head.step_gate.weight.zero_()
        head.step_gate.bias.copy_(torch.tensor([20.0, -20.0]))
    dec = torch.randn(2, 3, 32)
    extra = head.logits(dec, image, bias) - head.logits(dec, image)
    assert torch.allclose(extra, bias[:, :1].expand(-1, 3, -1), atol=1e-4)
    # a padded prompt token adds nothing
    longer = head.word_match(image, embeds, states, torch.tensor([[1, 1, 1, 1], [1, 1, 1, 0]]))
    assert torch.allclose(longer[0], bias[0]) and not torch.allclose(longer[1], bias[1])


def test_pointer_config_is_validated(tiny_config):
    with pytest.raises(ConfigError, match="model.pointer.max_targets"):
        tiny_config(**POINTER, **{"pointer.max_targets": 0})
    with pytest.raises(ConfigError, match="model.pointer.step_gate"):
        tiny_config(**POINTER, **{"pointer.step_gate": True})
    with pytest.raises(ConfigError, match="model.pointer.word_match_heads"):
        tiny_config(**POINTER, **{"pointer.word_match": True, "pointer.word_match_heads": 2})
    with pytest.raises(ConfigError, match="model.pointer.refine_grow"):
        tiny_config(**POINTER, **{"pointer.refine_grow": True})
    with pytest.raises(ConfigError, match="model.pointer.refine_from_cell"):
        tiny_config(**POINTER, **{"pointer.refine_from_cell": True})


@pytest.mark.parametrize("grow, from_cell", [(False, False), (True, False), (False, True)])
def test_refine_grow_reaches_the_refiners_loss(tiny_config, tokenizer, images, grow, from_cell):
    """`model.pointer.refine_grow` and `refine_from_cell` are what the model's forward asks of `refine_loss`."""
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"pointer.refine": True, "pointer.refine_grow": grow,
                                                 "pointer.refine_from_cell": from_cell}), tokenizer)
    grid = model.vision.grid
    box = [20.0, 5.0, 44.0, 30.0]
    batch = Collator(tokenizer, 32, 32, pointer_offset=model.pointer_offset)(
        [{"prompt": "box: the red block", "target": "", "pointer_cells": pointer_cells([box], 60, 40, grid),
          "pixel_values": model.preprocess(images[:1])[0]}])
    asked = []
    real = model.pointer_head.refine_loss
    model.pointer_head.refine_loss = lambda *args: asked.append(args[4:]) or real(*args)
    out = model(**batch, dense_targets=dense_targets([_obj(box)], 60, 40, grid)[None])
    assert asked == [(grow, from_cell, False)] and "refine_loss" in out  # held_weight 1: no weights
    model.config.pointer.held_weight = 3.0
    model(**batch, dense_targets=dense_targets([_obj(box)], 60, 40, grid)[None])
    assert asked[-1] == (grow, from_cell, True)


def test_one_loading_entry_point_picks_the_class_from_the_config(tiny_config, tokenizer, tiny_model, tmp_path):
    from gcmp.errors import GcmpError
    from gcmp.model.pointer import PointerGCMP

    torch.manual_seed(0)
    pointer = GCMP.build(tiny_config(**POINTER), tokenizer)
    assert type(pointer) is PointerGCMP and type(tiny_model) is GCMP
    pointer.save_pretrained(tmp_path / "p")
    tiny_model.save_pretrained(tmp_path / "t")
    assert type(GCMP.from_pretrained(tmp_path / "p")) is PointerGCMP
    assert type(PointerGCMP.from_pretrained(tmp_path / "p")) is PointerGCMP
    assert type(GCMP.from_pretrained(tmp_path / "t")) is GCMP
    with pytest.raises(GcmpError, match="is a GCMP, not a PointerGCMP"):
        PointerGCMP.from_pretrained(tmp_path / "t")
    assert set(pointer.heads()) == {"pointer_head"} and tiny_model.heads() == {}


def test_the_models_loss_is_the_training_objective(tiny_config, tokenizer, images):
    """`.loss` is what the loop minimises: per-expression LM loss + aux.weight x aux_loss + pointer_loss."""
    from gcmp.model.aux_head import patch_labels
    from gcmp.model.gcmp import example_mean_loss

    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**POINTER, **{"aux.enabled": True, "aux.weight": 0.3, "aux.colors": ["red"],
                                                 "aux.shapes": ["block"]}), tokenizer)
    collate = Collator(tokenizer, 32, 32, pointer_offset=model.pointer_offset)
    pixels = model.preprocess(images[:2])
    batch = collate([{"prompt": "box: the red block", "target": "", "pointer_cells": [3], "pixel_values": pixels[0]},
                     {"prompt": "box: x", "target": BoxCodec.none_text, "pointer_cells": [], "pixel_values": pixels[1]}])
    objects = [{**_obj([1, 1, 20, 20]), "color": "red", "shape": "block"}]
    dense = torch.stack([dense_targets(objects, 60, 40, model.vision.grid)] * 2)
    aux = torch.stack([patch_labels(objects, 60, 40, model.vision.grid, ["red"], ["block"])] * 2)
    out = model(**batch, dense_targets=dense, aux_labels=aux)
    assert torch.equal(out.lm_loss, example_mean_loss(out.logits, batch["labels"]))
    assert torch.allclose(out.loss, out.lm_loss + 0.3 * out.aux_loss + out.pointer_loss)
    text = GCMP.build(tiny_config(), tokenizer)
    labels = tokenizer(["1,2,3,4", "none"], padding=True, return_tensors="pt")["input_ids"]
    enc = text.tokenize_prompts(["the red block", "x"], "box")
    plain = text(**enc, labels=labels.masked_fill(labels == tokenizer.pad_token_id, -100), pixel_values=pixels)
    assert torch.equal(plain.loss, plain.lm_loss)


CROPS = {**POINTER, "pointer.refine": True, "pointer.word_match": True, "pointer.crops": True,
         "pointer.crop_proposals": 3, "aux.enabled": True, "aux.tie_words": True, "aux.centre_cells": True,
         "aux.colors": ["red", "blue"], "aux.shapes": ["block"]}


def test_crops_name_their_objects_and_join_the_word_match_at_their_cells(tiny_config, tokenizer, images, tmp_path):
    """`model.pointer.crops`: proposals = object centre cells + the likeliest others; their crop term
    is zero at every other cell, `crop_loss` trains the refiner's CNN and the crop classes, and
    prediction adds the term (saved and loaded with the pointer head)."""
    from gcmp.model.aux_head import patch_labels

    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**CROPS), tokenizer)
    grid, n = model.vision.grid, model.vision.num_tokens
    collate = Collator(tokenizer, 32, 32, pointer_offset=model.pointer_offset)
    pixels = model.preprocess(images[:2])
    objects = [{**_obj([1, 1, 20, 20]), "color": "red", "shape": "block"},
               {**_obj([30, 10, 50, 30]), "color": "blue", "shape": "block"}]
    cells = pointer_cells([objects[0]["bbox"]], 60, 40, grid)
    batch = collate([{"prompt": "box: the red block", "target": "", "pointer_cells": cells, "pixel_values": pixels[0]},
                     {"prompt": "box: the blue block", "target": "",
                      "pointer_cells": pointer_cells([objects[1]["bbox"]], 60, 40, grid), "pixel_values": pixels[1]}])
    dense = torch.stack([dense_targets(objects, 60, 40, grid)] * 2)
    aux = torch.stack([patch_labels(objects, 60, 40, grid, ["red", "blue"], ["block"], centre_cells=True)] * 2)
    out = model(**batch, dense_targets=dense, aux_labels=aux)
    assert torch.isfinite(out.crop_loss) and out.crop_loss > 0
    w = model.config.aux.weight
    assert torch.allclose(out.loss, out.lm_loss + w * out.aux_loss + out.pointer_loss + out.refine_loss + out.crop_loss)
    out.loss.backward()
    head = model.pointer_head
    assert head.refiner.embedding[1].weight.grad.abs().sum() > 0 and head.crop_scale.grad != 0
    assert all(c.background.grad.abs().sum() > 0 for c in head.crop_classes)

    with torch.no_grad():  # the crop term lives at the proposal cells only: 2 centre cells + 3 likeliest
        out_dense = head.dense_outputs(torch.randn(2, n, model.lm.config.d_model))
        (image, cell, boxes), labels, extra = model._training_crops(out_dense, dense, aux)
        assert extra is None  # one copy per object by default
        centres = {(0, centre_cell(o["bbox"], 60, 40, grid)) for o in objects}
        assert centres <= set(zip(image.tolist(), cell.tolist())) and len(cell) == 2 * 2 + 2 * 3
        assert labels[:2].tolist() == [[1, 1], [2, 1]]  # the true centre cells name their objects
        embeds, mask = model.encoder_inputs(batch["input_ids"], batch["attention_mask"], pixels, None)
        enc, _ = model._encode(embeds, mask, batch["attention_mask"])
        bias, _ = model._crop_bias(pixels, (image, cell, boxes), None, embeds, enc, batch["attention_mask"],
                                   batch["input_ids"])
    proposed = torch.zeros(2, n, dtype=torch.bool)
    proposed[image, cell] = True
    assert bool((bias.abs().sum(1)[~proposed] == 0).all()) and bool((bias.abs().sum(1)[proposed] > 0).all())

    def pointer_bias(m, scale):  # the word-match terms prediction decodes with, at crop scale `scale`
        seen = []
        decode = m._decode_pointers
        m._decode_pointers = lambda enc, mask, bias, *rest: seen.append(bias) or decode(enc, mask, bias, *rest)
        with torch.no_grad():
            m.pointer_head.crop_scale.fill_(scale)
        m.predict(images[:1], ["the red block"], mode="box")
        del m._decode_pointers
        return seen[0]

    model.eval()
    plain, louder = pointer_bias(model, 0.0), pointer_bias(model, 40.0)
    cells = model._prediction_crops(model.preprocess(images[:1]), head.dense_outputs(
        model._dense_inputs(*_encoded(model, images[:1], "box: the red block"))).detach())[1]
    changed = (louder - plain).abs().sum(1)[0] > 0
    assert changed.nonzero().flatten().tolist() == sorted(cells.tolist())  # the 3 likeliest cells only
    model.save_pretrained(tmp_path / "m")
    assert torch.equal(pointer_bias(GCMP.from_pretrained(tmp_path / "m"), 40.0), louder)


def test_mention_matrix_marks_the_last_token_of_each_form_longest_first():
    from gcmp.model.pointer_head import mention_matrix

    ids = torch.tensor([[5, 7, 8, 9, 0], [7, 9, 3, 9, 8]])
    forms, classes = [[8], [7, 8], [9], [3]], [1, 2, 3, 3]  # [7, 8] says class 2, [8] alone class 1
    m = mention_matrix(ids, forms, classes, 4)
    assert m[0].nonzero().tolist() == [[2, 2], [3, 3]]  # the 8 inside "7 8" is not also class 1
    assert m[1].nonzero().tolist() == [[1, 3], [2, 3], [3, 3], [4, 1]]
    assert mention_matrix(ids[:, :1], forms, classes, 4).sum() == 0  # forms longer than the prompt


def test_crop_class_match_scores_the_named_classes_at_the_proposals(tiny_config, tokenizer, images):
    """`model.pointer.crop_class_match`: each colour or shape word the prompt says, in any of the
    templates' forms ("grey" for gray, "cubes" for block), adds its gated, scaled class log-odds at
    each proposal cell and nothing elsewhere; the crop classes get no gradient from it."""
    from gcmp.model.pointer_head import CLASS_MATCH_FLOOR

    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**CROPS, "aux.colors": ["red", "blue", "gray"], "pointer.crop_class_match": True}),
                       tokenizer)
    head, n = model.pointer_head, model.vision.num_tokens
    names = ["bg", "red", "blue", "gray", "bg", "block"]  # the mention columns: colours, then shapes
    prompts = model.tokenize_prompts(["the grey cubes left of the red block", "the blue thing"], "box")
    said = model.class_mentions(prompts["input_ids"])
    assert [[names[c] for _, c in said[b].nonzero().tolist()] for b in range(2)] == [
        ["gray", "block", "red", "block"], ["blue"]]
    assert tokenizer.convert_ids_to_tokens(prompts["input_ids"][0])[int(said[0, :, 3].nonzero())] == "y"  # grey's end

    pixels = model.preprocess(images[:2])
    with torch.no_grad():
        head.crop_scale.zero_()  # the cosine term off: what is left is the class term
        head.class_gate.weight.zero_()  # every word's gate sigmoid(0) = 0.5
        head.class_scale.copy_(torch.tensor([1.0, 3.0])[: len(head.class_scale)])
    embeds, mask = model.encoder_inputs(prompts["input_ids"], prompts["attention_mask"], pixels, None)
    enc, _ = model._encode(embeds, mask, prompts["attention_mask"])
    image, cell = torch.tensor([0, 0, 1]), torch.tensor([2, 5, 5])
    boxes = torch.tensor([[0.1, 0.1, 0.4, 0.5], [0.5, 0.2, 0.9, 0.8], [0.3, 0.3, 0.6, 0.6]])
    bias, z = model._crop_bias(pixels, (image, cell, boxes), None, embeds, enc, prompts["attention_mask"],
                               prompts["input_ids"])
    odds = head.class_log_odds(z)
    assert bool((odds >= -CLASS_MATCH_FLOOR).all())
    assert torch.allclose(odds[:, :4].exp().sum(1), torch.full((3,), 4.0))  # log p + log(4 colour classes)
    for b, named in [(0, [3, 5, 1, 5]), (1, [2])]:
        for k in (image == b).nonzero().flatten().tolist():
            want = 0.5 * odds[k, named].sum() * head.class_scale  # per head
            assert torch.allclose(bias[b, :, cell[k]], want, atol=1e-5)  # summation order
        others = torch.ones(n, dtype=torch.bool)
        others[cell[image == b]] = False
        assert bool((bias[b][:, others] == 0).all())
    bias.sum().backward()
    assert head.class_gate.bias.grad.abs().sum() > 0 and head.class_scale.grad.abs().sum() > 0
    assert all(p.grad is None for c in head.crop_classes for p in c.parameters())  # detached

    model.eval()
    assert len(model.predict(images[:1], ["the grey cubes"], mode="box")) == 1  # prediction says the classes too
    with pytest.raises(ConfigError, match="model.pointer.crop_class_match"):
        tiny_config(**{**POINTER, "pointer.crop_class_match": True})


def test_crop_fact_match_scores_the_shapes_a_knowledge_phrase_names(tiny_config, tokenizer, images, tmp_path):
    """`model.pointer.crop_fact_match`: a fact phrase of the templates ("something to write with", "is
    used for writing") names a column after the classes' whose log-odds are the log of the crop's
    summed probability of the shapes whose assets hold the fact (edible: apple and banana), plus the
    log of the shape class count; a checkpoint keeps it; it needs crop_class_match."""
    from gcmp.model.pointer_head import CLASS_MATCH_FLOOR

    shapes = ["apple", "banana", "block", "pencil"]
    config = tiny_config(**{**CROPS, "aux.shapes": shapes, "pointer.crop_class_match": True,
                            "pointer.crop_fact_match": True})
    torch.manual_seed(0)
    model = GCMP.build(config, tokenizer)
    head = model.pointer_head
    classes = 3 + 5  # colours red, blue + background; shapes + background
    # facts no shape here holds (can_cut, ...) get no column: edible, then for_writing (the templates' order)
    assert head.fact_groups == [[1, 2], [4]] and model._mention_columns == classes + 2
    prompts = model.tokenize_prompts(["something to write with", "the thing that is used for writing",
                                      "something edible", "the red pencil"], "box")
    said = model.class_mentions(prompts["input_ids"])
    ends = [said[b].nonzero().tolist() for b in range(4)]
    last = [int(prompts["attention_mask"][b].sum()) - 2 for b in range(4)]  # the token before </s>
    assert ends[0] == [[last[0], classes + 1]] and ends[1] == [[last[1], classes + 1]]
    assert ends[2] == [[last[2], classes]]
    assert [c for _, c in ends[3]] == [1, 3 + 4]  # red, pencil: words still name their classes alone

    pixels = model.preprocess(images[:1])
    z = head.refiner.embed(pixels, torch.zeros(2, dtype=torch.long), torch.tensor([[0.1, 0.1, 0.4, 0.5],
                                                                                 [0.5, 0.2, 0.9, 0.8]]))
    odds = head.class_log_odds(z)
    shape_log = head.crop_classes[1](z).log_softmax(-1)
    want_edible = (shape_log[:, [1, 2]].logsumexp(-1) + np.log(5)).clamp(min=-CLASS_MATCH_FLOOR)
    assert odds.shape == (2, classes + 2)
    assert torch.allclose(odds[:, classes], want_edible) and torch.allclose(odds[:, classes + 1], odds[:, 3 + 4])

    textured = GCMP.build(tiny_config(**{**CROPS, "aux.shapes": shapes, "aux.texture": True,
                                         "aux.textures": ["plain", "swirl"], "pointer.crop_class_match": True,
                                         "pointer.crop_fact_match": True}), tokenizer)
    after = classes + 3  # the texture classifier's columns come before the facts'
    assert textured._mention_columns == after + 2
    assert textured.class_mentions(prompts["input_ids"][:1])[0].nonzero().tolist() == [[last[0], after + 1]]
    assert textured.pointer_head.class_log_odds(textured.pointer_head.refiner.embed(
        pixels, torch.zeros(1, dtype=torch.long), torch.tensor([[0.1, 0.1, 0.4, 0.5]]))).shape == (1, after + 2)

    model.save_pretrained(tmp_path / "ckpt")
    loaded = GCMP.from_pretrained(tmp_path / "ckpt")
    assert loaded.pointer_head.fact_groups == head.fact_groups
    assert torch.equal(loaded.class_mentions(prompts["input_ids"]), said)
    with pytest.raises(ConfigError, match="model.pointer.crop_fact_match"):
        tiny_config(**{**CROPS, "pointer.crop_fact_match": True})


def test_class_boost_scales_the_class_term_at_prediction_only(tiny_config, tokenizer, images):
    """`model.pointer.class_boost`: in eval mode `crop_class_match`'s term is that many times what
    training adds; training is unchanged; it is a number >= 0 and needs crop_class_match."""
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**CROPS, "pointer.crop_class_match": True}), tokenizer)
    with torch.no_grad():
        model.pointer_head.crop_scale.zero_()  # the cosine term off: what is left is the class term
    prompts = model.tokenize_prompts(["the red block"], "box")
    pixels = model.preprocess(images[:1])
    crops = (torch.tensor([0, 0]), torch.tensor([2, 5]), torch.tensor([[0.1, 0.1, 0.4, 0.5], [0.5, 0.2, 0.9, 0.8]]))

    def class_term():
        embeds, mask = model.encoder_inputs(prompts["input_ids"], prompts["attention_mask"], pixels, None)
        enc, _ = model._encode(embeds, mask, prompts["attention_mask"])
        return model._crop_bias(pixels, crops, None, embeds, enc, prompts["attention_mask"], prompts["input_ids"])[0]

    model.config.pointer.class_boost = 3.0
    with torch.no_grad():
        model.train()
        trained = class_term()
        model.eval()
        boosted = class_term()
    assert trained.abs().sum() > 0 and torch.allclose(boosted, 3.0 * trained, atol=1e-6)
    for bad in ({**CROPS, "pointer.crop_class_match": True, "pointer.class_boost": -1.0},
                {**CROPS, "pointer.class_boost": 2.0}):
        with pytest.raises(ConfigError, match="model.pointer.class_boost"):
            tiny_config(**bad)


def test_crop_group_shares_one_crop_among_the_proposals_of_one_object(tiny_config, tokenizer, images, monkeypatch):
    """`model.pointer.crop_group`: a proposal whose box overlaps a likelier group leader's of its
    image by the IoU joins that group, and a group's proposals get the mean of its crop embeddings;
    prediction passes the groups and crop_group 0 does not; an IoU in [0, 1) with crops."""
    boxes = torch.tensor([[0.1, 0.1, 0.3, 0.3], [0.11, 0.1, 0.31, 0.3], [0.6, 0.6, 0.8, 0.8],
                          [0.1, 0.1, 0.3, 0.3], [0.1, 0.11, 0.3, 0.31], [0.13, 0.1, 0.33, 0.3]])
    image = torch.tensor([0, 0, 0, 1, 1, 0])
    assert proposal_groups(image, boxes, 0.7).tolist() == [0, 0, 2, 3, 3, 0]  # another image: its own group
    assert proposal_groups(image, boxes, 0.8).tolist() == [0, 0, 2, 3, 3, 5]  # IoU of the last with 0: 0.74
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**CROPS, "pointer.crop_group": 0.7}), tokenizer).eval()
    prompts = model.tokenize_prompts(["the red block"], "box")
    pixels = model.preprocess(images[:1])
    crops = (torch.zeros(3, dtype=torch.long), torch.tensor([2, 5, 9]), boxes[:3])
    with torch.no_grad():
        embeds, mask = model.encoder_inputs(prompts["input_ids"], prompts["attention_mask"], pixels, None)
        enc, _ = model._encode(embeds, mask, prompts["attention_mask"])
        args = (pixels, crops, None, embeds, enc, prompts["attention_mask"], prompts["input_ids"])
        _, alone = model._crop_bias(*args)
        _, grouped = model._crop_bias(*args, torch.tensor([0, 0, 2]))
    assert not torch.equal(alone[0], alone[1])
    assert torch.allclose(grouped[0], (alone[0] + alone[1]) / 2, atol=1e-6) and torch.equal(grouped[0], grouped[1])
    assert torch.equal(grouped[2], alone[2])
    seen = []
    match = model.pointer_head.crop_match
    monkeypatch.setattr(model.pointer_head, "crop_match", lambda *a: seen.append(a[-1]) or match(*a))
    model.predict(images[:1], ["the red block"], mode="box")
    model.config.pointer.crop_group = 0.0
    model.predict(images[:1], ["the red block"], mode="box")
    assert seen[0] is not None and len(seen[0]) == model.config.pointer.crop_proposals and seen[1] is None
    for bad in ({**CROPS, "pointer.crop_group": 1.0}, {**POINTER, "pointer.crop_group": 0.5}):
        with pytest.raises(ConfigError, match="model.pointer.crop_group"):
            tiny_config(**bad)


def test_crop_same_match_scores_agreement_with_the_anchors_crops(tiny_config, tokenizer, images, tmp_path):
    """`model.pointer.crop_same_match`: once an anchor with a crop was pointed at, each proposal cell
    gets the decoder-weighted log-probability that its crop's colour / shape / shape group agrees
    with the anchor's; nothing before the anchor or off the proposals; trained through the
    forward pass, used by prediction, saved and loaded."""
    from gcmp.model.aux_head import patch_labels
    from gcmp.model.pointer_head import CLASS_MATCH_FLOOR, SAME_GROUPS

    torch.manual_seed(0)
    config = tiny_config(**{**CROPS, "aux.colors": ["red", "blue"], "aux.shapes": ["block", "ball"],
                            "pointer.anchors": True, "pointer.crop_same_match": True})
    model = GCMP.build(config, tokenizer)
    head, n = model.pointer_head, model.vision.num_tokens  # 16 cells
    assert tuple(head.shape_groups.shape) == (3, SAME_GROUPS)  # background, block, ball
    colour = {"red": [0.0, 1.0, 0.0], "blue": [0.0, 0.0, 1.0]}
    shape = {"block": [0.0, 1.0, 0.0], "ball": [0.0, 0.0, 1.0]}
    probs = torch.zeros(1, n, 6)
    has = torch.zeros(1, n)
    for cell, (c, s) in {2: ("red", "block"), 5: ("red", "ball"), 9: ("blue", "block")}.items():
        probs[0, cell] = torch.tensor(colour[c] + shape[s])
        has[0, cell] = 1.0
    states = torch.randn(1, 3, model.lm.config.d_model)
    anchors = torch.tensor([[-1, 2, -1]])  # decoder input 1 points at the red block's cell as the anchor
    assert head.same_logits(states, anchors, probs, has).abs().max() == 0  # zero-initialised
    with torch.no_grad():
        head.same.bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))  # weight on "same colour"
    term = head.same_logits(states, anchors, probs, has)[0]
    assert term[0].abs().max() == 0  # no anchor yet
    same, other, floor = float(np.log(3)), max(float(np.log(1e-12) + np.log(3)), -CLASS_MATCH_FLOOR), -CLASS_MATCH_FLOOR
    for step in (1, 2):
        assert torch.allclose(term[step, [2, 5, 9]], torch.tensor([same, same, floor])) and other == floor
        assert (term[step][has[0] == 0] == 0).all()  # off the proposals
    with torch.no_grad():
        head.same.bias.copy_(torch.tensor([0.0, 1.0, 0.0, 0.0]))  # "same shape": the blue block, not the red ball
        assert torch.allclose(head.same_logits(states, anchors, probs, has)[0, 2, [5, 9]], torch.tensor([floor, same]))
    assert torch.allclose(head.same_logits(states[:, -1:], anchors, probs, has)[0, 0],
                          head.same_logits(states, anchors, probs, has)[0, 2])  # decoding: the last step alone
    assert head.same_logits(states, torch.tensor([[-1, 3, -1]]), probs, has).abs().max() == 0  # anchor without a crop

    grid = model.vision.grid
    collate = Collator(tokenizer, 32, 32, pointer_offset=model.pointer_offset, anchor_offset=model.anchor_offset)
    pixels = model.preprocess(images[:1])
    objects = [{**_obj([1, 1, 20, 20]), "color": "red", "shape": "block"},
               {**_obj([30, 10, 50, 30]), "color": "red", "shape": "ball"}]
    batch = collate([{"prompt": "box: all things with the same colour as the block", "target": "",
                      "pointer_cells": pointer_cells([objects[1]["bbox"]], 60, 40, grid), "pixel_values": pixels[0],
                      "anchor_cells": pointer_cells([objects[0]["bbox"]], 60, 40, grid)}])
    dense = dense_targets(objects, 60, 40, grid)[None]
    aux = patch_labels(objects, 60, 40, grid, ["red", "blue"], ["block", "ball"], centre_cells=True)[None]
    with torch.no_grad():
        head.same.bias.zero_()
    out = model(**batch, dense_targets=dense, aux_labels=aux)
    out.loss.backward()
    assert head.same.bias.grad.abs().sum() > 0 and not head.shape_groups.grad.any()  # the group term has weight 0
    with torch.no_grad():
        head.same.bias.copy_(torch.tensor([0.0, 0.0, 5.0, 0.0]))
    model.zero_grad()
    model(**batch, dense_targets=dense, aux_labels=aux).loss.backward()
    assert head.shape_groups.grad.abs().sum() > 0  # the groups learn through the term

    model.eval()
    seen = []
    decode = model._decode_pointers
    model._decode_pointers = lambda *args: seen.append(args[4]) or decode(*args)  # (enc, mask, bias, limit, same, ...)
    first = model.predict(images[:1], ["all things with the same colour as the block"], mode="box")[0]
    del model._decode_pointers
    probs_b, has_b = seen[0]
    assert tuple(probs_b.shape) == (1, n, 6) and int(has_b.sum()) == model.config.pointer.crop_proposals
    model.save_pretrained(tmp_path / "m")
    again = GCMP.from_pretrained(tmp_path / "m").predict(images[:1], ["all things with the same colour as the block"],
                                                         mode="box")[0]
    assert (again.boxes, again.scores) == (first.boxes, first.scores)
    with pytest.raises(ConfigError, match="model.pointer.crop_same_match"):
        tiny_config(**{**CROPS, "pointer.crop_same_match": True})  # no anchors


def test_crop_jitters_add_copies_of_the_true_boxes_to_the_crop_loss_only(tiny_config, tokenizer, images):
    """`model.pointer.crop_jitters`: J - 1 more jittered copies of each object's true box, labelled as
    its centre cell, train the crop classes; the word match keeps one crop per proposal cell."""
    from gcmp.model.aux_head import patch_labels
    from gcmp.model.pointer_head import BOX

    grid_objects = [{**_obj([1, 1, 20, 20]), "color": "red", "shape": "block"},
                    {**_obj([30, 10, 50, 30]), "color": "blue", "shape": "block"}]
    losses, biases = {}, {}
    for jitters in (1, 3):
        torch.manual_seed(0)
        model = GCMP.build(tiny_config(**{**CROPS, "pointer.crop_jitters": jitters}), tokenizer)
        grid, n = model.vision.grid, model.vision.num_tokens
        dense = torch.stack([dense_targets(grid_objects, 60, 40, grid)] * 2)
        aux = torch.stack([patch_labels(grid_objects, 60, 40, grid, ["red", "blue"], ["block"], centre_cells=True)] * 2)
        torch.manual_seed(1)
        out_dense = model.pointer_head.dense_outputs(torch.randn(2, n, model.lm.config.d_model)).detach()
        torch.manual_seed(2)
        (image, cell, boxes), labels, extra = model._training_crops(out_dense, dense, aux)
        biases[jitters] = (image, cell, boxes)
        if jitters == 3:
            extra_image, extra_boxes, extra_labels = extra
            assert extra_image.tolist() == [0, 0, 1, 1] * 2  # two more copies of the 4 true boxes
            assert extra_labels.tolist() == [[1, 1], [2, 1]] * 4
            truth = torch.tensor([o["bbox"] for o in grid_objects]) / torch.tensor([60.0, 40.0, 60.0, 40.0])
            centres = (extra_boxes[:, :2] + extra_boxes[:, 2:]) / 2
            assert ((centres - ((truth[:, :2] + truth[:, 2:]) / 2).repeat(4, 1)).abs() < 0.2).all()
            assert not torch.equal(extra_boxes[:4], extra_boxes[4:])  # each copy jittered on its own
        collate = Collator(tokenizer, 32, 32, pointer_offset=model.pointer_offset)
        pixels = model.preprocess(images[:2])
        batch = collate([{"prompt": "box: the red block", "target": "", "pixel_values": pixels[0],
                          "pointer_cells": pointer_cells([grid_objects[0]["bbox"]], 60, 40, grid)}] * 2)
        torch.manual_seed(3)
        losses[jitters] = model(**batch, dense_targets=dense, aux_labels=aux).crop_loss
    assert dense[0, :, BOX].abs().sum() > 0
    assert torch.equal(biases[1][1], biases[3][1])  # the same proposal cells for the word match
    assert not torch.equal(losses[1], losses[3])  # the copies are in the crop loss


def test_crop_jitters_must_be_positive(tiny_config):
    with pytest.raises(ConfigError, match="model.pointer.crop_jitters"):
        tiny_config(**{**CROPS, "pointer.crop_jitters": 0})


def test_crop_image_size_gives_the_refiner_the_larger_image_and_the_encoder_its_own(tiny_config, tokenizer, images,
                                                                                   tmp_path):
    """`model.pointer.crop_image_size`: `preprocess` gives pixels at that side, the encoder reads
    them downsampled to its input (the same tokens as from pixels made at that size and
    downsampled), the refiner crops the large ones; predict and a saved copy answer the same."""
    import torch.nn.functional as F

    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**CROPS, "pointer.crop_image_size": 96}), tokenizer).eval()
    small = model.vision.image_size
    pixels = model.preprocess(images[:2])
    assert tuple(pixels.shape[-2:]) == model.pixel_size == (96, 96) != tuple(small)
    with torch.no_grad():
        down = F.interpolate(pixels, size=small, mode="bilinear", antialias=True, align_corners=False)
        assert torch.equal(model.encode_images(pixels), model.vision(down))
        boxes = torch.tensor([[0.1, 0.1, 0.5, 0.6]])
        sharp = model.pointer_head.refiner.embed(pixels[:1], torch.tensor([0]), boxes)
        blurred = model.pointer_head.refiner.embed(F.interpolate(down[:1], size=(96, 96), mode="bilinear"),
                                                   torch.tensor([0]), boxes)
    assert not torch.equal(sharp, blurred)  # the crops see the 96 px detail
    first = model.predict(images[:1], ["the red block"], mode="box")[0]
    assert all(0 <= v <= 60 for b in first.boxes for v in b)
    model.save_pretrained(tmp_path / "m")
    again = GCMP.from_pretrained(tmp_path / "m").predict(images[:1], ["the red block"], mode="box")[0]
    assert (again.boxes, again.scores) == (first.boxes, first.scores)
    plain = GCMP.build(tiny_config(**CROPS), tokenizer)
    assert plain.pixel_size == tuple(small) and tuple(plain.preprocess(images[:1]).shape[-2:]) == tuple(small)
    with pytest.raises(ConfigError, match="model.pointer.crop_image_size"):
        tiny_config(**{**POINTER, "pointer.crop_image_size": 96})  # nothing reads the larger image


def test_pointer_readout_names_the_cell_by_the_aux_head_and_the_box_by_the_crops(tiny_config, tokenizer, images):
    """`pointer_readout`'s classes (read by `gcmp-eval stages`): the aux head's at the cell asked and
    the crops' of the pixel box asked, as those heads compute them."""
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**CROPS), tokenizer).eval()
    pixel_boxes = [[5.0, 4.0, 30.0, 28.0], [20.0, 10.0, 58.0, 38.0]]
    got = model.pointer_readout(images[:2], ["the red block", "the blue block"], [3, 12], pixel_boxes)
    pixels = model.preprocess(images[:2])
    with torch.no_grad():
        z = model.pointer_head.refiner.embed(pixels, torch.arange(2), torch.tensor(pixel_boxes) / torch.tensor([60.0, 40.0] * 2))
        crop = [[int(head(z)[i].argmax()) for head in model.pointer_head.crop_classes] for i in range(2)]
        enc = model.tokenize_prompts(["the red block", "the blue block"], "box")
        embeds, _ = model.encoder_inputs(enc["input_ids"], enc["attention_mask"], pixels, None)
        tokens = embeds[torch.arange(2), torch.tensor([3, 12])].float()
        aux = [[int(model.aux_head.color(tokens)[i].argmax()), int(model.aux_head.shape(tokens)[i].argmax())]
               for i in range(2)]
    assert [g["crop"] for g in got] == crop and [g["aux"] for g in got] == aux
    moved = model.pointer_readout(images[:2], ["the red block", "the blue block"], [3, 12],
                                  [[0.0, 0.0, 8.0, 8.0], [40.0, 20.0, 60.0, 40.0]])
    with torch.no_grad():
        z2 = model.pointer_head.refiner.embed(pixels, torch.arange(2), torch.tensor([[0.0, 0.0, 8 / 60, 0.2], [40 / 60, 0.5, 1.0, 1.0]]))
    assert not torch.equal(z, z2) and [g["aux"] for g in moved] == aux  # the crop follows the box, the aux the cell
    plain = GCMP.build(tiny_config(**POINTER), tokenizer)
    assert [(g["aux"], g["crop"]) for g in plain.pointer_readout(images[:1], ["x"], [0], [[0.0, 0.0, 9.0, 9.0]])] == \
        [(None, None)]
    assert model.pointer_readout(images[:1], ["the red block"], [3])[0]["crop"] is None  # no boxes asked


def _encoded(model, images, prompt):
    """(encoder outputs, input embeddings) of one prompt per image."""
    enc = model.tokenize_prompts([prompt.split(": ", 1)[1]] * len(images), prompt.split(":")[0])
    with torch.no_grad():
        embeds, mask = model.encoder_inputs(enc["input_ids"], enc["attention_mask"], model.preprocess(images), None)
        return model._encode(embeds, mask, enc["attention_mask"])[0], embeds


def test_refine_passes_run_the_refiner_again_on_its_own_boxes(tiny_config, tokenizer, images):
    """`model.pointer.refine_passes`: at prediction each pass refines the boxes of the pass before."""
    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**POINTER, "pointer.refine": True}), tokenizer).eval()
    head = model.pointer_head
    with torch.no_grad():
        head.refiner.fc[-1].weight.normal_(0, 0.05)  # not the identity it starts as
    pixels = model.preprocess(images[:2])
    dense = head.dense_outputs(_encoded(model, images[:2], "box: the red block")[0]).detach()
    cells = [[3, 9], [5]]
    with torch.no_grad():
        once = model._read_boxes(pixels, dense, cells)
        model.config.pointer.refine_passes = 2
        twice = model._read_boxes(pixels, dense, cells)
        again = head.refine_boxes(pixels, torch.tensor([0, 0, 1]), torch.tensor([b for r in once for b in r[0]]),
                                  torch.tensor([p for r in once for p in r[1]]))
    assert [b for r in twice for b in r[0]] == again[0].tolist() != [b for r in once for b in r[0]]
    assert [p for r in twice for p in r[1]] == again[1].tolist()
    with pytest.raises(ConfigError, match="model.pointer.refine_passes"):
        tiny_config(**{**POINTER, "pointer.refine_passes": 0})


def test_refine_from_cell_starts_the_first_pass_at_the_pointed_cells_centre(tiny_config, tokenizer, images):
    """`model.pointer.refine_from_cell`: at prediction the refiner's first pass starts from the dense
    head's box moved onto the centre of the cell it was read at; later passes from the pass before."""
    from gcmp.model.pointer_head import cell_boxes, centred_on_cells

    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**POINTER, "pointer.refine": True, "pointer.refine_passes": 2}),
                       tokenizer).eval()
    head = model.pointer_head
    with torch.no_grad():
        head.refiner.fc[-1].weight.normal_(0, 0.05)
    pixels = model.preprocess(images[:2])
    dense = head.dense_outputs(_encoded(model, images[:2], "box: the red block")[0]).detach()
    cells, grid = [[3, 9], [5]], model.vision.grid
    flat = torch.tensor([3, 9, 5])
    coarse = cell_boxes(dense[[0, 0, 1], flat, 1:7], flat, 1.0, 1.0, grid)
    with torch.no_grad():
        plain = model._read_boxes(pixels, dense, cells)
        model.config.pointer.refine_from_cell = True
        moved = model._read_boxes(pixels, dense, cells)
        start = centred_on_cells(coarse[:, :4], flat, grid)
        b, p = start, coarse[:, 4:]
        for _ in range(2):
            b, p = head.refine_boxes(pixels, torch.tensor([0, 0, 1]), b, p)
    assert [x for r in moved for x in r[0]] == b.tolist() != [x for r in plain for x in r[0]]
    gh, gw = grid
    centres = start.view(-1, 2, 2).mean(1)  # tolerance below: float32 rounding of corners moved and averaged
    assert torch.allclose(centres, torch.tensor([[(c % gw + 0.5) / gw, (c // gw + 0.5) / gh] for c in [3, 9, 5]]),
                          atol=1e-6)
    assert torch.allclose(start[:, 2:] - start[:, :2], coarse[:, 2:4] - coarse[:, :2], atol=1e-6)  # sizes kept


def test_crops_config_needs_the_refiner_word_match_and_the_aux_classes(tiny_config):
    with pytest.raises(ConfigError, match="model.pointer.crops"):
        tiny_config(**{**CROPS, "pointer.refine": False})
    with pytest.raises(ConfigError, match="model.pointer.crops"):
        tiny_config(**{**CROPS, "aux.centre_cells": False})
    with pytest.raises(ConfigError, match="model.pointer.crop_proposals"):
        tiny_config(**{**CROPS, "pointer.crop_proposals": 0})


def test_crop_nms_gives_the_proposals_to_separate_objects(tiny_config, tokenizer, images):
    """`model.pointer.crop_nms`: of cells whose coarse boxes overlap a likelier one's by more than the
    IoU, only the likeliest gets a crop; the next likeliest separate cells fill the proposals."""
    model = GCMP.build(tiny_config(**{**CROPS, "pointer.crop_proposals": 3}), tokenizer).eval()
    grid, n = model.vision.grid, model.vision.num_tokens
    dense = torch.zeros(1, n, 7)
    dense[0, :, 0] = -torch.arange(n, dtype=torch.float)  # cell 0 likeliest, then 1, 2, ...
    dense[0, :, 1:5] = torch.tensor([-0.4, -0.4, 0.4, 0.4])  # a small box around each cell's centre
    dense[0, 1, 1:5] = torch.tensor([-1.4, -0.4, -0.6, 0.4])  # cell 1's box is cell 0's object
    pixels = model.preprocess(images[:1])
    assert model._prediction_crops(pixels, dense)[1].tolist() == [0, 1, 2]  # off: the likeliest cells
    model.config.pointer.crop_nms = 0.5
    assert model._prediction_crops(pixels, dense)[1].tolist() == [0, 2, 3]
    dense[0, 1, 1:5] = torch.tensor([-1.0, -0.4, -0.2, 0.4])  # half on cell 0's box: IoU 1/3, kept
    assert model._prediction_crops(pixels, dense)[1].tolist() == [0, 1, 2]
    # an image whose cells all read one box keeps one proposal; its batch neighbour keeps its three
    centres = cell_boxes(torch.zeros(n, 6), torch.arange(n), 1.0, 1.0, grid)[:, :4]  # (cx, cy, cx, cy) per cell
    per_cell = torch.tensor([grid[1], grid[0]] * 2, dtype=torch.float)  # normalised units -> cell units
    alike = dense.clone()
    alike[0, :, 1:5] = centres[0] - centres + torch.tensor([-0.4, -0.4, 0.4, 0.4]) / per_cell  # cell 0's box
    alike[0, :, 1:5] *= per_cell
    image, cell, boxes = model._prediction_crops(model.preprocess(images[:2]), torch.cat([alike, dense]))
    assert image.tolist() == [0, 1, 1, 1] and cell.tolist() == [0, 0, 1, 2] and boxes.shape == (4, 4)
    with pytest.raises(ConfigError, match="model.pointer.crop_nms"):
        tiny_config(**{**CROPS, "pointer.crop_nms": 1.0})


def test_inner_proposals_give_a_large_box_a_second_crop_at_its_centre(tiny_config, tokenizer, images, monkeypatch):
    """`model.pointer.inner_proposals`: a proposal box at least that many cells wide and tall gets a
    box `INNER_SIDE` cells square on its centre, refined once, at the cell of that centre (one per
    image and cell, the likelier proposal's); where a prompt's inner crop terms beat the main ones,
    the pointer sees the inner terms and an answer pointing at that cell gets the inner box; a side
    no box reaches predicts as off."""
    from gcmp.model.pointer import INNER_SIDE

    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**CROPS, "pointer.inner_proposals": 1.5, "pointer.refine_passes": 3}),
                       tokenizer).eval()
    head, (rows, cols) = model.pointer_head, model.vision.grid
    with torch.no_grad():
        head.refiner.fc[-1].weight.normal_(0, 0.05)  # not the identity it starts as
    pixels = model.preprocess(images[:2])
    wide, tall = 2.0 / cols, 2.0 / rows  # normalised sides of 2 cells
    boxes = torch.tensor([[0.01, 0.01, wide + 0.01, tall + 0.01], [0.0, 0.0, wide + 0.03, tall + 0.03],  # one centre cell
                          [0.5, 0.5, 0.5 + 0.5 / cols, 0.5 + tall], [0.51, 0.51, 0.51 + wide, 0.51 + tall]])
    crops = (torch.tensor([0, 0, 0, 1]), torch.tensor([0, 1, 2, 3]), boxes)
    with torch.no_grad():
        (image, cell, inner), holder = model._inner_crops(pixels, crops)
        centres = torch.stack([(boxes[0, :2] + boxes[0, 2:]) / 2, (boxes[3, :2] + boxes[3, 2:]) / 2])
        at = [int(y * rows) * cols + int(x * cols) for x, y in centres.tolist()]
        assert image.tolist() == [0, 1] and cell.tolist() == at  # the thin box gets none, the second shares a cell
        assert holder.tolist() == [0, 3]
        half = torch.tensor([INNER_SIDE / cols, INNER_SIDE / rows]) / 2
        once, _ = head.refine_boxes(pixels, image, torch.cat([centres - half, centres + half], 1), centres)
        assert inner.tolist() == once.tolist()
        assert model._inner_crops(pixels, (crops[0][2:3], crops[1][2:3], boxes[2:3])) is None
    # Two images, three container-sized proposals each (centre cells 5, 7, 13 of the 4 x 4 grid, which
    # are also their own cells). Crop shapes are what a crop's embedding says in its column 0 (0:
    # background, 1: block, 2: bowl); every holder is a bowl. Image 0's inner crops: a block (terms
    # 1e3, against 500 for the cell's own crop), a bowl like its holder (5e3) and background (4e3):
    # only the block counts. Image 1's: a block at cell 5 (1e3) where the cell's own crop scores 2e3:
    # the cell's own crop wins.
    model = GCMP.build(tiny_config(**{**CROPS, "aux.shapes": ["block", "bowl"], "pointer.inner_proposals": 1.5,
                                      "pointer.refine_passes": 3, "pointer.max_targets": 1}), tokenizer).eval()
    head = model.pointer_head
    assert model.vision.grid == (4, 4)
    with torch.no_grad():
        head.refiner.fc[-1].weight.normal_(0, 0.05)
    big = torch.tensor([[0.01, 0.01, 0.51, 0.51], [0.51, 0.01, 1.0, 0.51], [0.01, 0.51, 0.51, 1.0]])
    main = (torch.tensor([0, 0, 0, 1, 1, 1]), torch.tensor([5, 7, 13] * 2), torch.cat([big, big]))
    monkeypatch.setattr(model, "_prediction_crops",  # the proposals of the images predicted
                        lambda pixel_values, dense: tuple(t[main[0] < len(pixel_values)] for t in main))
    real_bias, real_inner, made = model._crop_bias, model._inner_crops, []
    monkeypatch.setattr(model, "_inner_crops", lambda *a: made.append(real_inner(*a)) or made[-1])
    monkeypatch.setattr(head.crop_classes[1], "forward",
                        lambda z: -(torch.arange(3, dtype=z.dtype)[None] - z[:, :1]).abs())
    terms = {"main": {(0, 5): 500.0, (1, 5): 2e3}, "inner": {(0, 5): 1e3, (0, 7): 5e3, (0, 13): 4e3, (1, 5): 1e3}}
    shapes = {"main": {}, "inner": {(0, 5): 1.0, (0, 7): 2.0, (0, 13): 0.0, (1, 5): 1.0, (1, 7): 1.0, (1, 13): 1.0}}

    def biased(pixel_values, crops, *args):
        bias, z = real_bias(pixel_values, crops, *args)
        kind = "inner" if made and made[-1] is not None and crops is made[-1][0] else "main"
        bias, z = torch.zeros_like(bias), z.clone()
        for k, key in enumerate(zip(crops[0].tolist(), crops[1].tolist())):
            z[k, 0] = shapes[kind].get(key, 2.0)  # a main crop: a bowl
            bias[key[0], :, key[1]] = terms[kind].get(key, 0.0) / bias.shape[1]
        return bias, z

    monkeypatch.setattr(model, "_crop_bias", biased)
    two = images[:2]
    preds = model.predict(two, ["the red block"] * 2, mode="box")
    (image, cell, inner), holder = made[-1]
    assert list(zip(image.tolist(), cell.tolist())) == [(0, 5), (0, 7), (0, 13), (1, 5), (1, 7), (1, 13)]
    assert holder.tolist() == [0, 1, 2, 3, 4, 5]
    h, w = two[0].shape[:2]
    scale = [w, h, w, h]
    assert preds[0].boxes[0] == [v * s for v, s in zip(inner[0].tolist(), scale)]  # image 0's block, inside
    with torch.no_grad():
        dense = head.dense_outputs(_encoded(model, two, "box: the red block")[0]).detach()
        own = model._read_boxes(model.preprocess(two), dense, [[5]] * 2)
    assert preds[1].boxes[0] == [v * s for v, s in zip(own[1][0][0], scale)]  # image 1: the cell's own crop
    point = model.predict(two[:1], ["the red block"], mode="point")[0].points[0]
    (_, _, inner), _ = made[-1]
    assert point == [(inner[0, 0].item() + inner[0, 2].item()) / 2 * w, (inner[0, 1].item() + inner[0, 3].item()) / 2 * h]
    readout = model.pointer_readout(two[:1], ["the red block"], [5])[0]
    (_, _, inner), _ = made[-1]
    assert readout["pointed"][0] == 5
    assert readout["boxes"][0] == readout["box_at_cell"] == [v * s for v, s in zip(inner[0].tolist(), scale)]
    model.config.pointer.inner_proposals = 0.0  # off: the cell's own box
    with torch.no_grad():
        dense = head.dense_outputs(_encoded(model, two[:1], "box: the red block")[0]).detach()
        own = model._read_boxes(model.preprocess(two[:1]), dense, [[5]])
    assert model.predict(two[:1], ["the red block"], mode="box")[0].boxes[0] == \
        [v * s for v, s in zip(own[0][0][0], scale)]
    monkeypatch.setattr(model, "_crop_bias", real_bias)
    model.config.pointer.inner_proposals = 100.0  # no box is that large
    reached = model.predict(images[:1], ["the red block"], mode="box")[0]
    model.config.pointer.inner_proposals = 0.0
    assert reached == model.predict(images[:1], ["the red block"], mode="box")[0]
    for bad in ({**CROPS, "pointer.inner_proposals": -1.0}, {**POINTER, "pointer.inner_proposals": 1.5}):
        with pytest.raises(ConfigError, match="model.pointer.inner_proposals"):
            tiny_config(**bad)
