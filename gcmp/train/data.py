"""Training data: dataset rows flattened to (image, expression) pairs, per-pair transforms, collation.

Each pair is asked either as a box or as a point (mixed by `data.point_ratio`); the
choice is a function of (seed, epoch, pair index) only, so a resumed run sees the
same pairs as an uninterrupted one. Images are resized as a whole to the
encoder's input size; target text is on the image-relative 0..999 grid of the
`BoxCodec`, so resizing leaves it unchanged (boxes are transformed with the image
by construction).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from gcmp.data_gen.reader import load_split, refs_from_row
from gcmp.errors import GcmpError
from gcmp.model.aux_head import target_patch_labels
from gcmp.model.box_codec import BoxCodec


@dataclass(frozen=True)
class Pair:
    """One (image, expression) training pair: the scene row it comes from and its targets."""

    row: int
    scene_id: str
    expression_index: int
    text: str
    boxes: tuple[tuple[float, ...], ...]
    points: tuple[tuple[float, ...], ...]
    width: int
    height: int

    def target(self, mode: str) -> str:
        """The target text of this pair asked as a `mode` ("box" or "point")."""
        targets = self.boxes if mode == "box" else self.points
        return BoxCodec.encode(targets, self.width, self.height, mode)


def load_pairs(data_dir: str, split: str, limit: int | None = None):
    """(split dataset, pairs) for one split; the dataset still holds the images, indexed by `Pair.row`."""
    ds = load_split(data_dir, split)
    labels = ds.select_columns([c for c in ds.column_names if c != "image"])
    pairs = []
    for row_index, row in enumerate(labels):
        for ref in refs_from_row(row):
            pairs.append(
                Pair(row_index, ref.scene_id, ref.expression_index, ref.text, ref.target_boxes,
                     ref.target_points, ref.width, ref.height)
            )
            if limit is not None and len(pairs) >= limit:
                return ds, pairs
    if not pairs:
        raise GcmpError(f"split '{split}' of {data_dir} has no expressions to train on")
    return ds, pairs


def pair_mode(seed: int, epoch: int, index: int, point_ratio: float) -> str:
    """Box or point for pair `index` in `epoch` (deterministic)."""
    if point_ratio <= 0.0:
        return "box"
    return "point" if np.random.default_rng([seed, epoch, index]).random() < point_ratio else "box"


class PairDataset(Dataset):
    """Pairs as model inputs: pixel values (or cached vision features), prompt and target text.

    `features[row] -> Tensor` (a `FeatureCache`) replaces the image with cached encoder features.
    `aux_labels[row] -> Tensor` (per-patch labels, `gcmp.model.aux_head.patch_labels`) adds
    `aux_labels` to each item; with `aux_target_grid` (gh, gw) each item's labels get a third
    column marking the patches inside the pair's target boxes. `set_epoch` changes the
    box/point draw per epoch.
    """

    def __init__(
        self,
        split_ds,
        pairs: Sequence[Pair],
        preprocess: Callable[[list[Any]], torch.Tensor],
        seed: int,
        point_ratio: float,
        features: Any = None,
        fixed_mode: str | None = None,
        aux_labels: Any = None,
        aux_target_grid: tuple[int, int] | None = None,
    ):
        self.split_ds = split_ds
        self.pairs = list(pairs)
        self.preprocess = preprocess
        self.seed = seed
        self.point_ratio = point_ratio
        self.features = features
        self.fixed_mode = fixed_mode
        self.aux_labels = aux_labels
        self.aux_target_grid = aux_target_grid
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.pairs)

    def image(self, row: int):
        """The PIL image of scene row `row`."""
        return self.split_ds[row]["image"]

    def __getitem__(self, index: int) -> dict[str, Any]:
        pair = self.pairs[index]
        mode = self.fixed_mode or pair_mode(self.seed, self.epoch, index, self.point_ratio)
        item = {"prompt": BoxCodec.prompt(pair.text, mode), "target": pair.target(mode)}
        if self.features is not None:
            item["vision_features"] = self.features[pair.row]
        else:
            item["pixel_values"] = self.preprocess([self.image(pair.row)])[0]
        if self.aux_labels is not None:
            labels = self.aux_labels[pair.row]
            if self.aux_target_grid is not None:
                target = target_patch_labels(pair.boxes, pair.width, pair.height, self.aux_target_grid)
                labels = torch.cat([labels, target[:, None]], 1)
            item["aux_labels"] = labels
        return item


class Collator:
    """Stacks images/features and tokenizes prompts and targets (padding in labels is -100)."""

    def __init__(self, tokenizer, max_prompt_tokens: int, max_target_tokens: int):
        self.tokenizer = tokenizer
        self.max_prompt_tokens = max_prompt_tokens
        self.max_target_tokens = max_target_tokens

    def __call__(self, items: list[dict[str, Any]]) -> dict[str, torch.Tensor]:
        enc = self.tokenizer(
            [it["prompt"] for it in items], padding=True, truncation=True,
            max_length=self.max_prompt_tokens, return_tensors="pt",
        )
        tgt = self.tokenizer(
            [it["target"] for it in items], padding=True, truncation=True,
            max_length=self.max_target_tokens, return_tensors="pt",
        )
        labels = tgt["input_ids"].masked_fill(tgt["attention_mask"] == 0, -100)
        batch = {"input_ids": enc["input_ids"], "attention_mask": enc["attention_mask"], "labels": labels}
        key = "vision_features" if "vision_features" in items[0] else "pixel_values"
        batch[key] = torch.stack([it[key] for it in items])
        if "aux_labels" in items[0]:
            batch["aux_labels"] = torch.stack([it["aux_labels"] for it in items])
        return batch
