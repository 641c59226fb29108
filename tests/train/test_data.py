"""Pairs, the box/point mix, transforms, collation and the per-process data order."""

from __future__ import annotations

import numpy as np
import torch

from gcmp.data_gen.reader import iter_refs
from gcmp.model.box_codec import BoxCodec
from gcmp.model.tokenizer import build_tokenizer
from gcmp.train.data import Collator, PairDataset, load_pairs, pair_mode
from gcmp.train.loop import epoch_indices, example_mean_loss


def _preprocess(images):
    # what GCMP.preprocess does for a 32x24 encoder input, without a model
    return torch.stack([torch.from_numpy(np.asarray(im.resize((32, 24)), np.float32)).permute(2, 0, 1) for im in images])


def test_pairs_are_every_expression(data_dir):
    ds, pairs = load_pairs(str(data_dir), "train")
    refs = list(iter_refs(data_dir, "train"))
    assert [(p.scene_id, p.expression_index, p.text) for p in pairs] == [(r.scene_id, r.expression_index, r.text) for r in refs]
    assert all(ds[p.row]["scene_id"] == p.scene_id for p in pairs)
    assert len(load_pairs(str(data_dir), "train", limit=5)[1]) == 5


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
