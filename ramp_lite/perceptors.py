"""Perceptors behind the robot API's `detect`: text query + observation -> pixel boxes.

- `oracle`: the simulator's ground truth. The query is read by the data engine's
  expression engine (`gcmp.data_gen.expressions.resolve`) on the environment's
  scene graph; boxes come from the segmentation render. Every query the codebase's
  programs ask is in the engine's language (VIMA-Bench's "all objects with the same
  profile as the Y" too: square or round outline seen from above,
  `gcmp.data_gen.scene_graph.SceneObject.profile`), so the data engine writes such
  expressions (with computed answers) for training too.
- `name-only`: the closed-vocabulary baseline of gcmp's evaluation
  (`gcmp.eval.baselines.name_only`): every object whose color, texture, shape or
  category words occur in the query; no relations, no knowledge. It knows every word of
  the data engine, level L3's held-out objects too.
- `name-only:DATA`: the same, knowing only the colours, textures, shapes and categories of
  dataset DATA's training objects (`training_vocabulary`): a closed-vocabulary detector
  trained on the data a GCMP was trained on, which cannot name what was held out of it.
- `gcmp:CKPT`: a trained GCMP checkpoint, `GCMP.from_pretrained(CKPT).predict(...)`
  on the RGB image, boxes sorted by score; a `locate` point that shows only table in the depth
  image is moved onto the body nearest to it within `SNAP_PX` px (`on_surface`).

`make_perceptor("oracle" | "name-only" | "name-only:DATA" | "gcmp:CKPT")` builds one by name.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from typing import Protocol

import numpy as np

from gcmp.data_gen import camera as camlib
from gcmp.data_gen.expressions import resolve
from gcmp.data_gen.scene_graph import SceneGraph
from gcmp.errors import GcmpError
from ramp_lite.api import Box, Point
from ramp_lite.env import RAISED_Z, Observation, inner_pixels, raised_pixels


SNAP_PX = 8  # how far (image px) GCMP's `locate` may move its point onto a body (docs/ramp_lite.md)


class PerceptionError(GcmpError):
    """The perceptor cannot answer a query (e.g. the oracle does not understand it)."""


class Perceptor(Protocol):
    """What the robot API asks for. A perceptor may also have `locate(query, obs) -> Point | None`
    (default: the centre of the first box)."""

    name: str

    def detect(self, query: str, obs: Observation) -> list[Box]:
        """Boxes of the objects matching `query`, best first; [] when none."""


def _box(graph: SceneGraph, i: int) -> Box | None:
    bbox = graph.by_id(i).bbox
    return None if bbox is None else Box(*bbox)


class OraclePerceptor:
    """Ground truth through the expression engine; see the module docstring."""

    name = "oracle"

    def ids(self, query: str, graph: SceneGraph) -> list[int]:
        """Object ids `query` refers to on `graph`."""
        ids = resolve(query, graph)
        if ids is None:
            raise PerceptionError(f"oracle perceptor: the query '{query}' is not understood")
        return [i for i in ids if graph.by_id(i).referable]

    def detect(self, query: str, obs: Observation) -> list[Box]:
        graph = obs.graph
        return [b for b in (_box(graph, i) for i in self.ids(query, graph)) if b is not None]

    def locate(self, query: str, obs: Observation) -> Point | None:
        """The visible point (mask interior) of the first object `query` refers to."""
        for i in self.ids(query, obs.graph):
            point = obs.graph.by_id(i).point
            if point is not None:
                return Point(*point)
        return None


class NameOnlyPerceptor:
    """Closed vocabulary: objects named by the query's attribute words (gcmp's evaluation baseline),
    of all the engine's words or, with `known` (`gcmp.eval.baselines.KnownWords`), of those only."""

    def __init__(self, known=None, name: str = "name-only"):
        self.known, self.name = known, name

    def detect(self, query: str, obs: Observation) -> list[Box]:
        from gcmp.eval.baselines import name_only

        objects = [{"name": o.name, "shape": o.shape, "category": o.category, "color": o.color, "texture": o.texture,
                    "referable": o.referable, "bbox": o.bbox} for o in obs.graph.objects]
        boxes, scores = name_only(query, objects, self.known)
        return [Box(*b, score=s) for b, s in zip(boxes, scores)]

    def locate(self, query: str, obs: Observation) -> Point | None:
        """The visible point of the object of the first box (the baseline's boxes are the true ones)."""
        boxes = self.detect(query, obs)
        if not boxes:
            return None
        first = (boxes[0].x1, boxes[0].y1, boxes[0].x2, boxes[0].y2)
        for o in obs.graph.objects:
            if o.bbox == first and o.point is not None:
                return Point(*o.point)
        return boxes[0].center


