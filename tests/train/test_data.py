"""Pairs, the box/point mix, transforms, collation and the per-process data order."""

from __future__ import annotations

import numpy as np
import torch

from gcmp.data_gen.reader import iter_refs
from gcmp.model.box_codec import BoxCodec
from gcmp.model.tokenizer import build_tokenizer
from gcmp.train.data import Collator, PairDataset, insert_noise_word, load_pairs, mirror_pair, pair_mode
from gcmp.model.gcmp import example_mean_loss
from gcmp.train.loop import epoch_indices


def _preprocess(images):
    # what GCMP.preprocess does for a 32x24 encoder input, without a model
    return torch.stack([torch.from_numpy(np.asarray(im.resize((32, 24)), np.float32)).permute(2, 0, 1) for im in images])


def test_pairs_are_every_expression(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train")
    refs = list(iter_refs(data_dir, "train"))
    assert [(p.scene_id, p.expression_index, p.text) for p in pairs] == [(r.scene_id, r.expression_index, r.text) for r in refs]
    assert all(ds[p.row]["scene_id"] == p.scene_id for p in pairs)
    assert len(load_pairs(str(data_dir), "train", limit=5)[1]) == 5
    # two integers per pair in memory; text straight from the Arrow column, subsets by index
    assert pairs.texts() == [p.text for p in pairs] and list(pairs.rows) == [p.row for p in pairs]
    subset = pairs[[4, 0, 7]]
    assert list(subset) == [pairs[4], pairs[0], pairs[7]] and subset.texts() == [pairs[i].text for i in (4, 0, 7)]


def test_box_point_mix_is_deterministic_and_follows_the_ratio():
    modes = [pair_mode(0, 0, i, 0.3) for i in range(2000)]
    assert modes == [pair_mode(0, 0, i, 0.3) for i in range(2000)]
    assert abs(modes.count("point") / 2000 - 0.3) < 0.05
    assert modes != [pair_mode(0, 1, i, 0.3) for i in range(2000)]  # redrawn each epoch
    assert all(pair_mode(0, 0, i, 0.0) == "box" for i in range(100))


def test_items_resize_the_image_and_keep_image_relative_targets(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train")
    data = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.5)
    for i in range(6):
        item, pair = data[i], pairs[i]
        assert item["pixel_values"].shape == (3, 24, 32)
        mode = item["prompt"].split(":")[0]
        assert item["prompt"] == BoxCodec.prompt(pair.text, mode)
        want = pair.boxes if mode == "box" else pair.points
        # the grid text maps back to the original pixels, whatever size the encoder sees
        got = BoxCodec.decode(item["target"], pair.width, pair.height, mode)
        assert len(got) == len(set(BoxCodec.to_grid(want, pair.width, pair.height, mode)))
        for g, w in zip(got, sorted(want)):
            assert np.allclose(g, w, atol=max(pair.width, pair.height) / 999)


def test_collate_pads_labels_with_ignore_index(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train")
    tok = build_tokenizer(p.text for p in pairs)
    data = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.5)
    batch = Collator(tok, 32, 64)([data[i] for i in range(4)])
    assert batch["pixel_values"].shape == (4, 3, 24, 32)
    lengths = (batch["labels"] != -100).sum(1)
    for row, n in zip(batch["labels"], lengths):
        assert row[n - 1] == tok.eos_token_id and (row[n:] == -100).all()


def test_epoch_indices_split_each_global_batch_across_processes():
    one = epoch_indices(100, seed=3, epoch=1, per_epoch=96, rank=0, world=1, batch_size=8)
    two = [epoch_indices(100, seed=3, epoch=1, per_epoch=96, rank=r, world=2, batch_size=4) for r in range(2)]
    assert len(one) == 96 and len(set(one)) == 96
    for k in range(12):  # micro-batch k of one process of 8 == the two processes' micro-batches k of 4
        assert sorted(one[8 * k : 8 * k + 8]) == sorted(two[0][4 * k : 4 * k + 4] + two[1][4 * k : 4 * k + 4])


def test_example_mean_loss_weighs_examples_equally():
    logits = torch.randn(2, 3, 5)
    labels = torch.tensor([[1, 2, 3], [4, -100, -100]])
    full = example_mean_loss(logits, labels)
    halves = (example_mean_loss(logits[:1], labels[:1]) + example_mean_loss(logits[1:], labels[1:])) / 2
    assert torch.allclose(full, halves)


def test_epoch_indices_group_pairs_of_one_scene():
    rows = [i // 8 for i in range(80)]  # 10 scenes x 8 pairs
    order = epoch_indices(80, seed=1, epoch=0, per_epoch=80, rank=0, world=1, batch_size=16,
                          rows=rows, pairs_per_image=4)
    assert sorted(order) == list(range(80))  # every pair once
    groups = [order[i : i + 4] for i in range(0, 80, 4)]
    assert all(len({rows[i] for i in g}) == 1 for g in groups)  # runs of 4 pairs share a scene
    assert order != epoch_indices(80, seed=1, epoch=1, per_epoch=80, rank=0, world=1, batch_size=16,
                                  rows=rows, pairs_per_image=4)
    plain = epoch_indices(80, seed=1, epoch=0, per_epoch=80, rank=0, world=1, batch_size=16)
    assert sum(len({rows[i] for i in plain[k : k + 4]}) == 1 for k in range(0, 80, 4)) < 5


def test_collator_shares_the_image_of_pairs_from_one_scene(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train")
    tok = build_tokenizer(p.text for p in pairs)
    data = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0)
    same = [i for i, p in enumerate(pairs) if p.row == pairs[0].row][:2]
    other = next(i for i, p in enumerate(pairs) if p.row != pairs[0].row)
    items = [data[same[0]], data[other], data[same[1]]]
    batch = Collator(tok, 32, 64, share_images=True)(items)
    assert batch["pixel_values"].shape[0] == 2 and batch["image_index"].tolist() == [0, 1, 0]
    assert torch.equal(batch["pixel_values"][1], items[1]["pixel_values"])


def test_mirroring_a_scene_matches_the_labels_of_the_mirrored_objects():
    from gcmp.model.aux_head import mirror_cells, patch_labels
    from gcmp.model.pointer_head import dense_targets, mirror_dense
    from gcmp.train.data import Pair, mirror_text

    assert mirror_text("the leftmost block left of the right cup, not bright") == \
        "the rightmost block right of the left cup, not bright"
    w, h, grid = 64, 32, (2, 4)
    objects = [{"color": "red", "shape": "block", "bbox": [3, 2, 21, 13], "point": [9, 7]},
               {"color": "blue", "shape": "ball", "bbox": [30, 10, 61, 30], "point": [50, 20]}]
    mirrored = [{**o, "bbox": [w - o["bbox"][2], o["bbox"][1], w - o["bbox"][0], o["bbox"][3]],
                 "point": [w - o["point"][0], o["point"][1]]} for o in objects]
    assert torch.allclose(mirror_dense(dense_targets(objects, w, h, grid), grid), dense_targets(mirrored, w, h, grid))
    labels = patch_labels(objects, w, h, grid, ["red", "blue"], ["block", "ball"])
    assert torch.equal(mirror_cells(labels, grid), patch_labels(mirrored, w, h, grid, ["red", "blue"], ["block", "ball"]))
    pair = Pair(0, "s", 0, "the block left of the ball", ((3.0, 2.0, 21.0, 13.0),), ((9.0, 7.0),), w, h)
    flipped = mirror_pair(pair)
    assert flipped.text == "the block right of the ball"
    assert flipped.boxes == ((43.0, 2.0, 61.0, 13.0),) and flipped.points == ((55.0, 7.0),)
    anchored = mirror_pair(Pair(0, "s", 0, "the block left of the ball", (), (), w, h, ((30.0, 10.0, 61.0, 30.0),)))
    assert anchored.anchor_boxes == ((3.0, 10.0, 34.0, 30.0),)


def test_relational_pairs_get_anchor_pointers_before_their_targets(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train", anchors=True)
    assert all(p.anchor_boxes == () for p in load_pairs(str(data_dir), "train")[1])
    refs = {r.key: r for r in iter_refs(str(data_dir), "train")}
    anchored = [p for p in pairs if p.anchor_boxes]
    assert anchored and all(refs[(p.scene_id, p.expression_index)].type in ("spatial", "attribute") for p in anchored)
    assert not any(p.anchor_boxes for p in pairs if refs[(p.scene_id, p.expression_index)].type == "simple")
    tok = build_tokenizer(p.text for p in pairs)
    grid = (3, 4)
    data = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0, pointer_grid=grid)
    index = pairs.index(anchored[0])
    item = data[index]
    assert item["anchor_cells"] and item["anchor_cells"] == list(dict.fromkeys(item["anchor_cells"]))
    batch = Collator(tok, 32, 64, pointer_offset=100, anchor_offset=112)([item])
    cells = item["pointer_cells"]
    expected = [112 + a for a in item["anchor_cells"]] + ([100 + c for c in cells] + [tok.eos_token_id] if cells else [])
    assert batch["labels"][0].tolist()[:len(expected)] == expected


def test_hflip_mirrors_whole_scenes_about_half_the_time(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train")
    data = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0, hflip=True)
    flips = [data.flipped(r) for r in range(200)]
    assert 60 < sum(flips) < 140
    row = next(r for r in range(len(ds)) if data.flipped(r))
    i = next(k for k, p in enumerate(pairs) if p.row == row)
    item = data[i]
    plain = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0)[i]
    assert torch.equal(item["pixel_values"], plain["pixel_values"].flip(-1))
    want = BoxCodec.encode(mirror_pair(pairs[i]).boxes, pairs[i].width, pairs[i].height)
    assert item["target"] == want


def test_consecutive_pairs_of_one_scene_preprocess_its_image_once(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train")
    calls = []

    def counting(images):
        calls.append(len(images))
        return _preprocess(images)

    data = PairDataset(ds, pairs, counting, seed=0, point_ratio=0.0)
    same = [i for i, p in enumerate(pairs) if p.row == pairs[0].row][:3]
    items = [data[i] for i in same]
    assert len(calls) == 1 and all(torch.equal(it["pixel_values"], items[0]["pixel_values"]) for it in items)
    other = next(i for i, p in enumerate(pairs) if p.row != pairs[0].row)
    data[other]
    assert len(calls) == 2


def test_noise_words_insert_one_made_up_word_into_some_expressions(data_dir):
    rng = np.random.default_rng(0)
    for text in ["the red block", "every object", "x"]:
        noisy = insert_noise_word(text, rng).split()
        assert len(noisy) == len(text.split()) + 1
        extra = [w for w in noisy if w not in text.split()]
        assert len(extra) == 1 and 3 <= len(extra[0]) <= 7 and extra[0].isalpha() and noisy[0] == text.split()[0]
    ds, pairs = load_pairs(str(data_dir), "train")
    data = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0, noise_words=0.5)
    changed = [data[i]["prompt"] != BoxCodec.prompt(pairs[i].text, "box") for i in range(len(pairs))]
    assert 0.2 < np.mean(changed) < 0.8
    again = [data[i]["prompt"] for i in range(len(pairs))]
    assert again == [data[i]["prompt"] for i in range(len(pairs))]  # deterministic per epoch
    data.set_epoch(1)
    assert [data[i]["prompt"] for i in range(len(pairs))] != again
    plain = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0)
    assert all(plain[i]["prompt"] == BoxCodec.prompt(pairs[i].text, "box") for i in range(len(pairs)))


