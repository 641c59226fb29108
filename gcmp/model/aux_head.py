"""Dense auxiliary supervision: per-patch colour and shape classes of the scene's objects.

A generator knows where every object is, so each image patch gets free labels: the
colour and the shape word of the object whose visible box holds the patch centre
(the smallest such box, i.e. usually the nearer object), or background. A linear
head on the image tokens predicts them and its cross-entropy is added to the
training loss; it teaches the tokens what lies where, which the box text alone
does not do in a short CPU run. With `target`, a third classifier on the LM encoder's
outputs (which see the expression) marks the patches inside the expression's target
boxes: a direct, text-conditioned grounding signal. The head is not used by `GCMP.predict`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from gcmp.config import config_error

BACKGROUND = 0
IGNORE = -100


@dataclass
class AuxConfig:
    """Args:
    enabled: add the per-patch head and its loss in training.
    weight: weight of the head's loss (colour + shape cross-entropy) next to the token loss.
    on: which image tokens the head reads: `projector` (the projected vision tokens) or
      `encoder` (the LM encoder's outputs at the image positions, what the decoder attends to).
    colors, shapes: class vocabularies (class 0 is background); empty lists are filled from
      the training split when training starts, and saved with the model.
    target: also classify each patch as inside / outside the expression's target boxes
      (needs `on: encoder`, the only image tokens that see the text).
    tie_words: the colour and shape classes' weights are the LM's input embeddings of the
      colour and shape words (mean over a word's tokens), so a patch showing a red block is
      pulled towards the embeddings of "red" and "block", which the text tokens also use;
      background keeps a learned weight.
    texture: also classify the texture of the object under each patch (classes `textures`,
      filled like `colors`; tied to the texture's adjective in the packaged templates, e.g.
      "swirly" for `swirl`).
    category: also classify the object's category (classes `categories`; tied to the
      templates' word for it, e.g. "tool"), which knowledge expressions name.
    centre_cells: also label each object's centre cell (the cell a pointer names it by), as the
      pointer's dense targets do. Without it an object smaller than a cell whose box holds no cell
      centre gets no label anywhere, and its centre cell is taught "background": a quarter of the
      task suite's objects (about 13 px at the tiny recipe's 128 px, 16 px cells) and a seventh of
      the random scenes'.
    """

    enabled: bool = False
    weight: float = 0.5
    on: Literal["projector", "encoder"] = "projector"
    colors: list[str] = field(default_factory=list)
    shapes: list[str] = field(default_factory=list)
    target: bool = False
    tie_words: bool = False
    texture: bool = False
    textures: list[str] = field(default_factory=list)
    category: bool = False
    categories: list[str] = field(default_factory=list)
    centre_cells: bool = False

    def extra_vocabs(self) -> list[tuple[str, list[str]]]:
        """The optional label columns after colour and shape: (object field, classes), in order."""
        return ([("texture", self.textures)] if self.texture else []) + \
            ([("category", self.categories)] if self.category else [])

    def validate(self) -> None:
        if self.weight < 0:
            raise config_error("model.aux.weight", f"must be >= 0, got {self.weight}")
        if self.target and self.on != "encoder":
            raise config_error("model.aux.target", "needs model.aux.on: encoder (projected tokens do not see the text)")


class WordTiedClassifier(nn.Module):
    """Per-patch class logits against word embeddings: class 0 (background) learned, class k the
    mean input embedding of word k's tokens (read from the LM at each call, so it trains with it)."""

    def __init__(self, dim: int, word_token_ids: Sequence[Sequence[int]], embedding: nn.Embedding):
        super().__init__()
        self.background = nn.Parameter(torch.zeros(1, dim))
        self.bias = nn.Parameter(torch.zeros(len(word_token_ids) + 1))
        self.scale = nn.Parameter(torch.tensor(1.0))
        width = max(1, max((len(ids) for ids in word_token_ids), default=1))
        ids = torch.zeros(len(word_token_ids), width, dtype=torch.long)
        weights = torch.zeros(len(word_token_ids), width)
        for k, word in enumerate(word_token_ids):
            ids[k, : len(word)] = torch.tensor(list(word), dtype=torch.long)
            weights[k, : len(word)] = 1.0 / max(1, len(word))
        self.register_buffer("word_ids", ids, persistent=False)
        self.register_buffer("word_weights", weights, persistent=False)
        self._embedding = [embedding]  # a reference, not a submodule: its weights are the LM's

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        words = (self._embedding[0](self.word_ids).float() * self.word_weights[..., None]).sum(1)
        classes = torch.cat([self.background, words], 0)
        return self.scale * tokens @ classes.t() / tokens.shape[-1] ** 0.5 + self.bias


class DenseAuxHead(nn.Module):
    """Per-patch classifiers over image tokens (B, N, D): colour, shape (and target).

    Linear, or with `tie_words` scored against the word embeddings of the class names:
    `word_ids(name) -> token ids` and the LM's `embedding` are then needed.
    """

    def __init__(self, cfg: AuxConfig, dim: int, word_ids: Callable[[str], list[int]] | None = None,
                 embedding: nn.Embedding | None = None):
        super().__init__()
        if cfg.tie_words:
            if word_ids is None or embedding is None:
                raise ValueError("tie_words needs the tokenizer's word ids and the LM's input embedding")
            self.color = WordTiedClassifier(dim, [word_ids(c) for c in cfg.colors], embedding)
            self.shape = WordTiedClassifier(dim, [word_ids(s) for s in cfg.shapes], embedding)
            extra = [WordTiedClassifier(dim, [word_ids(spoken_word(key, v)) for v in vocab], embedding)
                     for key, vocab in cfg.extra_vocabs()]
        else:
            self.color = nn.Linear(dim, len(cfg.colors) + 1)
            self.shape = nn.Linear(dim, len(cfg.shapes) + 1)
            extra = [nn.Linear(dim, len(vocab) + 1) for _, vocab in cfg.extra_vocabs()]
        self.extra = nn.ModuleDict({key: head for (key, _), head in zip(cfg.extra_vocabs(), extra)})
        self.target = nn.Linear(dim, 2) if cfg.target else None

    def loss(self, tokens: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Sum of the mean per-patch cross-entropies; `labels` (B, N, C) as [colour, shape, (texture,
        category: `AuxConfig.extra_vocabs`), (target)] classes, -100 ignored; a missing last
        (target) column means no target loss."""
        tokens = tokens.float()
        heads = [self.color, self.shape, *self.extra.values()] + ([self.target] if self.target is not None else [])
        heads = heads[: labels.shape[-1]]
        return sum(
            F.cross_entropy(head(tokens).flatten(0, 1), labels[..., i].flatten(), ignore_index=IGNORE)
            for i, head in enumerate(heads)
        )


def cell_geometry(width: float, height: float, grid: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor, float, float]:
    """Cell centres (N,) x and y in pixels (row-major) and the cell width and height."""
    gh, gw = grid
    cw, ch = width / gw, height / gh
    ys = (torch.arange(gh, dtype=torch.float32) + 0.5) * ch
    xs = (torch.arange(gw, dtype=torch.float32) + 0.5) * cw
    cy, cx = torch.meshgrid(ys, xs, indexing="ij")
    return cx.reshape(-1), cy.reshape(-1), cw, ch


def centre_cell(box: Sequence[float], width: float, height: float, grid: tuple[int, int]) -> int:
    """Row-major index of the cell holding the centre of pixel box `box`."""
    gh, gw = grid
    x = (float(box[0]) + float(box[2])) / 2
    y = (float(box[1]) + float(box[3])) / 2
    col = min(gw - 1, max(0, int(x / (width / gw))))
    row = min(gh - 1, max(0, int(y / (height / gh))))
    return row * gw + col


def mirror_cells(labels: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Per-cell values (gh*gw, C) of the left-right mirrored image (cell columns reversed)."""
    gh, gw = grid
    return labels.reshape(gh, gw, -1).flip(1).reshape(gh * gw, -1)


def visible_largest_first(objects: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Referable objects with a non-empty box, largest box first, so that painting them in this
    order leaves the smaller (usually nearer) object on top where boxes overlap."""
    visible = [o for o in objects
               if o.get("referable", True) and o["bbox"][2] > o["bbox"][0] and o["bbox"][3] > o["bbox"][1]]
    return sorted(visible, key=lambda o: -(o["bbox"][2] - o["bbox"][0]) * (o["bbox"][3] - o["bbox"][1]))


HELD_AREA = 2.0  # `held`: a holder's box is at least this many times the held object's box area


def held(objects: Sequence[dict[str, Any]]) -> list[bool]:
    """For each object (dataset rows' `objects`), whether it lies in or on another: its point is
    inside the box of another object at least `HELD_AREA` times its box area whose position is lower
    (the object in its bowl, on its pad, on top of a block; image boxes, world heights). A heuristic: an
    upright object standing just in front of a flat plate can count too."""
    def area(o):
        x0, y0, x1, y1 = o["bbox"]
        return (x1 - x0) * (y1 - y0)

    def lies_on(o, h):
        x, y = o["point"]
        return (h is not o and h.get("bbox") is not None and h["bbox"][0] <= x <= h["bbox"][2]
                and h["bbox"][1] <= y <= h["bbox"][3] and area(h) >= HELD_AREA * area(o)
                and h["position"][2] < o["position"][2])

    return [o.get("point") is not None and o.get("bbox") is not None and any(lies_on(o, h) for h in objects)
            for o in objects]


def patch_labels(
    objects: Sequence[dict[str, Any]],
    width: float,
    height: float,
    grid: tuple[int, int],
    colors: Sequence[str],
    shapes: Sequence[str],
    extra: Sequence[tuple[str, Sequence[str]]] = (),
    centre_cells: bool = False,
) -> torch.Tensor:
    """(gh*gw, 2 + len(extra)) long tensor of [colour class, shape class, extra classes...] per
    patch, row-major; `extra` = (object field, classes) pairs such as ("texture", [...]).

    A patch takes the referable object whose bbox contains the patch centre (with
    `centre_cells`, also the object's centre cell, as `gcmp.model.pointer_head.dense_targets`
    paints; smallest box wins); classes are 1 + index in the vocabulary, 0 background, -100
    for a value missing from the vocabulary.
    """
    cx, cy, _, _ = cell_geometry(width, height, grid)
    cx, cy = cx.numpy(), cy.numpy()  # numpy: a scene's few small ops, no torch overhead
    vocabs = [("color", colors), ("shape", shapes), *extra]
    ids = [(key, {v: i + 1 for i, v in enumerate(vocab)}) for key, vocab in vocabs]
    labels = np.zeros((len(cx), len(ids)), dtype=np.int64)
    for obj in visible_largest_first(objects):
        x1, y1, x2, y2 = (float(v) for v in obj["bbox"])
        inside = (cx >= x1) & (cx <= x2) & (cy >= y1) & (cy <= y2)
        if centre_cells:
            inside[centre_cell(obj["bbox"], width, height, grid)] = True
        labels[inside] = [table.get(obj.get(key), IGNORE) for key, table in ids]
    return torch.from_numpy(labels)


def spoken_word(kind: str, value: str) -> str:
    """The word the packaged templates say for `value` of attribute `kind` ("texture", "swirl" ->
    "swirly"; "category", "tool" -> "tool"); a value they do not list reads as its name."""
    from gcmp.data_gen.templates import default_word, load_templates  # the data engine's lexicon

    words = load_templates().vocab.words.get(kind, {}).get(value)
    return words[0] if words else default_word(value)


def spoken_forms(kind: str, value: str) -> list[str]:
    """Every way the packaged templates say `value` of attribute `kind`, as written and lower-cased,
    and for shapes their plurals too ("shape", "block" -> block, cube, blocks, cubes; "color",
    "gray" -> gray, grey); a value they do not list (or lists under its name with "_" for " " and
    "-": "L-block" is `L_block`) reads as its name. Unique, in that order."""
    from gcmp.data_gen.templates import load_templates  # the data engine's lexicon

    vocab = load_templates().vocab
    table = vocab.words.get(kind, {})
    words = table.get(value) or table.get(value.replace(" ", "_").replace("-", "_")) or [value]
    forms = [f for w in words for f in (w, w.lower())]
    if kind == "shape":
        forms += [vocab.plural(f) for f in forms]
    return list(dict.fromkeys(forms))


def fact_groups(shapes: Sequence[str]) -> list[tuple[list[str], list[int]]]:
    """Per fact of the packaged templates that an asset of the packaged catalogue with one of
    `shapes` holds: (its phrases, np and vp, as written and lower-cased; the 1-based indices in
    `shapes` of those assets' shape words), in the templates' order ("for_writing" -> ["something
    to write with", ..., "is used for writing"], [index of "pencil"]). Facts no such asset holds
    are left out."""
    from gcmp.data_gen.catalogue import Catalogue  # the data engine's assets
    from gcmp.data_gen.templates import load_templates

    column = {shape: i + 1 for i, shape in enumerate(shapes)}
    assets = Catalogue.load().assets.values()
    groups = []
    for fact, phrases in load_templates().vocab.facts.items():
        held = sorted({column[a.shape] for a in assets if fact in a.facts and a.shape in column})
        if held:
            forms = [f for p in phrases["np"] + phrases["vp"] for f in (p, p.lower())]
            groups.append((list(dict.fromkeys(forms)), held))
    return groups


def target_patch_labels(boxes: Sequence[Sequence[float]], width: float, height: float,
                        grid: tuple[int, int]) -> torch.Tensor:
    """(gh*gw,) long tensor: 1 for patches whose centre lies in one of `boxes`, else 0."""
    objects = [{"color": "", "shape": "", "bbox": list(b)} for b in boxes]
    return (patch_labels(objects, width, height, grid, [""], [""])[:, 0] == 1).long()
