"""Training data: dataset rows flattened to (image, expression) pairs, per-pair transforms, collation.

Nothing here holds a split in memory: the split is memory-mapped (`gcmp.data_gen.reader`),
the pairs keep two integers each and read their text and boxes from the scene row when
accessed, and per-scene targets (the pointer head's, the aux head's) are computed when a
scene is asked for, so memory does not grow with the dataset.
Each pair is asked either as a box or as a point (mixed by `data.point_ratio`); the
choice is a function of (seed, epoch, pair index) only, so a resumed run sees the
same pairs as an uninterrupted one. Images are resized as a whole to the
encoder's input size; target text is on the image-relative 0..999 grid of the
`BoxCodec`, so resizing leaves it unchanged (boxes are transformed with the image
by construction).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import pyarrow.compute as pc
import torch
from PIL import ImageOps
from torch.utils.data import Dataset

from gcmp.data_gen.programs import anchor_ids
from gcmp.data_gen.reader import load_split, refs_from_row
from gcmp.errors import GcmpError
from gcmp.model.aux_head import mirror_cells, target_patch_labels
from gcmp.model.box_codec import BoxCodec
from gcmp.model.pointer_head import anchor_cells, mirror_dense, pointer_cells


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
    anchor_boxes: tuple[tuple[float, ...], ...] = ()  # boxes of the objects a relation is relative to

    def target(self, mode: str) -> str:
        """The target text of this pair asked as a `mode` ("box" or "point")."""
        targets = self.boxes if mode == "box" else self.points
        return BoxCodec.encode(targets, self.width, self.height, mode)


class Pairs(Sequence):
    """The (image, expression) pairs of a split in dataset order, read from the split when accessed.

    Memory holds two integers per pair (`rows`: its scene row, `expressions`: its index in the
    row); `pairs[i]` builds the `Pair` from the scene row, and the last row's pairs are kept,
    since pairs of one scene are usually asked for together. With `anchors`, each pair also
    gets the boxes of its program's anchors (`anchor_ids`). `pairs[[i, j, ...]]` (or a slice)
    is the sub-sequence of those pairs.
    """

    def __init__(self, split_ds, rows: np.ndarray, expressions: np.ndarray, anchors: bool = False):
        self.labels = split_ds.select_columns(
            [c for c in ("scene_id", "scene_index", "split", "width", "height", "objects", "expressions")
             if c in split_ds.column_names])
        self.rows = np.asarray(rows, dtype=np.int64)
        self.expressions = np.asarray(expressions, dtype=np.int64)
        self.anchors = anchors
        self._last: tuple[int, list[Pair]] | None = None

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, index):
        if isinstance(index, (slice, list, np.ndarray)):
            return Pairs(self.labels, self.rows[index], self.expressions[index], self.anchors)
        if not -len(self) <= index < len(self):
            raise IndexError(f"pair index {index} out of range ({len(self)} pairs)")
        return self.scene_pairs(int(self.rows[index]))[int(self.expressions[index])]

    def scene_pairs(self, row: int) -> list[Pair]:
        """Every pair of scene row `row`, in expression order."""
        if self._last is None or self._last[0] != row:
            self._last = (row, scene_pairs(self.labels[row], row, self.anchors))
        return self._last[1]

    def texts(self) -> list[str]:
        """Every pair's expression text, read from the Arrow column without building the pairs."""
        column = self.labels.data.column("expressions")
        counts = pc.list_value_length(column).to_numpy(zero_copy_only=False).astype(np.int64)
        texts = pc.struct_field(pc.list_flatten(column), "text")
        return texts.take((np.cumsum(counts) - counts)[self.rows] + self.expressions).to_pylist()

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_last": None}  # DataLoader workers read rows themselves


