"""Perceptors that run offline, for reference rows in the metrics tables.

- `name-only` stands for the paper's closed-vocabulary perceptors (SAM+CLIP, YOLO): it
  knows the words for colors, textures, shapes, object names and categories (the data
  engine's own vocabulary from `gcmp.data_gen.templates`, synonyms and plurals included)
  and nothing about relations, counts, sizes or knowledge. It returns the
  referable objects that explain most of the attribute words in the expression, with the
  dataset's own boxes (a perfect detector), so it is an upper bound for that class.
  Given `KnownWords` (`training_vocabulary(DATA)`: the colours, textures, shapes and
  categories of a dataset's training objects) it knows only those: the closed vocabulary of a
  detector trained on that data, which cannot name an object held out of it ("the hexagon"
  of the held-out-object split and of ramp_lite's level L3 names nothing it knows).
- `random-object` returns the box of one referable object chosen at random.
- `random` returns one to three random boxes with random scores.

Every prediction is a function of (seed, scene_id, expression_index) only, so a
baseline file is the same whatever subset or order of scenes it is run on.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from gcmp.data_gen.templates import Vocabulary, default_word, load_templates
from gcmp.errors import GcmpError
from gcmp.eval.predictions import PredictionRecord

BASELINES = ("name-only", "random-object", "random")
ROW_COLUMNS = ["scene_id", "width", "height", "objects", "expressions"]


@lru_cache(maxsize=1)
def _vocabulary() -> Vocabulary:
    return load_templates().vocab


def _say(kind: str, value: str) -> list[str]:
    """Phrases that name `value` of attribute `kind`, as the data engine says them."""
    return list(_vocabulary().words.get(kind, {}).get(value) or [default_word(value)])


@lru_cache(maxsize=4096)
def _pattern(phrases: tuple[str, ...], nouns: bool) -> re.Pattern | None:
    """A regex matching any of `phrases` as whole words (and their plurals for nouns)."""
    alternatives = set()
    for phrase in phrases:
        alternatives.add(re.escape(phrase.lower()))
        if nouns:
            alternatives.add(re.escape(_vocabulary().plural(phrase).lower()))
    if not alternatives:
        return None
    return re.compile(r"\b(?:" + "|".join(sorted(alternatives, key=len, reverse=True)) + r")\b")


@dataclass(frozen=True)
class KnownWords:
    """The attribute values a closed-vocabulary perceptor can name (`training_vocabulary`)."""

    color: frozenset[str]
    texture: frozenset[str]
    shape: frozenset[str]
    category: frozenset[str]

    def __post_init__(self):  # hashable whatever it was given (`_mention_patterns` caches by it)
        for kind in ("color", "texture", "shape", "category"):
            object.__setattr__(self, kind, frozenset(getattr(self, kind)))

    def knows(self, kind: str, value: str) -> bool:
        return value in getattr(self, kind)


def training_vocabulary(data_dir: str | Path, split: str = "train") -> KnownWords:
    """The colours, textures, shapes and categories of the referable objects of `split` of
    dataset `data_dir`: what a detector trained on that split can name."""
    from gcmp.data_gen.reader import load_split

    seen: dict[str, set[str]] = {kind: set() for kind in ("color", "texture", "shape", "category")}
    for objects in load_split(data_dir, split, columns=["objects"])["objects"]:
        for obj in objects:
            if obj["referable"]:
                for kind, values in seen.items():
                    values.add(obj[kind])
    if not seen["shape"]:
        raise GcmpError(f"training_vocabulary: split '{split}' of {data_dir} has no referable object")
    return KnownWords(**seen)


def _object_patterns(obj: dict, known: KnownWords | None = None) -> dict[str, re.Pattern | None]:
    def say(kind: str) -> list[str]:
        return _say(kind, obj[kind]) if known is None or known.knows(kind, obj[kind]) else []

    nouns = say("shape")
    if nouns:  # the asset's own name too, where its shape is known
        nouns.append(default_word(obj["name"]))
    if obj["category"] != "shape":
        nouns += say("category")
    textures = [] if obj["texture"] == "plain" else say("texture")
    return {
        "color": _pattern(tuple(say("color")), nouns=False),
        "texture": _pattern(tuple(textures), nouns=False),
        "noun": _pattern(tuple(nouns), nouns=True),
    }


def _all_phrases(kind: str, known: KnownWords | None) -> tuple[str, ...]:
    """Every phrase of `kind` in the engine's vocabulary, or those of the values `known` knows (said as
    `_say` says an object's: the vocabulary's keys are not always the dataset's values, `L_block` / `L-block`)."""
    if known is None:
        return tuple(p for phrases in _vocabulary().words.get(kind, {}).values() for p in phrases)
    values = sorted(getattr(known, kind))
    if kind == "category":  # a plain shape's category "shape" is said by no word (`_object_patterns`)
        values = [v for v in values if v != "shape"]
    return tuple(p for value in values for p in _say(kind, value))