def test_shuffle_targets_orders_a_pairs_pointer_cells_at_random_per_epoch(data_dir):
    """`data.shuffle_targets`: the same cells as in raster order, in a seeded order per (epoch, pair)."""
    ds, pairs = load_pairs(str(data_dir), "train")
    grid = (4, 4)
    raster = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0, pointer_grid=grid)
    shuffled = PairDataset(ds, pairs, _preprocess, seed=0, point_ratio=0.0, pointer_grid=grid, shuffle_targets=True)
    many = [i for i in range(len(pairs)) if len(raster[i]["pointer_cells"]) > 1]
    assert len(many) >= 3
    assert all(raster[i]["pointer_cells"] == sorted(raster[i]["pointer_cells"]) for i in many)
    orders = {}
    for epoch in range(4):
        shuffled.set_epoch(epoch)
        orders[epoch] = [shuffled[i]["pointer_cells"] for i in many]
        assert all(sorted(o) == raster[i]["pointer_cells"] for o, i in zip(orders[epoch], many))
        assert orders[epoch] == [shuffled[i]["pointer_cells"] for i in many]  # deterministic per epoch
    assert any(o != sorted(o) for epoch in orders for o in orders[epoch])  # not raster order
    assert len({tuple(map(tuple, orders[e])) for e in orders}) > 1  # redrawn each epoch