def scene_pairs(row: dict[str, Any], row_index: int, anchors: bool = False) -> list[Pair]:
    """The pairs of one scene row (with its `objects` and `expressions`), in expression order."""
    boxes = {o["id"]: tuple(float(v) for v in o["bbox"]) for o in row["objects"]} if anchors else {}
    pairs = []
    for ref in refs_from_row(row):
        anchor_boxes = tuple(boxes[i] for i in anchor_ids(row["expressions"][ref.expression_index]["program"],
                                                          row["objects"])) if anchors else ()
        pairs.append(Pair(row_index, ref.scene_id, ref.expression_index, ref.text, ref.target_boxes,
                          ref.target_points, ref.width, ref.height, anchor_boxes))
    return pairs


def load_pairs(data_dir: str, split: str, limit: int | None = None, anchors: bool = False):
    """(split dataset, `Pairs`) for one split (the first `limit` pairs); the dataset still holds
    the images, indexed by `Pair.row`. With `anchors`, pairs carry their anchors' boxes."""
    ds = load_split(data_dir, split)
    counts = pc.list_value_length(ds.data.column("expressions")).to_numpy(zero_copy_only=False).astype(np.int64)
    rows = np.repeat(np.arange(len(counts)), counts)
    expressions = np.arange(len(rows)) - np.repeat(np.cumsum(counts) - counts, counts)
    if limit is not None:
        rows, expressions = rows[:limit], expressions[:limit]
    if not len(rows):
        raise GcmpError(f"split '{split}' of {data_dir} has no expressions to train on")
    return ds, Pairs(ds, rows, expressions, anchors)


def object_values(split_ds, key: str) -> list[str]:
    """The distinct values of object field `key` (colour, shape, ...) over a split, sorted."""
    objects = pc.list_flatten(split_ds.data.column("objects"))
    return sorted(v for v in pc.unique(pc.struct_field(objects, key)).to_pylist() if v is not None)


class SceneTargets:
    """`targets[row]`: `fn(objects, width, height)` of scene row `row` of a split, computed when
    asked (the last row is kept: a scene's pairs are usually asked for together)."""

    def __init__(self, split_ds, fn: Callable[[list[dict], int, int], torch.Tensor]):
        self.labels = split_ds.select_columns(["objects", "width", "height"])
        self.fn = fn
        self._last: tuple[int, torch.Tensor] | None = None

    def __getitem__(self, row: int) -> torch.Tensor:
        if self._last is None or self._last[0] != row:
            scene = self.labels[row]
            self._last = (row, self.fn(scene["objects"], scene["width"], scene["height"]))
        return self._last[1]


_SIDE = re.compile(r"\b(left|right)(most)?\b")


def mirror_text(text: str) -> str:
    """`text` for the horizontally mirrored image: left <-> right (leftmost <-> rightmost)."""
    return _SIDE.sub(lambda m: ("right" if m.group(1) == "left" else "left") + (m.group(2) or ""), text)


def mirror_pair(pair: "Pair") -> "Pair":
    """The pair for the horizontally mirrored image: x coordinates mirrored, left/right swapped."""
    w = pair.width
    boxes = tuple((w - b[2], b[1], w - b[0], b[3]) for b in pair.boxes)
    points = tuple((w - p[0], p[1]) for p in pair.points)
    anchors = tuple((w - b[2], b[1], w - b[0], b[3]) for b in pair.anchor_boxes)
    return dataclasses.replace(pair, text=mirror_text(pair.text), boxes=boxes, points=points, anchor_boxes=anchors)