@lru_cache(maxsize=8)
def _mention_patterns(known: KnownWords | None = None) -> dict[str, re.Pattern | None]:
    """Any (known) vocabulary word of each kind, to tell which kinds an expression mentions."""
    return {
        "color": _pattern(_all_phrases("color", known), nouns=False),
        "texture": _pattern(_all_phrases("texture", known), nouns=False),
        "noun": _pattern(_all_phrases("shape", known) + _all_phrases("category", known), nouns=True),
    }


def name_only(text: str, objects: list[dict], known: KnownWords | None = None) -> tuple[list[list[float]], list[float]]:
    """Boxes and scores of the name-only perceptor for one expression.

    An object's score is the share of attribute kinds mentioned in `text` (color,
    texture, noun) that its own words match; the objects with the highest non-zero
    score are returned, in an order that depends on the text and the boxes only, not on the
    order `objects` are listed in. With `known`, only the words of those values count, the
    object's and the text's: an object of an unknown shape is matched by its colour, texture or
    category alone, and an unknown noun in the text is no mention.
    """
    text = text.lower()
    matches = [
        (obj, {k for k, pat in _object_patterns(obj, known).items() if pat is not None and pat.search(text)})
        for obj in objects
        if obj["referable"]
    ]
    vocabulary = {k for k, pat in _mention_patterns(known).items() if pat is not None and pat.search(text)}
    # Object names outside the vocabulary lists (e.g. "letter A") still count as mentioned nouns.
    mentioned = vocabulary.union(*(kinds for _, kinds in matches))
    scored = [(len(kinds) / len(mentioned), obj) for obj, kinds in matches if kinds]
    if not scored:
        return [], []
    best = max(score for score, _ in scored)
    # Ties in an order of the text and the boxes alone (a hash), not the order objects are listed in:
    # ramp_lite's task scenes list an instruction's targets first, which a first box would give away.
    chosen = sorted((obj for score, obj in scored if score == best), key=lambda obj: _tie_key(text, obj["bbox"]))
    return [[float(v) for v in obj["bbox"]] for obj in chosen], [best] * len(chosen)


def _tie_key(text: str, bbox) -> int:
    return zlib.crc32(f"{text}|{','.join(f'{float(v):.2f}' for v in bbox)}".encode("utf-8"))


def _rng(seed: int, scene_id: str, expression_index: int) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(scene_id.encode("utf-8")), expression_index])


def random_object(objects: list[dict], rng: np.random.Generator) -> tuple[list[list[float]], list[float]]:
    """The box of one referable object chosen at random, score 1."""
    visible = [o for o in objects if o["referable"]]
    if not visible:
        return [], []
    obj = visible[int(rng.integers(len(visible)))]
    return [[float(v) for v in obj["bbox"]]], [1.0]


def random_boxes(width: int, height: int, rng: np.random.Generator) -> tuple[list[list[float]], list[float]]:
    """One to three boxes with uniform corners inside the image and uniform scores."""
    boxes = []
    for _ in range(int(rng.integers(1, 4))):
        xs = np.sort(rng.uniform(0, width, 2))
        ys = np.sort(rng.uniform(0, height, 2))
        boxes.append([float(xs[0]), float(ys[0]), float(xs[1]), float(ys[1])])
    return boxes, [float(s) for s in rng.uniform(0, 1, len(boxes))]


def run_baseline(kind: str, rows: Iterable[dict], seed: int = 0,
                 known: KnownWords | None = None) -> Iterator[PredictionRecord]:
    """Predictions of baseline `kind` for every expression of the scene `rows` (`known`: the
    words name-only knows, default all of the engine's).

    `rows` are dataset rows with at least `ROW_COLUMNS` (images are not needed).
    """
    if kind not in BASELINES:
        raise GcmpError(f"unknown baseline '{kind}' (choose from {', '.join(BASELINES)})")
    for row in rows:
        for k, expr in enumerate(row["expressions"]):
            rng = _rng(seed, row["scene_id"], k)
            if kind == "name-only":
                boxes, scores = name_only(expr["text"], row["objects"], known)
            elif kind == "random-object":
                boxes, scores = random_object(row["objects"], rng)
            else:
                boxes, scores = random_boxes(row["width"], row["height"], rng)
            yield PredictionRecord(row["scene_id"], k, boxes, scores, raw_text=kind)
