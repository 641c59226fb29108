"""The pointer head and its targets: pointer location tokens over image patches, boxes read from the patch.

With `model.pointer.enabled` (the model is then a `gcmp.model.pointer.PointerGCMP`), the
decoder's output vocabulary is the LM's words plus one token per image patch (as
Kosmos-2's patch-index tokens). A pointer token's logit is the dot product of the
decoder state with the LM encoder's output at that patch, and its input embedding on
the next step is (a projection of) that output, so the decoder copies what it pointed
at. A box target is written as the pointer token of the cell holding the box centre;
several targets as several pointers in raster order; no target as the word ``none``.

The box itself is read from a dense head on the same patch outputs (CenterNet /
FCOS style): each cell regresses the corners of the object it lies on, relative to
the cell centre in cell units, and the point of that object. A generator gives
these labels for every object of every scene, not only the expression's targets,
so the head learns geometry from the whole image while the decoder learns to point.
A centre heatmap (which cells hold an object's centre) is a third dense target.

Labels: pointer cell `i` of a scene is label `vocab_size + i` in the decoder's target
sequence (`vocab_size` = the LM's output size); `dense_targets` packs the per-cell
regression targets of a scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torchvision.ops import box_iou

from gcmp.config import config_error
from gcmp.model.aux_head import cell_geometry, centre_cell, held, mirror_cells, visible_largest_first
from gcmp.model.refine import BoxRefiner, jitter_boxes

RELATIVE_FEATURES = 8  # see PointerHead.relative_logits
CLASS_MATCH_FLOOR = 8.0  # see PointerConfig.crop_class_match: a crop's class log-odds are clipped at -8
SAME_FEATURES = 4  # see PointerHead.same_logits: colour, shape, shape group, texture
SAME_GROUPS = 4  # see PointerConfig.crop_same_match: learned groups of the shape classes

# columns of `dense_targets`
MASK, CENTRE, BOX, POINT = 0, 1, slice(2, 6), slice(6, 8)
DENSE_COLUMNS = 8


@dataclass
class PointerConfig:
    """Args:
    enabled: decode boxes as pointers over image patches (see the module docstring).
    box_weight: weight of the dense L1 loss on the corner and point offsets.
    centre_weight: weight of the dense centre-heatmap cross-entropy.
    max_targets: at most this many pointers are decoded per expression.
    word_match: add a shallow grounding term to every pointer logit: the cosine similarity of
      the projected image token (before the LM encoder) with each prompt token's input
      embedding, weighted by a learned gate on that token's encoder output and summed. It
      gives words like "red" or "block" a direct path to the patches that look like them.
    dense_skip: the dense head (corners, point, centre map) reads the LM encoder output plus
      the projected vision token of its patch, a skip connection past the encoder (which mixes
      the text into the image tokens).
    refine: refine each read box (and point) from the pixels around it with a small CNN
      (`gcmp.model.refine`), trained on every object of every scene; needs the images, so
      not with the feature cache.
    refine_weight: weight of the refiner's L1 loss (logged as `refine_loss`).
    refine_passes: at prediction, the refiner runs this many times, each pass on a crop around the
      box of the pass before (a cascade with one shared head; training is unchanged: it already
      sees jittered true boxes, which is what a refined box looks like). A box read far off, as
      on a large flat zone whose corner cell was pointed at, comes closer pass by pass.
    refine_grow: train the refiner on a third proposal per object too: the dense head's box at a
      random one of the object's own cells (its dense box target is the object's), moved a random
      part of the way towards the true box. The dense head reads about one cell's box wherever it
      is (a zone of 3 x 2 cells included), and the refiner trained only on boxes of about the
      right size (the centre cell's, the jittered truth) learns no way from a one-cell box to a
      large object's: the path from there to the truth, pass by pass, is what this proposal shows.
      Use with `owned_cells` (without it a zone's centre cell holds the line's box).
    refine_from_cell: every box the refiner starts from (training's proposals, and the first pass at
      prediction) is moved so that its centre is the centre of its cell (sizes kept), so the refiner
      reads "the box of this cell's object" from where it starts. Without it, a container holding an
      object at its centre trains the refiner on two proposals that look the same, the container's
      jittered true box and the dense head's container-sized box at the object's cell, both centred on
      the object, with two targets; with it (and `owned_cells`) the container's proposals start at the
      cell it owns, off its centre. Measured in the quick start: no better box for such objects, and
      lower task success (docs/model.md); off.
    step_gate: scale the word-match term at each decoding step by a learned gate on the decoder
      state (it starts near 1), so that after reading a relation ("left of the red block") the
      decoder can turn down the pull towards the object the words name.
    anchors: relational expressions ("the cup left of the red block", "all things with the same
      colour as the ball") first point at their anchor objects with a second set of pointer
      tokens (label `pointer_offset + N + cell`, N = number of patches), then at the targets.
      The anchors are read from the expression's program; the decoder conditions the target
      pointers on the anchor it pointed at, and `predict` drops the anchor pointers from the answer.
    relative: add a position term to every target-pointer logit: a weight vector read from the
      decoder state (a linear map, zero at first) times fixed features of each cell, its x and y
      and, once the decoder has pointed at anchors (`anchors`), its offset from their mean
      (left/right/up/down parts, distance) and whether it is an anchor's cell. "Left of",
      "nearest to", "leftmost" become a choice of weights instead of something the dot
      product has to learn from the patch features.
    size_feature: with `relative`, one more feature of each cell for the position term: the log
      area of the box the dense head reads there (detached) less the mean over the image's cells
      weighted by the centre map, so "the small X" / "the large X" can weigh an object's size
      against the scene's (the dense head and the crops see one object at a time).
    set_decoding: in `predict`, decide at each step between a word (`none`, end of sequence) and a
      pointer by the pointers' *total* probability, then point at the likeliest cell. Plain greedy
      compares each cell alone with the end of sequence, so once the mass is split over several
      remaining targets it stops early (an answer with three targets rarely gets three boxes).
    set_more: with `set_decoding`, once an answer has a target, the next is a pointer when the
      cells' total probability is at least this times the best word's (1: the same rule as for
      the first target). Below 1 the decoder goes on to further targets it is less sure of than
      of stopping: trained on answers of one target far more often than of several, it stops
      after the first of an answer's targets more often than not.
    word_match_heads: with `step_gate`, this many word-match terms, each with its own gate on the
      prompt words (so one can learn the target's words, another an anchor's) and its own step
      gate: the decoder picks at each step which words pull the pointer.
    owned_cells: point at a cell whose dense box target is the object's own: the cell the object
      owns nearest its centre (`owned_cell`), and give an object that owns no cell its centre
      cell. Without it the pointer target is the centre cell, whose box target may be another
      object's: the smaller object wins a shared cell, so a zone with a line inside it, or a bowl
      holding something, is pointed at where the dense head learns the line's or the content's box.
    crops: an object-centred second look for the word match (needs `refine`, `word_match` and the
      aux head's word-tied classes with `model.aux.centre_cells`). The per-patch word match compares
      the words with a 16 px patch, which holds a quarter of a small object at best: a linear probe
      of the trained tiny model's patch tokens names no shape better than the most common class.
      With `crops`, proposal cells (training: every object's centre cell, its true box jittered,
      plus the `crop_proposals` likeliest cells of the dense centre map with their own boxes;
      prediction: those likeliest cells with their refined boxes) get an embedding of the pixels
      around their box (the refiner's CNN, `gcmp.model.refine.BoxRefiner.embed`), trained to name
      the colour and shape (and, with `model.aux.texture`, the texture) of the object at the cell
      against those words' embeddings
      (`crop_loss`, weight `crop_weight`), and each word-match head adds its gated cosine of the
      crop embedding with the prompt's words at those cells (scale learned, from 1).
    crop_proposals: how many of the likeliest centre-map cells get a crop (see `crops`).
    crop_nms: at prediction, with an IoU in (0, 1), a proposal whose coarse box (read at its cell)
      overlaps a likelier proposal's by more than this is dropped for the next likeliest cell
      (greedy non-maximum suppression over the centre map's likeliest 4 x `crop_proposals` cells),
      so the `crop_proposals` crops go to that many objects and not to the neighbouring cells of
      one. Training is unchanged (every object's centre cell gets a crop there). 0: off.
    crop_group: at prediction, with an IoU in (0, 1), a proposal whose refined box overlaps that of
      a likelier group leader (a proposal that joined no group) by at least this joins its group
      (`proposal_groups`): the crop embeddings of a group (the cells around one object that
      `crop_nms` kept, whose refined boxes meet) are averaged, so each of its cells gets the same
      crop terms from several looks at the object instead of one look each (a look-alike letter
      named differently at neighbouring cells).
      Training is unchanged. 0: off.
    inner_proposals: at prediction, with a side in cells > 0, each proposal whose refined box is at
      least that many cells wide and tall (a container, a pad, a zone) gets a second, inner
      proposal at the cell of its box's centre: a box `gcmp.model.pointer.INNER_SIDE` cells square
      on that centre (an object's size), refined once. The dense head reads one box per cell, and
      an object lying in a bowl or on a pad shares the container's centre: the box read there is
      the container's and its crop shows the container, so the object gets no crop of its own.
      An inner crop whose likeliest shape is its holder's or the background shows the holder's
      middle, not an object in it, and is dropped; where one is kept, each prompt takes at its
      cell the crop (the cell's own or the inner one) whose crop terms, summed over the heads, are
      larger (a cell with no crop of its own counts 0; with `step_gate` the sum is what the terms
      weigh before each step's gates), and an answer pointing at the cell gets that crop's box.
      `crop_same_match` still reads the cell's own crop's classes there, and the inner box starts
      on its holder's centre with `refine_from_cell` too. Training is unchanged. 0: off.
    held_weight: weight of the dense head's and the refiner's losses on the cells of an object lying
      in or on another (`gcmp.model.aux_head.held`: the heart on its pad, the block on the cube), and
      on the refiner's proposals of such an object; the other cells weigh 1 (1: off). Such objects
      are 0.25-2.5% of the quick start's training objects (its data, and with `ramp_suite.moved=0.6`
      and `into=1`), and each owns one cell inside its holder's: on the training scenes the dense
      head reads the holder's box there more often than the object's (docs/tiny_recipe.md, "Objects
      in their containers weigh more").
    crop_weight: weight of the crops' class cross-entropies (logged as `crop_loss`).
    crop_class_match: with `crops`, a second crop term that knows the classes: for each colour or
      shape word the prompt says (any form the templates use: "grey", "cubes"; `mention_matrix`),
      a proposal scores the log-probability its crop classes give that class (plus the log of
      the number of classes, so a classifier that knows nothing adds 0; clipped below at
      -`CLASS_MATCH_FLOOR`; detached: the classes learn from `crop_loss` only), weighted by a
      learned gate of its own per word-match head on the word's encoder output (each head's scale
      learned, from 1) and step-gated with the heads. The gated cosine of `crops` moves with the
      word embeddings and is the same for "the heart" whether the crop is a heart at 90% or at
      40%; the log-probability is large only for a crop the classes name, and the gate on the
      word's context can learn which words name the target and which an anchor.
    crop_fact_match: with `crop_class_match`, knowledge phrases name classes too: each fact phrase
      of the templates ("something to write with", "is used for writing"; `fact_groups`) names the
      shape classes whose catalogue assets hold that fact (the pencil), and a proposal scores the
      log of its crop's summed probability of those classes plus the log of the class count, as a
      colour or shape word's. Without it the class term is silent for "something to write with"
      and the pointer must learn the fact from patch features; on the quick start's checkpoint the
      crops name the pencil while the pointer picks the banana (docs/tiny_recipe.md).
    class_boost: in eval mode (prediction, and the trainer's validation; not the training steps),
      `crop_class_match`'s term times this: the crops
      name the shape of 85% of the suite's held-out single targets while the pointer points at 61%
      of them (`gcmp-eval stages`), so a class term that counts for more than training weighed it
      may pick the object the crops name. 1: as trained.
    crop_same_match: with `crops` and `anchors`, a term for "the same X as" that compares classes
      instead of patch features: once the decoder has pointed at anchors, each proposal cell
      scores how likely it is that its crop and the anchors' crops (their mean class
      probabilities, detached like `crop_class_match`'s) have the same colour, the same shape,
      the same texture (with `model.aux.texture`, whose classes the crops then name too) and the
      same group of shapes (`SAME_GROUPS` soft groups of the shape classes, learned: "the
      same profile as" sets a square plate with a block), each as the log of the probability
      of agreeing plus the log of the class count (0 for a classifier that knows nothing),
      clipped below at -`CLASS_MATCH_FLOOR`. A weight per feature read from the decoder state (a
      linear map, zero at first, as `relative`) picks which agreement the words ask for. (A gate
      open to 0.5 at first, as `crop_class_match`'s, did worse: it pulls every relation's target
      towards the anchor's look until it learns to close, and after the quick start's 2,400
      steps "same colour as" was no better than without the term; docs/tiny_recipe.md.) The
      dot product of decoder state and patch must otherwise learn "same colour" from patch
      features that name no shape (see `crops`).
    crop_image_size: with a positive side in pixels, the model takes its images at that size: the
      refiner (and `crops`) read them there, the vision encoder downsampled to its own input. The
      task suite renders at 224 px and the tiny encoder reads 128 px, where its objects are about
      13 px: a standalone classifier of the refiner's CNN names 60% of the suite's held-out shapes
      from 128 px crops and 72% from 224 px ones after the same 1,000 steps. 0: the encoder's size.
    crop_context: the crops `crops` embeds (and crop pretraining trains on) are the box enlarged
      this many times around its centre (at least the refiner's `min_side`); 0: the refiner's
      own crops, twice the box. At twice the box, an object lying on a pad or in a bowl is a
      small part of a crop that the pad fills, and its crop is named as the pad: the quick start's
      crop pretraining alone names the shape of 28% of the objects lying in or on another in 300
      suite scenes after the robot's moves, 37% at 1.25 times the box, and of the other objects
      60% and 67% (`bench/crop_context.py`; docs/tiny_recipe.md, "Crops cut closer to the box,
      and pads of every colour").
    crop_jitters: in training, each object's true box is cropped this many times, each jittered
      on its own; the first copy joins the word match, the others only train the crops' colour and
      shape classes. Shape is learned from the number of crops seen: a standalone classifier of the
      refiner's CNN on the quick start's crops names 43% of the suite's held-out shapes after 80k
      crops and 71% after 160k, and one copy per object gives about 50k in the quick start.
    """

    enabled: bool = False
    box_weight: float = 1.0
    centre_weight: float = 1.0
    max_targets: int = 8
    word_match: bool = False
    dense_skip: bool = False
    refine: bool = False
    refine_weight: float = 1.0
    refine_passes: int = 1
    refine_grow: bool = False
    refine_from_cell: bool = False
    step_gate: bool = False
    word_match_heads: int = 1
    set_decoding: bool = False
    set_more: float = 1.0
    anchors: bool = False
    relative: bool = False
    size_feature: bool = False
    owned_cells: bool = False
    crops: bool = False
    crop_proposals: int = 8
    crop_nms: float = 0.0
    crop_group: float = 0.0
    inner_proposals: float = 0.0
    crop_weight: float = 1.0
    crop_jitters: int = 1
    crop_image_size: int = 0
    crop_context: float = 0.0
    crop_class_match: bool = False
    crop_fact_match: bool = False
    class_boost: float = 1.0
    crop_same_match: bool = False
    held_weight: float = 1.0

    def validate(self) -> None:
        if self.box_weight < 0 or self.centre_weight < 0 or self.refine_weight < 0:
            raise config_error("model.pointer.box_weight", "loss weights must be >= 0")
        if self.max_targets <= 0:
            raise config_error("model.pointer.max_targets", f"must be positive, got {self.max_targets}")
        if self.step_gate and not self.word_match:
            raise config_error("model.pointer.step_gate", "gates the word-match term: needs model.pointer.word_match")
        if self.word_match_heads < 1 or (self.word_match_heads > 1 and not self.step_gate):
            raise config_error("model.pointer.word_match_heads",
                               f"must be 1, or more with model.pointer.step_gate (got {self.word_match_heads})")
        if self.crops and not (self.refine and self.word_match):
            raise config_error("model.pointer.crops", "embeds the refiner's crops for the word match: needs "
                               "model.pointer.refine and model.pointer.word_match")
        if self.crop_image_size < 0 or (self.crop_image_size and not self.refine):
            raise config_error("model.pointer.crop_image_size", "must be 0, or a side in pixels with "
                               f"model.pointer.refine (got {self.crop_image_size})")
        if self.refine_grow and not self.refine:
            raise config_error("model.pointer.refine_grow", "trains the refiner: needs model.pointer.refine")
        if self.refine_from_cell and not self.refine:
            raise config_error("model.pointer.refine_from_cell", "moves the refiner's start boxes: needs "
                               "model.pointer.refine")
        if self.refine_passes < 1:
            raise config_error("model.pointer.refine_passes", f"must be >= 1, got {self.refine_passes}")
        if self.crop_class_match and not self.crops:
            raise config_error("model.pointer.crop_class_match", "scores the crops' classes: needs model.pointer.crops")
        if self.crop_fact_match and not self.crop_class_match:
            raise config_error("model.pointer.crop_fact_match", "adds fact columns to the class term: needs "
                               "model.pointer.crop_class_match")
        if not (math.isfinite(self.class_boost) and self.class_boost >= 0) or \
                (self.class_boost != 1.0 and not self.crop_class_match):
            raise config_error("model.pointer.class_boost", "scales crop_class_match's term at prediction: a number "
                               f">= 0 with model.pointer.crop_class_match (got {self.class_boost})")
        if self.crop_same_match and not (self.crops and self.anchors):
            raise config_error("model.pointer.crop_same_match", "compares the anchors' crops with the proposals': "
                               "needs model.pointer.crops and model.pointer.anchors")
        if self.size_feature and not self.relative:
            raise config_error("model.pointer.size_feature", "is a feature of the position term: needs "
                               "model.pointer.relative")
        if self.crop_jitters < 1:
            raise config_error("model.pointer.crop_jitters", f"must be >= 1, got {self.crop_jitters}")
        if self.crop_proposals < 1 or self.crop_weight < 0:
            raise config_error("model.pointer.crop_proposals", f"needs crop_proposals >= 1 and crop_weight >= 0 "
                               f"(got {self.crop_proposals}, {self.crop_weight})")
        if not self.set_more > 0:
            raise config_error("model.pointer.set_more", f"must be > 0, got {self.set_more}")
        if not 0.0 <= self.crop_nms < 1.0:
            raise config_error("model.pointer.crop_nms", f"is an IoU in [0, 1) (0: off), got {self.crop_nms}")
        if not 0.0 <= self.crop_group < 1.0 or (self.crop_group and not self.crops):
            raise config_error("model.pointer.crop_group", "is an IoU in [0, 1) (0: off) that groups the crops' "
                               f"proposals: needs model.pointer.crops (got {self.crop_group})")
        if not (math.isfinite(self.crop_context) and self.crop_context >= 0) or (self.crop_context and not self.crops):
            raise config_error("model.pointer.crop_context", "is how many times its box a crop's side is (0: the "
                               f"refiner's, 2): a number > 0 with model.pointer.crops (got {self.crop_context!r})")
        if not (math.isfinite(self.held_weight) and self.held_weight > 0):
            raise config_error("model.pointer.held_weight", "weighs the dense and refiner losses on the cells of an "
                               f"object lying in or on another: a number > 0 (1: as any cell; got {self.held_weight!r})")
        if not (math.isfinite(self.inner_proposals) and self.inner_proposals >= 0) or \
                (self.inner_proposals and not self.crops):
            raise config_error("model.pointer.inner_proposals", "is a box side in cells (0: off) above which a "
                               f"proposal gets an inner one: needs model.pointer.crops (got {self.inner_proposals})")


class PointerHead(nn.Module):
    """Pointer logits, pointer input embeddings and dense box/point/centre outputs per patch."""

    def __init__(self, dim: int, cfg: PointerConfig):
        super().__init__()
        self.dim = dim
        self.query = nn.Linear(dim, dim)
        self.key = nn.Linear(dim, dim)
        self.embed = nn.Linear(dim, dim)
        self.dense = nn.Sequential(nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, 1 + 4 + 2))
        if cfg.word_match:
            self.word_gate = nn.Linear(dim, cfg.word_match_heads)
            self.word_scale = nn.Parameter(torch.tensor(5.0))
        else:
            self.word_gate = None
        self.step_gate = nn.Linear(dim, cfg.word_match_heads) if cfg.step_gate else None
        if self.step_gate is not None:
            nn.init.zeros_(self.step_gate.weight)
            nn.init.constant_(self.step_gate.bias, 3.0)  # sigmoid(3) = 0.95: the plain word match at first
        self.refiner = BoxRefiner(embed_dim=dim if cfg.crops else 0, embed_context=cfg.crop_context) if cfg.refine else None
        self.crop_scale = nn.Parameter(torch.tensor(1.0)) if cfg.crops else None
        self.crop_classes: nn.ModuleList | None = None  # colour, shape (`attach_crop_classes`)
        if cfg.crop_class_match:
            self.class_gate = nn.Linear(dim, cfg.word_match_heads)
            nn.init.zeros_(self.class_gate.bias)  # sigmoid(0) = 0.5 for every word at first
            self.class_scale = nn.Parameter(torch.ones(cfg.word_match_heads))
        else:
            self.class_gate = None
        self.same = nn.Linear(dim, SAME_FEATURES) if cfg.crop_same_match else None
        if self.same is not None:  # start without the term
            nn.init.zeros_(self.same.weight)
            nn.init.zeros_(self.same.bias)
        self.register_parameter("shape_groups", None)  # (shape classes, SAME_GROUPS), `attach_crop_classes`
        self.fact_groups: list[list[int]] = []  # `crop_fact_match`: shape-class columns per fact (`attach_facts`)
        self.relative = nn.Linear(dim, RELATIVE_FEATURES + int(cfg.size_feature)) if cfg.relative else None
        if self.relative is not None:  # start without a position term
            nn.init.zeros_(self.relative.weight)
            nn.init.zeros_(self.relative.bias)
        if cfg.anchors:
            self.anchor_query = nn.Linear(dim, dim)
            self.anchor_role = nn.Parameter(torch.zeros(dim))  # added to an anchor pointer's input embedding
        else:
            self.anchor_query = None

    def logits(self, decoder_states: torch.Tensor, patches: torch.Tensor,
               bias: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, N) pointer logits of decoder states (B, T, D) over patch outputs (B, N, D),
        plus the word-match term `bias` (B, H, N) when given (its H heads step-gated with `step_gate`)."""
        q = self.query(decoder_states.float())
        k = self.key(patches.float())
        logits = q @ k.transpose(1, 2) / self.dim**0.5
        if bias is None:
            return logits
        if self.step_gate is not None:
            return logits + torch.sigmoid(self.step_gate(decoder_states.float())) @ bias  # (B, T, H) @ (B, H, N)
        return logits + bias.sum(1)[:, None, :]

    def relative_logits(self, decoder_states: torch.Tensor, anchor_cells: torch.Tensor,
                        grid: tuple[int, int], sizes: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, N) position term of the target pointers (`PointerConfig.relative`).

        decoder_states (B, T, D); anchor_cells (B, T') with T' >= T: the anchor cell each decoder
        input holds, -1 where it holds none; step t of the last T sees the anchors of inputs <= t.
        sizes (B, N): with `PointerConfig.size_feature`, each cell's `cell_sizes`.
        """
        n = grid[0] * grid[1]
        cx, cy, _, _ = cell_geometry(1.0, 1.0, grid)
        cx, cy = cx.to(decoder_states.device), cy.to(decoder_states.device)
        is_anchor = (anchor_cells >= 0).float()
        seen = (F.one_hot(anchor_cells.clamp(min=0), n).float() * is_anchor[..., None]).cumsum(1)
        seen = seen[:, -decoder_states.shape[1]:]  # (B, T, N): anchor cells pointed so far
        count = seen.sum(-1, keepdim=True)
        has = (count > 0).float()
        dx = cx - (seen * cx).sum(-1, keepdim=True) / count.clamp(min=1)
        dy = cy - (seen * cy).sum(-1, keepdim=True) / count.clamp(min=1)
        features = torch.stack([
            cx.expand_as(dx), cy.expand_as(dy), F.relu(dx) * has, F.relu(-dx) * has, F.relu(dy) * has,
            F.relu(-dy) * has, torch.sqrt(dx**2 + dy**2 + 1e-6) * has, (seen > 0).float(),
        ], -1)  # (B, T, N, RELATIVE_FEATURES)
        if sizes is not None:  # `size_feature`: one more, (B, T, N, RELATIVE_FEATURES + 1)
            features = torch.cat([features, sizes[:, None, :, None].float().expand(*features.shape[:3], 1)], -1)
        weights = self.relative(decoder_states.float())  # (B, T, the features' count)
        return (features * weights[:, :, None, :]).sum(-1)

    def anchor_logits(self, decoder_states: torch.Tensor, patches: torch.Tensor,
                      bias: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, N) anchor-pointer logits (`PointerConfig.anchors`): their own query, the same keys,
        plus the word-match heads summed (the words name the anchor)."""
        q = self.anchor_query(decoder_states.float())
        logits = q @ self.key(patches.float()).transpose(1, 2) / self.dim**0.5
        return logits if bias is None else logits + bias.sum(1)[:, None, :]

    def word_match(self, image_tokens: torch.Tensor, text_embeds: torch.Tensor, text_states: torch.Tensor,
                   text_mask: torch.Tensor) -> torch.Tensor | None:
        """(B, H, N) word-match terms of the H heads (see `PointerConfig.word_match`), or None when off.

        image_tokens (B, N, D): projected image tokens; text_embeds / text_states (B, L, D): the
        prompt's input embeddings / LM encoder outputs; text_mask (B, L): 1 for real tokens.
        """
        if self.word_gate is None:
            return None
        gate = torch.sigmoid(self.word_gate(text_states.float())) * text_mask.float()[..., None]  # (B, L, H)
        sim = F.normalize(image_tokens.float(), dim=-1) @ F.normalize(text_embeds.float(), dim=-1).transpose(1, 2)
        return self.word_scale * (sim @ gate).transpose(1, 2)  # (B, N, L) @ (B, L, H) -> (B, H, N)

    def attach_crop_classes(self, color: nn.Module, shape: nn.Module, texture: nn.Module | None = None) -> None:
        """The classifiers that name a crop's colour, shape and (with `model.aux.texture`) texture
        (`PointerConfig.crops`): word-tied classifiers of their own, built by the model from the aux
        head's vocabularies."""
        self.crop_classes = nn.ModuleList([color, shape] + ([texture] if texture is not None else []))
        if self.same is not None:  # random, so the groups can part; a generator of its own leaves the global one alone
            init = torch.randn(len(shape.bias), SAME_GROUPS, generator=torch.Generator().manual_seed(0))
            self.shape_groups = nn.Parameter(init)

    def attach_facts(self, groups: Sequence[Sequence[int]]) -> None:
        """The shape classes (columns of the shape classifier, 0 its background) each fact names
        (`PointerConfig.crop_fact_match`): `class_log_odds` gets one column per group after the classes'."""
        self.fact_groups = [list(g) for g in groups]

    def class_probs(self, z: torch.Tensor) -> torch.Tensor:
        """(K, C) colour, shape (and texture) probabilities of crop embeddings `z` (K, D) (background
        columns included, in `class_log_odds`' order), detached (`PointerConfig.crop_same_match`)."""
        with torch.no_grad():
            return torch.cat([head(z).softmax(-1) for head in self.crop_classes], -1)

    def same_logits(self, decoder_states: torch.Tensor, anchor_cells: torch.Tensor, probs: torch.Tensor,
                    has: torch.Tensor) -> torch.Tensor:
        """(B, T, N) "same X as" term of the target pointers (`PointerConfig.crop_same_match`).

        decoder_states (B, T, D); anchor_cells (B, T') with T' >= T as in `relative_logits`;
        probs (B, N, C): `class_probs` of each prompt's proposal cells (0 elsewhere); has (B, N):
        1 at those cells. Zero before an anchor with a crop was pointed at and off the proposals.
        """
        n, colors, shapes = probs.shape[1], len(self.crop_classes[0].bias), len(self.crop_classes[1].bias)
        is_anchor = (anchor_cells >= 0).float()
        seen = (F.one_hot(anchor_cells.clamp(min=0), n).float() * is_anchor[..., None]).cumsum(1)
        seen = (seen[:, -decoder_states.shape[1]:] > 0).float() * has[:, None, :]  # (B, T, N): anchors with crops
        count = seen.sum(-1, keepdim=True)
        anchor = seen @ probs / count.clamp(min=1)  # (B, T, C): the anchors' mean classes
        groups = self.shape_groups.softmax(-1)  # (shape classes, SAME_GROUPS)
        shape = slice(colors, colors + shapes)
        texture = slice(colors + shapes, None)  # empty without texture classes: that feature is 0
        pairs = [(anchor[..., :colors], probs[..., :colors]), (anchor[..., shape], probs[..., shape]),
                 (anchor[..., shape] @ groups, probs[..., shape] @ groups), (anchor[..., texture], probs[..., texture])]
        features = torch.stack([
            ((a @ p.transpose(1, 2)).clamp(min=1e-12).log() + float(np.log(p.shape[-1]))).clamp(min=-CLASS_MATCH_FLOOR)
            if p.shape[-1] else anchor.new_zeros(anchor.shape[0], anchor.shape[1], n)
            for a, p in pairs], -1)  # (B, T, N, SAME_FEATURES)
        valid = (count > 0).float() * has[:, None, :]  # (B, T, N)
        weights = self.same(decoder_states.float())  # (B, T, SAME_FEATURES)
        return (features * weights[:, :, None, :]).sum(-1) * valid

    def proposal_probs(self, z: torch.Tensor, crop_image: torch.Tensor, cells: torch.Tensor,
                       image_index: torch.Tensor, num_images: int, num_cells: int):
        """Per prompt, (B, N, C) `class_probs` at its image's proposal cells (0 elsewhere) and (B, N)
        1 at those cells, of crop embeddings `z` (K, D) at (crop_image, cells), for `same_logits`."""
        where = (crop_image, cells, image_index, num_images, num_cells)
        return per_prompt(self.class_probs(z), *where), per_prompt(z.new_ones(len(z), 1), *where)[..., 0]

    def class_log_odds(self, z: torch.Tensor) -> torch.Tensor:
        """(K, C) of crop embeddings `z` (K, D): their colour, shape (and texture) log-probabilities
        (background columns included, as `PointerGCMP.class_mentions` numbers the classes), then
        with `attach_facts` one column per fact (the log of its shape classes' summed probability),
        plus the log of each classifier's class count, clipped below at -`CLASS_MATCH_FLOOR`;
        detached (`PointerConfig.crop_class_match`, `crop_fact_match`)."""
        with torch.no_grad():
            logs = [head(z).log_softmax(-1) for head in self.crop_classes]
            counts = [float(np.log(len(head.bias))) for head in self.crop_classes]
            parts = [lp + c for lp, c in zip(logs, counts)]
            parts += [logs[1][:, g].logsumexp(-1, keepdim=True) + counts[1] for g in self.fact_groups]
            return torch.cat(parts, -1).clamp(min=-CLASS_MATCH_FLOOR)

    def crop_match(self, pixel_values: torch.Tensor, crop_image: torch.Tensor, boxes: torch.Tensor,
                   cells: torch.Tensor, image_index: torch.Tensor, text_embeds: torch.Tensor,
                   text_states: torch.Tensor, text_mask: torch.Tensor, num_cells: int,
                   mentions: torch.Tensor | None = None, class_boost: float = 1.0,
                   groups: torch.Tensor | None = None):
        """The crops' word-match terms (B, H, N) (zero outside the proposal cells) and the crop
        embeddings (K, D). Proposal k: normalised box `boxes[k]` on image `crop_image[k]` of
        `pixel_values`, at cell `cells[k]` (one cell holds one proposal per image); prompt b is
        about image `image_index[b]` (see `PointerConfig.crops`). With `crop_class_match`,
        `mentions` (B, L, C) (`mention_matrix` of the prompts) adds its class term, times `class_boost`.
        With `groups` (K,) (`proposal_groups`), each proposal's embedding is its group's mean."""
        z = self.refiner.embed(pixel_values, crop_image, boxes)  # (K, D)
        if groups is not None:
            sums = torch.zeros_like(z).index_add_(0, groups, z)
            z = (sums / torch.bincount(groups, minlength=len(z)).clamp(min=1)[:, None].to(z.dtype))[groups]
        bias = self._cosine_match(z, len(pixel_values), crop_image, cells, image_index, text_embeds, text_states,
                                  text_mask, num_cells)
        if self.class_gate is not None:
            if mentions is None:
                raise ValueError("model.pointer.crop_class_match needs the prompts' class mentions")
            odds = per_prompt(self.class_log_odds(z), crop_image, cells, image_index, len(pixel_values), num_cells)
            said = odds @ mentions.float().transpose(1, 2)  # (B, N, L): each word's class at each cell
            gate = torch.sigmoid(self.class_gate(text_states.float())) * text_mask.float()[..., None]  # (B, L, H)
            bias = bias + class_boost * self.class_scale[None, :, None] * (said @ gate).transpose(1, 2)
        return bias, z

    def _cosine_match(self, z: torch.Tensor, num_images: int, crop_image: torch.Tensor, cells: torch.Tensor,
                      image_index: torch.Tensor, text_embeds: torch.Tensor, text_states: torch.Tensor,
                      text_mask: torch.Tensor, num_cells: int) -> torch.Tensor:
        """(B, H, N) `crops`' term: the gated cosine of the crop embeddings `z` (K, D) with the prompts' words."""
        gate = torch.sigmoid(self.word_gate(text_states.float())) * text_mask.float()[..., None]  # (B, L, H)
        where = (crop_image, cells, image_index, num_images, num_cells)
        z_b, has_b = per_prompt(z, *where), per_prompt(z.new_ones(len(z), 1), *where)[..., 0]  # per prompt
        sim = F.normalize(z_b, dim=-1) @ F.normalize(text_embeds.float(), dim=-1).transpose(1, 2)  # (B, N, L)
        return self.crop_scale * (sim @ gate).transpose(1, 2) * has_b[:, None, :]

    def crop_loss(self, z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Cross-entropy of the crop embeddings' (K, D) colour, shape (and texture) against `labels` (K, 2 or 3)
        (aux classes, 0 background, -100 ignored)."""
        return sum(F.cross_entropy(head(z), labels[:, i], ignore_index=-100)
                   for i, head in enumerate(self.crop_classes))

    def embeddings(self, patches: torch.Tensor, cells: torch.Tensor, anchor: torch.Tensor | None = None) -> torch.Tensor:
        """Decoder input embeddings (B, T, D) of pointer tokens `cells` (B, T) (values clamped to range);
        where `anchor` (B, T) is true, of anchor pointers (the same plus the anchor role vector)."""
        picked = torch.gather(patches, 1, cells.clamp(0, patches.shape[1] - 1)[..., None].expand(-1, -1, patches.shape[2]))
        out = self.embed(picked)
        if anchor is not None and self.anchor_query is not None:
            out = out + anchor[..., None].to(out.dtype) * self.anchor_role
        return out

    def dense_outputs(self, patches: torch.Tensor) -> torch.Tensor:
        """(B, N, 7): centre logit, corner offsets (x1, y1, x2, y2) and point offset, in cell units."""
        return self.dense(patches.float())

    def dense_loss(self, out: torch.Tensor, targets: torch.Tensor, box_weight: float, centre_weight: float):
        """Weighted L1 on the corners/point of the cells on an object (each cell weighing what the
        targets' first column says: 1, or `held_weight` on a held object's) + cross-entropy of the centre map.

        The centre map is a softmax over each image's cells against the (normalised) centre
        cells, so it does not drown in background cells. Both terms are per-image means
        averaged over the images (an image without objects adds 0), so a batch split across
        processes or micro-batches gives the same loss as the whole batch. `out`: `dense_outputs`.
        """
        mask = targets[..., MASK].float()  # (B, N): 1 on an object's cells, `held_weight` on a held one's
        wanted = torch.cat([targets[..., BOX], targets[..., POINT]], -1)
        l1 = (out[..., 1:7] - wanted).abs().mean(-1)  # (B, N)
        box = ((l1 * mask).sum(1) / mask.sum(1).clamp(min=1)).mean()
        centre = targets[..., CENTRE]
        dist = centre / centre.sum(1, keepdim=True).clamp(min=1e-9)
        centre_loss = -(dist * F.log_softmax(out[..., 0], -1)).sum(1).mean()
        return box_weight * box + centre_weight * centre_loss

    def refine_loss(self, pixel_values: torch.Tensor, out: torch.Tensor, targets: torch.Tensor,
                    grid: tuple[int, int], grow: bool = False, from_cell: bool = False,
                    weigh_held: bool = False) -> torch.Tensor:
        """The refiner's loss on images `pixel_values` (I, 3, H, W) with their dense outputs (I, N, 7)
        and targets (I, N, 8): one proposal per object centre cell from the dense head (detached)
        and one jittered true box (see `gcmp.model.refine`); with `grow` (`refine_grow`) a third,
        the dense head's box at a random cell of the object moved a random part of the way to the truth;
        with `from_cell` (`refine_from_cell`) each start box is first centred on its cell (`centred_on_cells`).
        With `weigh_held` (`held_weight` != 1) a held object's proposals weigh what the targets' first
        column says at its centre cell."""
        cells = (targets[..., CENTRE] > 0) & (targets[..., MASK] > 0)
        image_index, cell = cells.nonzero(as_tuple=True)
        truth = cell_boxes(targets[image_index, cell][:, 2:8], cell, 1.0, 1.0, grid)
        coarse = cell_boxes(out[image_index, cell][:, 1:7].detach(), cell, 1.0, 1.0, grid)[:, :4]
        proposals = [coarse, jitter_boxes(truth[:, :4])]
        if from_cell:
            proposals = [centred_on_cells(p, cell, grid) for p in proposals]
        if grow and len(cell):
            other = random_own_cells(targets, image_index, truth[:, :4], grid)
            start = cell_boxes(out[image_index, other][:, 1:7].detach(), other, 1.0, 1.0, grid)[:, :4]
            if from_cell:
                start = centred_on_cells(start, other, grid)
            part = torch.rand(len(cell), 1, device=start.device)
            proposals.append(start + part * (truth[:, :4] - start))
        n = len(proposals)
        weights = targets[image_index, cell, MASK].repeat(n) if weigh_held else None  # `held_weight` or 1
        return self.refiner.loss(pixel_values, image_index.repeat(n), torch.cat(proposals), truth.repeat(n, 1), weights)

    def refine_boxes(self, pixel_values: torch.Tensor, image_index: torch.Tensor, boxes: torch.Tensor,
                     points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Refined normalised boxes (K, 4) (corners sorted) and points (K, 2) of coarse ones."""
        out = self.refiner(pixel_values, image_index, boxes, points).clamp(0.0, 1.0)
        return sorted_corners(out[:, :4]), out[:, 4:]


def proposal_groups(crop_image: torch.Tensor, boxes: torch.Tensor, iou: float) -> torch.Tensor:
    """(K,) the group of each proposal (`PointerConfig.crop_group`): proposals on images `crop_image`
    (K,) with normalised `boxes` (K, 4), each image's likeliest first; a proposal joins the
    likeliest earlier group leader of its image whose box it overlaps by IoU >= `iou`, else leads
    its own group. A group is named by its leader's index."""
    overlap = ((box_iou(boxes, boxes) >= iou) & (crop_image[:, None] == crop_image[None, :])).tolist()
    leaders: list[int] = []
    groups = []
    for k, row in enumerate(overlap):
        groups.append(next((j for j in leaders if row[j]), k))
        if groups[k] == k:
            leaders.append(k)
    return torch.tensor(groups, dtype=torch.long, device=boxes.device)


def per_prompt(values: torch.Tensor, crop_image: torch.Tensor, cells: torch.Tensor, image_index: torch.Tensor,
               num_images: int, num_cells: int) -> torch.Tensor:
    """(B, N, C) of proposal values (K, C) at (crop_image, cells) (one proposal per image and cell),
    0 at the other cells, for each prompt b about image `image_index[b]`."""
    at = torch.zeros(num_images, num_cells, values.shape[1], device=values.device, dtype=values.dtype)
    return at.index_put((crop_image, cells), values).index_select(0, image_index)


def random_own_cells(targets: torch.Tensor, image_index: torch.Tensor, boxes: torch.Tensor,
                     grid: tuple[int, int]) -> torch.Tensor:
    """(K,) for each normalised box (K, 4) of an object on image `image_index[k]` of dense targets
    (I, N, 8), a random cell (torch's global generator) whose box target is that box (to 1e-4 of
    the image side; the box is read from one of them, the centre cell, so there always is one)."""
    num_cells = targets.shape[1]
    every = torch.arange(num_cells, device=targets.device)
    rows = targets[image_index]  # (K, N, 8)
    absolute = cell_boxes(rows[..., 2:8].reshape(-1, 6), every.repeat(len(rows)), 1.0, 1.0, grid)
    same = (absolute[:, :4].reshape(len(rows), num_cells, 4) - boxes[:, None].float()).abs() < 1e-4
    own = same.all(-1) & (rows[..., MASK] > 0)
    return torch.multinomial(own.float(), 1).squeeze(1)


def cell_boxes(offsets: torch.Tensor, cells: torch.Tensor, width: float, height: float,
               grid: tuple[int, int]) -> torch.Tensor:
    """(K, 6) [x1, y1, x2, y2, px, py] of an image of `width` x `height` (corners sorted) from
    per-cell offsets (K, 6) in cell units (the dense head's layout) at cells (K,)."""
    cx, cy, cw, ch = cell_geometry(width, height, grid)
    cells = cells.to(cx.device)
    centres = torch.stack([cx[cells], cy[cells]] * 3, 1).to(offsets.device)
    xy = centres + offsets.float() * torch.tensor([cw, ch] * 3, device=offsets.device)
    return torch.cat([sorted_corners(xy[:, :4]), xy[:, 4:]], 1)


def cell_sizes(dense: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """(B, N) size feature of each cell (`PointerConfig.size_feature`) from dense outputs (B, N, 7):
    the log area of the box read there less its mean over the image weighted by the centre map
    (so a cell's size is told against the scene's objects); detached."""
    b, n = dense.shape[:2]
    dense = dense.detach().float()
    cells = torch.arange(n, device=dense.device).repeat(b)
    boxes = cell_boxes(dense[..., 1:7].reshape(b * n, 6), cells, 1.0, 1.0, grid)
    area = ((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])).clamp(min=1e-4).reshape(b, n)
    log_area, weight = area.log(), dense[..., 0].sigmoid()
    mean = (weight * log_area).sum(1, keepdim=True) / weight.sum(1, keepdim=True).clamp(min=1e-6)
    return log_area - mean


def centred_on_cells(boxes: torch.Tensor, cells: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Normalised boxes (K, 4) moved so that each one's centre is the centre of its cell `cells[k]`,
    sizes kept (`PointerConfig.refine_from_cell`)."""
    cx, cy, _, _ = cell_geometry(1.0, 1.0, grid)
    cells = cells.to(cx.device)
    centre = torch.stack([cx[cells], cy[cells]], 1).to(boxes.device, boxes.dtype)
    half = (boxes[:, 2:] - boxes[:, :2]) / 2
    return torch.cat([centre - half, centre + half], 1)


def sorted_corners(boxes: torch.Tensor) -> torch.Tensor:
    """(K, 4) boxes with x1 <= x2 and y1 <= y2 (a regressed box may come out crossed)."""
    lo, hi = torch.minimum(boxes[:, :2], boxes[:, 2:4]), torch.maximum(boxes[:, :2], boxes[:, 2:4])
    return torch.cat([lo, hi], 1)


def mention_matrix(input_ids: torch.Tensor, forms: Sequence[Sequence[int]], classes: Sequence[int],
                   num_classes: int) -> torch.Tensor:
    """(B, L, num_classes) 1 where a prompt's token ends a mention of a class: `forms[i]` is a token
    sequence that says class `classes[i]` (`PointerConfig.crop_class_match`). Longer forms win:
    a token already inside a longer mention starts or ends no shorter one ("L-block" is not also
    "block"). input_ids (B, L)."""
    b, length = input_ids.shape
    out = torch.zeros(b, length, num_classes, device=input_ids.device)
    covered = torch.zeros(b, length, dtype=torch.bool, device=input_ids.device)
    for size in sorted({len(f) for f in forms if 0 < len(f) <= length}, reverse=True):
        chosen = [i for i, f in enumerate(forms) if len(f) == size]
        want = torch.tensor([list(forms[i]) for i in chosen], device=input_ids.device)  # (F, size)
        windows = input_ids.unfold(1, size, 1)  # (B, W, size)
        hits = (windows[:, :, None, :] == want[None, None]).all(-1)  # (B, W, F)
        hits &= ~covered.unfold(1, size, 1).any(-1)[..., None]
        ends = hits.nonzero(as_tuple=True)
        if not len(ends[0]):
            continue
        rows, starts, which = ends
        cls = torch.tensor([classes[i] for i in chosen], device=input_ids.device)[which]
        out[rows, starts + size - 1, cls] = 1.0
        for k in range(size):
            covered[rows, starts + k] = True
    return out


def _cell(box, width, height, grid, dense) -> int:
    return centre_cell(box, width, height, grid) if dense is None else owned_cell(dense, box, width, height, grid)


def pointer_cells(boxes: Sequence[Sequence[float]], width: float, height: float, grid: tuple[int, int],
                  dense: torch.Tensor | None = None) -> list[int]:
    """The pointer targets of an expression: its boxes' centre cells (with the scene's `dense`
    targets: the cells they own, `owned_cell`), unique, in raster order."""
    return sorted({_cell(b, width, height, grid, dense) for b in boxes})


def anchor_cells(boxes: Sequence[Sequence[float]], width: float, height: float, grid: tuple[int, int],
                 dense: torch.Tensor | None = None) -> list[int]:
    """The anchor pointers of an expression: its anchors' cells (as `pointer_cells`) in program order, unique."""
    return list(dict.fromkeys(_cell(b, width, height, grid, dense) for b in boxes))


def dense_targets(objects: Sequence[dict[str, Any]], width: float, height: float, grid: tuple[int, int],
                  owned: bool = False, held_weight: float = 1.0) -> torch.Tensor:
    """(N, 8) per-cell targets of a scene: [on-object weight, centre, x1, y1, x2, y2, px, py].

    The first column is 1 on a cell that is on an object and 0 elsewhere; with `held_weight` != 1
    (`model.pointer.held_weight`), the cells of an object lying in or on another (`held`) hold that
    weight instead, which the dense and refiner losses weigh those cells by.

    A cell is on an object when its centre lies in the object's visible box or it is the
    object's centre cell; the smallest such object wins (usually the nearer one, as in
    `gcmp.model.aux_head.patch_labels`). Offsets are pixels minus the cell centre, in cell units.
    The centre map marks each object's centre cell; with `owned` (`model.pointer.owned_cells`)
    an object left without a cell gets its centre cell back (unless that is its holder's only
    cell), and the map marks the cell each object owns nearest its centre (where `owned_cell`
    points).
    """
    cx, cy, cw, ch = cell_geometry(width, height, grid)
    cx, cy = cx.numpy(), cy.numpy()
    out = np.zeros((len(cx), DENSE_COLUMNS), dtype=np.float32)  # numpy: a scene's few small ops, no torch overhead
    centres = np.stack([cx, cy] * 3, 1)
    scale = np.array([cw, ch] * 3, dtype=np.float32)
    visible = visible_largest_first(objects)
    owner = np.full(len(cx), -1)

    def paint(k: int, cells) -> None:
        x1, y1, x2, y2 = (float(v) for v in visible[k]["bbox"])
        px, py = (float(v) for v in visible[k].get("point") or ((x1 + x2) / 2, (y1 + y2) / 2))
        owner[cells] = k
        out[cells, MASK] = 1.0
        out[cells, CENTRE] = 0.0
        out[cells, 2:] = (np.array([x1, y1, x2, y2, px, py], dtype=np.float32) - centres[cells]) / scale

    for k, obj in enumerate(visible):
        x1, y1, x2, y2 = (float(v) for v in obj["bbox"])
        cells = (cx >= x1) & (cx <= x2) & (cy >= y1) & (cy <= y2)
        cells[centre_cell(obj["bbox"], width, height, grid)] = True
        paint(k, cells)
    if not owned:
        for obj in visible:  # centres after painting, so an occluded object's centre still counts
            out[centre_cell(obj["bbox"], width, height, grid), CENTRE] = 1.0
        _weigh_held(out, owner, visible, held_weight)
        return torch.from_numpy(out)
    for k, obj in enumerate(visible):
        c = centre_cell(obj["bbox"], width, height, grid)
        if not (owner == k).any() and (owner[c] < 0 or (owner == owner[c]).sum() > 1):  # its holder keeps a cell
            paint(k, [c])
    for k, obj in enumerate(visible):
        cells = np.flatnonzero(owner == k)
        out[_nearest(cells, obj["bbox"], cx, cy) if len(cells) else centre_cell(obj["bbox"], width, height, grid),
            CENTRE] = 1.0
    _weigh_held(out, owner, visible, held_weight)
    return torch.from_numpy(out)


def _weigh_held(out: np.ndarray, owner: np.ndarray, visible: list[dict[str, Any]], weight: float) -> None:
    """`dense_targets`' weight column (in place): `weight` on the cells `owner` gives to a held object."""
    if weight == 1.0:
        return
    for k, is_held in enumerate(held(visible)):
        if is_held:
            out[owner == k, MASK] = weight


def _nearest(cells: np.ndarray, box: Sequence[float], cx: np.ndarray, cy: np.ndarray) -> int:
    """Of `cells` (non-empty), the one whose centre is nearest the centre of `box` (first on a tie)."""
    x, y = (float(box[0]) + float(box[2])) / 2, (float(box[1]) + float(box[3])) / 2
    return int(cells[np.argmin((cx[cells] - x) ** 2 + (cy[cells] - y) ** 2)])


def own_cells(dense: torch.Tensor, box: Sequence[float], width: float, height: float,
              grid: tuple[int, int]) -> np.ndarray:
    """The cells whose dense box target (`dense_targets`, mirrored or not) is `box` itself."""
    cx, cy, cw, ch = cell_geometry(width, height, grid)
    d = dense.numpy()
    boxes = d[:, BOX] * np.array([cw, ch, cw, ch], dtype=np.float32) + np.stack([cx.numpy(), cy.numpy()] * 2, 1)
    return np.flatnonzero((d[:, MASK] > 0) & (np.abs(boxes - np.asarray(box, dtype=np.float32)) < 0.05).all(1))


def owned_cell(dense: torch.Tensor, box: Sequence[float], width: float, height: float,
               grid: tuple[int, int]) -> int:
    """The cell nearest the centre of `box` whose dense box target (`dense_targets`, mirrored or
    not) is `box` itself; the centre cell when no cell has it."""
    mine = own_cells(dense, box, width, height, grid)
    if not len(mine):
        return centre_cell(box, width, height, grid)
    cx, cy, _, _ = cell_geometry(width, height, grid)
    return _nearest(mine, box, cx.numpy(), cy.numpy())


def mirror_dense(dense: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """`dense_targets` of the left-right mirrored image: cell columns reversed, x offsets negated."""
    out = mirror_cells(dense, grid).clone()
    x1, x2 = out[:, BOX.start].clone(), out[:, BOX.start + 2].clone()
    out[:, BOX.start], out[:, BOX.start + 2], out[:, POINT.start] = -x2, -x1, -out[:, POINT.start]
    return out


def read_boxes(dense: torch.Tensor, cells: Sequence[int], width: float, height: float,
               grid: tuple[int, int]) -> tuple[list[list[float]], list[list[float]]]:
    """Pixel boxes and points of an image of `width` x `height` read from dense outputs (N, 7) at `cells`."""
    if not cells:
        return [], []
    index = torch.tensor(list(cells), dtype=torch.long)
    out = cell_boxes(dense[index, 1:7], index, width, height, grid).cpu()
    limits = torch.tensor([width, height] * 3, dtype=out.dtype)
    out = torch.minimum(out.clamp(min=0.0), limits)
    return out[:, :4].tolist(), out[:, 4:].tolist()