def insert_noise_word(text: str, rng: np.random.Generator) -> str:
    """`text` with one made-up lowercase word (3-7 letters) inserted after a random word."""
    words = text.split()
    word = "".join(rng.choice(list("abcdefghijklmnopqrstuvwxyz"), size=int(rng.integers(3, 8))))
    at = int(rng.integers(1, len(words) + 1)) if words else 0
    return " ".join(words[:at] + [word] + words[at:])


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
    column marking the patches inside the pair's target boxes. With `pointer_grid` (gh, gw)
    (a pointer model, `gcmp.model.pointer_head`) each item carries `pointer_cells`, its targets'
    centre cells (the target text is then only used for `none`), and with `dense[row] ->
    Tensor` its scene's `dense_targets`; with `owned_cells` too, the pointer and anchor cells are
    the cells the targets own in those dense targets (`gcmp.model.pointer_head.owned_cell`,
    `model.pointer.owned_cells`). With `hflip`, each scene is mirrored left-right
    with probability 1/2 per epoch (a function of seed, epoch and row, so all pairs of a
    scene in a batch agree): image, boxes, points, per-cell labels (on the token `grid`), and
    the words left/right in the expression. With `noise_words` (a probability), an expression
    gets a made-up word (`insert_noise_word`). With `shuffle_targets` (`data.shuffle_targets`),
    the pointer cells of a pair with several targets come in a random order instead of raster
    order. `set_epoch` changes these draws per epoch.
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
        pointer_grid: tuple[int, int] | None = None,
        dense: Any = None,
        hflip: bool = False,
        grid: tuple[int, int] | None = None,
        noise_words: float = 0.0,
        owned_cells: bool = False,
        carry_dense: bool = True,
        shuffle_targets: bool = False,
    ):
        if owned_cells and (pointer_grid is None or dense is None):
            raise ValueError("owned_cells needs the pointer grid and the scenes' dense targets")
        self.owned_cells = owned_cells
        self.carry_dense = carry_dense  # False: `dense` only places the pointer cells (validation)
        self.split_ds = split_ds
        self.images = split_ds.select_columns(["image"])
        self.pairs = pairs
        self.preprocess = preprocess
        self.seed = seed
        self.point_ratio = point_ratio
        self.features = features
        self.fixed_mode = fixed_mode
        self.aux_labels = aux_labels
        self.aux_target_grid = aux_target_grid
        self.pointer_grid = pointer_grid
        self.dense = dense
        self.hflip = hflip
        self.noise_words = noise_words
        self.shuffle_targets = shuffle_targets
        self._last: tuple[tuple[int, bool], torch.Tensor] | None = None
        self.grid = grid or pointer_grid or aux_target_grid
        if hflip and (aux_labels is not None or dense is not None) and self.grid is None:
            raise ValueError("hflip with per-cell labels needs the image-token grid")
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.pairs)

    def image(self, row: int):
        """The PIL image of scene row `row`."""
        return self.images[row]["image"]

    def _pixels(self, row: int, flip: bool) -> torch.Tensor:
        """Preprocessed image of scene `row`; the last one is kept, since shared-image batches
        (`data.pairs_per_image`) ask for the same scene several times in a row."""
        key = (row, flip)
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        image = self.image(row)
        pixels = self.preprocess([ImageOps.mirror(image) if flip else image])[0]
        self._last = (key, pixels)
        return pixels

    def flipped(self, row: int) -> bool:
        """Whether scene `row` is mirrored in the current epoch."""
        return self.hflip and bool(np.random.default_rng([self.seed, self.epoch, row, 11]).random() < 0.5)

    def __getitem__(self, index: int) -> dict[str, Any]:
        pair = self.pairs[index]
        flip = self.flipped(pair.row)
        if flip:
            pair = mirror_pair(pair)
        if self.noise_words > 0:
            rng = np.random.default_rng([self.seed, self.epoch, index, 13])
            if rng.random() < self.noise_words:
                pair = dataclasses.replace(pair, text=insert_noise_word(pair.text, rng))
        mode = self.fixed_mode or pair_mode(self.seed, self.epoch, index, self.point_ratio)
        item = {"prompt": BoxCodec.prompt(pair.text, mode), "target": pair.target(mode), "row": pair.row}
        if self.features is not None:
            if flip:
                raise GcmpError("data.hflip cannot mirror cached vision features")
            item["vision_features"] = self.features[pair.row]
        else:
            item["pixel_values"] = self._pixels(pair.row, flip)
        if self.aux_labels is not None:
            labels = self.aux_labels[pair.row]
            if flip:
                labels = mirror_cells(labels, self.grid)
            if self.aux_target_grid is not None:
                target = target_patch_labels(pair.boxes, pair.width, pair.height, self.aux_target_grid)
                labels = torch.cat([labels, target[:, None]], 1)
            item["aux_labels"] = labels
        dense = None
        if self.dense is not None:
            dense = self.dense[pair.row]
            dense = mirror_dense(dense, self.pointer_grid) if flip else dense
            if self.carry_dense:
                item["dense_targets"] = dense
        if self.pointer_grid is not None:
            own = dense if self.owned_cells else None
            cells = pointer_cells(pair.boxes, pair.width, pair.height, self.pointer_grid, own)
            if self.shuffle_targets and len(cells) > 1:
                cells = [cells[i] for i in np.random.default_rng([self.seed, self.epoch, index, 17]).permutation(len(cells))]
            item["pointer_cells"] = cells
            if pair.anchor_boxes:
                item["anchor_cells"] = anchor_cells(pair.anchor_boxes, pair.width, pair.height, self.pointer_grid, own)
        return item