class GCMPPerceptor:
    """A trained GCMP checkpoint answering the programs' queries from the camera image.

    The model gets what it was trained on: the environment's RGB image, resized and
    normalised by the model's own `preprocess` (as in training), and the query as the data
    engine writes expressions (`model_query`). `detect` asks for boxes and returns them best
    score first; an answer without boxes (the model said "none") is `[]`, so a program's own
    no-target path runs. `locate` asks for a point, the way the model was trained to point
    at a graspable spot inside the object's mask; where that point shows only table in the
    depth image, it goes to the body nearest to it within `snap` px, 2 px inside where it can
    (`on_surface`): a point one or two pixels beside a letter's thin stroke or a ring's band is
    met on its body, as the robot meets a box on its body (`TabletopEnv.grasp_point`). `snap=0`
    keeps the model's point as it is.
    """

    def __init__(self, checkpoint: str, catalogue=None, snap: int = SNAP_PX):
        from gcmp.model import GCMP

        if isinstance(snap, bool) or not isinstance(snap, int) or snap < 0:
            raise GcmpError(f"perceptor 'gcmp:{checkpoint}': snap must be a whole number of pixels >= 0, got {snap!r}")
        self.snap = snap
        self.name = f"gcmp:{checkpoint}"
        self.forms = written_forms(catalogue)  # the engine's capitals, for `model_query`
        self.model = GCMP.from_pretrained(checkpoint)  # a missing or corrupt folder is a GcmpError naming it

    def _predict(self, query: str, obs: Observation, mode: str):
        (pred,) = self.model.predict([obs.image], [model_query(query, self.forms)], mode=mode)
        return pred

    def detect(self, query: str, obs: Observation) -> list[Box]:
        pred = self._predict(query, obs, "box")
        ranked = sorted(zip(pred.scores, pred.boxes), key=lambda sb: -float(sb[0]))
        return [Box(*(float(v) for v in box[:4]), score=float(score)) for score, box in ranked]

    def locate(self, query: str, obs: Observation) -> Point | None:
        pred = self._predict(query, obs, "point")
        if not pred.points:
            return None
        best = max(range(len(pred.points)), key=lambda i: float(pred.scores[i]) if i < len(pred.scores) else 0.0)
        point = Point(*(float(v) for v in pred.points[best][:2]))
        return on_surface(point, obs, self.snap)


def on_surface(point: Point, obs: Observation, radius: float) -> Point:
    """`point`, or where it shows only table in `obs`'s depth image (as the robot reads it:
    `gcmp.data_gen.camera.pixel_to_world`), a pixel within `radius` px of the body nearest to it: of
    the raised pixels (`ramp_lite.env.raised_pixels`) connected to the nearest one, the nearest that
    lies 2 px inside them (`ramp_lite.env.inner_pixels`), else that nearest raised pixel itself;
    `point` when nothing within `radius` px is raised."""
    from scipy import ndimage

    if radius <= 0 or camlib.pixel_to_world(obs.camera, obs.depth, (point.x, point.y))[2] > RAISED_Z:
        return point
    h, w = obs.depth.shape
    r = int(math.ceil(radius)) + 3  # 3 px beyond the radius, so that the 2 px test sees past it
    x0, y0 = int(point.x), int(point.y)
    ys, xs = np.mgrid[max(y0 - r, 0):min(y0 + r, h - 1) + 1, max(x0 - r, 0):min(x0 + r, w - 1) + 1]
    if xs.size == 0:
        return point
    raised = raised_pixels(obs.depth, obs.camera, xs, ys)
    d = np.hypot(xs - point.x, ys - point.y)
    near = np.where(raised & (d <= radius), d, np.inf)
    k = np.unravel_index(int(np.argmin(near)), d.shape)
    if not np.isfinite(near[k]):
        return point
    labels, _ = ndimage.label(raised, structure=np.ones((3, 3), bool))
    inside = np.where(inner_pixels(labels == labels[k], border_inside=True) & (d <= radius), d, np.inf)
    j = np.unravel_index(int(np.argmin(inside)), d.shape)
    k = j if np.isfinite(inside[j]) else k
    return Point(float(xs[k]), float(ys[k]))