class Collator:
    """Stacks images/features and tokenizes prompts and targets (padding in labels is -100).

    Items with non-empty `pointer_cells` get the labels `pointer_offset + cell` ... then
    end-of-sequence instead of their tokenized target text. With `anchor_offset`, items with
    `anchor_cells` get `anchor_offset + cell` for each anchor in front of that (see
    `PointerConfig.anchors`). With `share_images`, items of the same scene row share one
    `pixel_values` entry and the batch gets `image_index`.
    """

    def __init__(self, tokenizer, max_prompt_tokens: int, max_target_tokens: int, pointer_offset: int | None = None,
                 share_images: bool = False, anchor_offset: int | None = None):
        self.tokenizer = tokenizer
        self.max_prompt_tokens = max_prompt_tokens
        self.max_target_tokens = max_target_tokens
        self.pointer_offset = pointer_offset
        self.anchor_offset = anchor_offset
        self.share_images = share_images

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
        if self.pointer_offset is not None and any(it.get("pointer_cells") or it.get("anchor_cells") for it in items):
            labels = self._pointer_labels(items, labels)
        batch = {"input_ids": enc["input_ids"], "attention_mask": enc["attention_mask"], "labels": labels}
        key = "vision_features" if "vision_features" in items[0] else "pixel_values"
        if self.share_images and key == "pixel_values":
            first: dict[int, int] = {}
            for i, it in enumerate(items):
                first.setdefault(it["row"], i)
            slot = {row: k for k, row in enumerate(first)}
            batch[key] = torch.stack([items[i][key] for i in first.values()])
            batch["image_index"] = torch.tensor([slot[it["row"]] for it in items], dtype=torch.long)
        else:
            batch[key] = torch.stack([it[key] for it in items])
        for key in ("aux_labels", "dense_targets"):
            if key in items[0]:
                batch[key] = torch.stack([it[key] for it in items])
        return batch

    def _pointer_labels(self, items: list[dict[str, Any]], text_labels: torch.Tensor) -> torch.Tensor:
        eos = self.tokenizer.eos_token_id
        rows = []
        for it, text in zip(items, text_labels.tolist()):
            cells = it.get("pointer_cells")
            row = [self.pointer_offset + c for c in cells] + [eos] if cells else [t for t in text if t != -100]
            if self.anchor_offset is not None:
                row = [self.anchor_offset + a for a in it.get("anchor_cells", ())] + row
            rows.append(row[: self.max_target_tokens])
        width = max(len(r) for r in rows)
        return torch.tensor([r + [-100] * (width - len(r)) for r in rows], dtype=torch.long)