def model_query(query: str, forms: "WrittenForms | None" = None) -> str:
    """A program's query in the data engine's written form: single spaces, no surrounding quotes
    or end punctuation, a leading capital of the first word lowered ("The red block." -> "the
    red block"), and the capitals the engine writes put back ("the letter v" -> "the letter V",
    "something i can eat" -> "something I can eat": the planner's rewriter lowers instructions,
    and the model's tokenizer tells "v" from "V"), after `forms` (default: `written_forms()`)."""
    text = " ".join(query.split()).strip("\"'").rstrip(".!?;,").strip()
    first, _, rest = text.partition(" ")
    if first[:1].isupper() and first[1:].islower():
        first = first.lower()
    return (forms or _default_forms()).restore(f"{first} {rest}".strip())


class WrittenForms:
    """The phrases the data engine writes with a capital ("letter V", "L-block", "something I can
    eat"), with their plurals: the engine's vocabulary and the shape words of a catalogue."""

    def __init__(self, phrases):
        self.written = {p.lower(): p for p in sorted(phrases) if p != p.lower()}
        alternatives = "|".join(re.escape(p) for p in sorted(self.written, key=lambda p: (-len(p), p)))
        self.pattern = re.compile(rf"(?<![\w-])(?:{alternatives})(?![\w-])", re.IGNORECASE) if alternatives else None

    def restore(self, text: str) -> str:
        """`text` with each such phrase, matched case-blind as whole words, in its written form."""
        return self.pattern.sub(lambda m: self.written[m.group(0).lower()], text) if self.pattern else text


def written_forms(catalogue=None) -> WrittenForms:
    """The written forms of the engine's vocabulary and `catalogue`'s shapes (default: built-in)."""
    from gcmp.data_gen.catalogue import Catalogue
    from gcmp.data_gen.templates import load_templates

    vocab = load_templates().vocab
    cat = catalogue if catalogue is not None else Catalogue.load()
    nouns = [w for table in (vocab.words.get("shape", {}), vocab.words.get("category", {})) for ws in table.values()
             for w in ws] + [a.shape for a in cat.assets.values()]
    phrases = {w for table in vocab.words.values() for ws in table.values() for w in ws}
    phrases |= set(nouns) | {vocab.plural(w) for w in nouns}
    phrases |= {w for forms in vocab.facts.values() for ws in forms.values() for w in ws}
    return WrittenForms(phrases)


@lru_cache(maxsize=1)
def _default_forms() -> WrittenForms:
    return written_forms()


PERCEPTORS = ("oracle", "name-only", "name-only:DATA", "gcmp:CKPT")


def make_perceptor(spec: str, catalogue=None, snap: int = SNAP_PX) -> Perceptor:
    """`oracle`, `name-only`, `name-only:DATA` (a dataset folder, whose training objects' words it
    knows) or `gcmp:CKPT` (a checkpoint folder; `catalogue`: the suite's assets, whose shape words
    GCMP's queries are written with; `snap`: see `GCMPPerceptor`)."""
    if spec == "oracle":
        return OraclePerceptor()
    if spec == "name-only":
        return NameOnlyPerceptor()
    if spec.startswith("name-only:") and len(spec) > 10:
        from gcmp.eval.baselines import training_vocabulary

        try:
            return NameOnlyPerceptor(training_vocabulary(spec[10:]), name=spec)
        except GcmpError as exc:
            raise GcmpError(f"perceptor '{spec}': {exc}") from None
    if spec.startswith("gcmp:") and len(spec) > 5:
        return GCMPPerceptor(spec[5:], catalogue, snap)
    raise GcmpError(f"unknown perceptor '{spec}' (choose {', '.join(PERCEPTORS)})")
