"""The referring-expression engine: programs on the scene graph, text from templates.

For each expression the engine draws whether it has no target, several or one
(`no_target_rate`, `multi_target_rate`), then a reference type (`type_weights`) and a
template of that type (fewest uses so far first, see `Balancer`). The template's
builder lists the parameter choices the scene allows (descriptions of objects that
are there, anchors that one description names, relations, ordinals, facts), and
each candidate program runs on the scene graph under the margin and degeneracy
checks of `programs.py`. Among the candidates whose answer has the drawn number of
targets, the balancer prefers the answers (relation, target color and shape) used
least; the text is rendered from the template with synonyms and optional parts,
and kept only if its wording agrees with the number of targets and it reads back
through `parse` to the same answer. The referent set is always the program's output.

No object that is not referable is ever a target or an anchor, and an expression
has no target only when no object of the whole scene, referable or not, matches.
`resolve` reads the templates' language back into a program (ramp_lite's oracle
perceptor); `run_program` executes one.

Everything depends only on (graph, rng): candidates are listed in sorted order and
no choice iterates over a set.
"""

from __future__ import annotations

import abc
import collections
import functools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from gcmp.config import config_error
from gcmp.data_gen.lexicon import with_catalogue, word_clashes
from gcmp.data_gen.programs import Checks, Program, Rejected, dumps, execute_checked, run_program
from gcmp.data_gen.scene_graph import SceneGraph, SceneObject
from gcmp.data_gen.templates import (
    DESC_ATTRS, TYPES, Desc, Template, TemplateSet, Vocabulary, load_templates, normalize, splits_a_compound,
)
from gcmp.errors import GcmpError

__all__ = [
    "Balancer", "Expression", "ExpressionConfig", "ExpressionEngine", "resolve", "run_program",
]

# Attribute subsets that describe an object (size only where a builder contrasts sizes).
_DESC_SUBSETS = (
    ("shape",), ("color", "shape"), ("texture", "shape"), ("color",), ("texture",),
    ("color", "texture"), ("color", "texture", "shape"),
)
_SIZE_SUBSETS = (("size", "shape"), ("size", "color", "shape"))
_SAME_ATTRS = ("color", "shape", "texture", "profile")
_VOCAB_KINDS = ("color", "texture", "size", "shape")
# Valid candidates collected before the balancer picks one: enough choice to balance
# answers without running every candidate of a crowded scene.
_POOL = 8
_CACHE_SCENES = 256
# Renderings (synonyms, optional parts) tried for one program before it is given up.
_RENDER_TRIES = 4
_PLAIN = "plain"  # the texture that is never said


@dataclass
class ExpressionConfig:
    """How many referring expressions to make per scene and how strict to be.

    Args:
        per_scene: expressions per scene (fewer when the scene cannot support more).
        type_weights: relative frequency of each reference type (simple, attribute,
            spatial, knowledge); a type with weight 0 is never produced.
        template_weights: per template id, a factor (default 1) on how often it is drawn among
            its type's templates, on top of the balancer's preference for the least used; 0: never
            (0 on every template of a type removes the type, as its type weight 0 would). Where a
            weighted template cannot answer, the draw stays within its type, so the types' shares
            stay close to the unweighted ones. For templates that only some scenes can answer
            (`spatial_on_top` needs a stack).
        no_target_rate: fraction of expressions about something that is not there.
        multi_target_rate: fraction of expressions with two or more referents.
        spatial_margin: metres by which left/right (camera x), front/behind (depth along
            the table), ordinal neighbours and between edges must be apart to be asked.
        nearest_ratio: the second-nearest object must be this many times farther than
            the nearest.
        between_width: half-width of the "between" region, as a fraction of the
            distance of the two anchors.
        max_tries: template draws per expression before the expression is skipped.
        max_candidates: parameter choices run per template draw.
    """

    per_scene: int = 8
    type_weights: dict[str, float] = field(
        default_factory=lambda: {"simple": 1.0, "attribute": 1.0, "spatial": 1.0, "knowledge": 1.0})
    template_weights: dict[str, float] = field(default_factory=dict)
    no_target_rate: float = 0.1
    multi_target_rate: float = 0.2
    spatial_margin: float = 0.03
    nearest_ratio: float = 1.3
    between_width: float = 0.5
    max_tries: int = 20
    max_candidates: int = 48

    def validate(self) -> None:
        """Check ranges; errors name the key under `expressions.`."""
        if self.per_scene < 0:
            raise config_error("expressions.per_scene", "must be >= 0")
        if not self.type_weights:
            raise config_error("expressions.type_weights", f"is empty; give weights for {', '.join(TYPES)}")
        for name, weight in self.type_weights.items():
            if name not in TYPES:
                raise config_error(f"expressions.type_weights.{name}",
                                   f"unknown type (known: {', '.join(TYPES)})")
            if not weight >= 0:
                raise config_error(f"expressions.type_weights.{name}", f"must be >= 0, got {weight}")
        if sum(self.type_weights.values()) <= 0:
            raise config_error("expressions.type_weights", "all weights are 0")
        for name, weight in self.template_weights.items():
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0 <= weight < math.inf:
                raise config_error(f"expressions.template_weights.{name}", f"must be a number >= 0, got {weight!r}")
        for key in ("no_target_rate", "multi_target_rate"):
            value = getattr(self, key)
            if not 0.0 <= value <= 1.0:
                raise config_error(f"expressions.{key}", f"must be in [0, 1], got {value}")
        if self.no_target_rate + self.multi_target_rate > 1.0:
            raise config_error("expressions.multi_target_rate", "no_target_rate + multi_target_rate exceeds 1")
        if not self.spatial_margin >= 0:
            raise config_error("expressions.spatial_margin", "must be >= 0 (metres)")
        if not self.nearest_ratio >= 1:
            raise config_error("expressions.nearest_ratio", "must be >= 1")
        if not 0 < self.between_width:
            raise config_error("expressions.between_width", "must be > 0")
        if self.max_tries < 1:
            raise config_error("expressions.max_tries", "must be >= 1")
        if self.max_candidates < 1:
            raise config_error("expressions.max_candidates", "must be >= 1")


@dataclass(frozen=True)
class Expression:
    """One referring expression of a scene, as the dataset stores it."""

    text: str
    type: str
    relation: str
    target_ids: list[int]
    template: str
    program: str  # JSON


class Balancer:
    """Use counts of templates and answers; choices are weighted by inverse frequency.

    The state is a plain count table updated in the order of choices, so it is
    deterministic given the rng. `generate` makes one per scene unless the caller
    passes one to share across scenes processed in a fixed order (e.g. one chunk);
    a shared one also carries multi- and no-target draws that a scene could not
    answer (`owed=<mode>`) to later scenes, so the configured rates are met.
    """

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def choose(self, rng: np.random.Generator, keys: list[list[str]], prior: list[float] | None = None) -> int:
        """Index of one option, drawn with weight prod(1 / (1 + uses)) over its keys, times the
        option's `prior` where given (positive)."""
        weights = np.array([math.prod(1.0 / (1 + self.counts.get(k, 0)) for k in ks) for ks in keys])
        if prior is not None:
            weights = weights * np.asarray(prior, dtype=float)
        return int(rng.choice(len(keys), p=weights / weights.sum()))

    def record(self, keys: Iterable[str]) -> None:
        """Count one use of each key."""
        for k in keys:
            self.counts[k] = self.counts.get(k, 0) + 1


# ---------------------------------------------------------------------------- programs


_SCENE: Program = {"op": "scene"}


def _filter(desc: Desc, inner: Program = _SCENE) -> Program:
    return {"op": "filter", "where": dict(desc), "in": inner} if desc else inner


def _the(desc: Desc) -> Program:
    return {"op": "unique", "in": _filter(desc)}


def _unique(node: Program) -> Program:
    return {"op": "unique", "in": node}


def _attrs(desc: Desc) -> str:
    return "_".join(a for a, _ in desc)


def _has(o: SceneObject, attr: str) -> bool:
    """Whether `o` has a value of `attr` worth comparing to ("the same pattern as" a plain object: no)."""
    return not (attr == "texture" and o.texture == _PLAIN)


class _Scene:
    """What builders need to know about one scene, computed once."""

    def __init__(self, graph: SceneGraph, vocab: Vocabulary, known_facts: list[str],
                 known_categories: list[str], unseen: Iterable[tuple[str, str]] = (),
                 implied_colors: dict[str, str] | None = None, vocab_key: tuple = ()):
        self.graph = graph
        self.unseen = frozenset((("color", c), ("shape", s)) for s, c in unseen)
        self.vocab = vocab
        self.vocab_key = vocab_key  # the engine's cache key of `vocab` (its parse patterns)
        self.implied_colors = implied_colors or {}
        self.report: collections.Counter = collections.Counter()  # texts dropped, by reason
        self._matches: dict[Desc, tuple[int, ...]] = {}
        self.memo: dict = {}  # the executor's filter cache for this graph
        self._visible: dict[Desc, frozenset[int]] = {}
        self._candidates: dict[tuple, list[dict[str, Any]]] = {}
        ref = graph.referable
        self.unique_descs: dict[int, list[Desc]] = {}
        classes: dict[Desc, None] = {(): None}
        for o in ref:
            for subset in _DESC_SUBSETS:
                if self.says_too_much(o, subset):
                    continue
                desc = tuple((a, getattr(o, a)) for a in DESC_ATTRS if a in subset)
                classes[desc] = None
                if self.matches(desc) == (o.id,):
                    self.unique_descs.setdefault(o.id, []).append(desc)
        self.classes: list[Desc] = sorted(classes)
        self.anchors: list[int] = sorted(self.unique_descs)
        self.owner = {d: i for i, ds in self.unique_descs.items() for d in ds}
        objects = graph.objects
        self.colors = sorted({o.color for o in objects} | set(vocab.words["color"]))
        self.textures = sorted(({o.texture for o in objects} | set(vocab.words["texture"])) - {"plain"})
        self.shapes = sorted({o.shape for o in objects})
        self.facts = [f for f in known_facts if any(f in o.facts for o in ref)]
        self.absent_facts = [f for f in known_facts if not any(f in o.facts for o in objects)]
        self.categories = [c for c in known_categories if any(o.category == c for o in ref)]
        self.absent_categories = [c for c in known_categories if not any(o.category == c for o in objects)]

    def says_too_much(self, o: SceneObject, subset: Iterable[str]) -> bool:
        """Whether describing `o` by `subset` names a texture it lacks or a color its name implies."""
        return ("texture" in subset and o.texture == _PLAIN) or (
            "color" in subset and "shape" in subset and self.implied_colors.get(o.shape) == o.color)

    def matches(self, desc: Desc) -> tuple[int, ...]:
        """Ids of all objects (referable or not) that fit `desc`."""
        if desc not in self._matches:
            self._matches[desc] = tuple(
                o.id for o in self.graph.objects if all(getattr(o, a) == v for a, v in desc))
        return self._matches[desc]

    def others(self, desc: Desc, *exclude: int) -> int:
        """How many referable objects fit `desc`, not counting `exclude`."""
        if desc not in self._visible:
            self._visible[desc] = frozenset(i for i in self.matches(desc) if self.graph.objects[i].referable)
        visible = self._visible[desc]
        return len(visible) - sum(1 for i in exclude if i in visible)

    def candidates(self, builder: "_Builder", mode: str, template: Template) -> list[dict[str, Any]]:
        """The builder's parameter choices on this scene (listed once per scene)."""
        key = (template.builder, mode, template.slots)
        if key not in self._candidates:
            self._candidates[key] = builder.candidates(self, mode, template)
        return self._candidates[key]

    def anchor_desc(self, object_id: int) -> Desc:
        """The simplest description that names only this object (shape first, then color and shape...)."""
        return self.unique_descs[object_id][0]

    def absent_descs(self) -> list[Desc]:
        """Descriptions no object of the scene fits, built from the scene's own shapes.

        (shape, color) pairs held out of this split are never named, not even as absent.
        """
        out: list[Desc] = []
        for shape in self.shapes:
            out += [d for d in ((("color", c), ("shape", shape)) for c in self.colors) if d not in self.unseen]
            out += [(("texture", t), ("shape", shape)) for t in self.textures]
        out += [(("color", c),) for c in self.colors]
        out += [(("texture", t),) for t in self.textures]
        return [d for d in out if not self.matches(d)]


class _Builder(abc.ABC):
    """Lists a template family's parameter choices on a scene and turns them into programs.

    `modes`: the answer sizes it can produce ("none", "single", "multi"); `slot_sets`:
    the slot combinations its templates may use.
    """

    modes: tuple[str, ...] = ("single",)
    slot_sets: tuple[frozenset[str], ...] = ()

    @abc.abstractmethod
    def candidates(self, scene: _Scene, mode: str, template: Template) -> list[dict[str, Any]]:
        """Parameter choices worth running on `scene` for `mode`, in a fixed order."""

    @abc.abstractmethod
    def program(self, p: dict[str, Any], between_width: float) -> Program:
        """The program of parameters `p`."""

    @abc.abstractmethod
    def relation(self, p: dict[str, Any]) -> str:
        """The dataset's `relation` field for parameters `p`."""

    def slot_values(self, p: dict[str, Any]) -> dict[str, Any]:
        """The value of every slot a template of this builder may use."""
        d = p.get("desc", ())
        return {
            "target": d, "targets": d, "anchor": p.get("anchor"), "anchor2": p.get("anchor2"),
            "anchors": p.get("anchors"), "attr": p.get("attr"), "rel": p.get("rel"),
            "ord": p.get("k"), "side": p.get("side"), "extreme": p.get("side"), "count": p.get("n"),
            "fact_np": p.get("fact"), "fact_vp": p.get("fact"), "category": p.get("category"),
            "categories": p.get("category"),
        }

    def from_slots(self, s: dict[str, Any]) -> dict[str, Any]:
        """Parameters from parsed slot values (the inverse of `slot_values`)."""
        p: dict[str, Any] = {}
        if "target" in s or "targets" in s:
            p["desc"] = s.get("target", s.get("targets"))
        for key in ("anchor", "anchor2", "anchors", "attr", "rel", "side", "category"):
            if key in s:
                p[key] = s[key]
        if "categories" in s:
            p["category"] = s["categories"]
        if "extreme" in s:
            p["side"] = s["extreme"]
        if "ord" in s:
            p["k"] = s["ord"]
        if "count" in s:
            p["n"] = s["count"]
        for key in ("fact_np", "fact_vp"):
            if key in s:
                p["fact"] = s[key]
        return p


def _slots(*names: str) -> frozenset[str]:
    return frozenset(names)


class _UniqueDesc(_Builder):
    """'the red block': attribute words that name one object (or nothing)."""

    modes = ("single", "none")
    slot_sets = (_slots("target"),)

    def candidates(self, scene, mode, template):
        if mode == "none":
            return [{"desc": d} for d in scene.absent_descs()]
        return [{"desc": d} for i in scene.anchors for d in scene.unique_descs[i]]

    def program(self, p, between_width):
        if not p["desc"]:
            raise ValueError("a description needs at least one word")
        return _the(p["desc"])

    def relation(self, p):
        return "name" if _attrs(p["desc"]) == "shape" else _attrs(p["desc"])


class _SizeDesc(_UniqueDesc):
    """'the large star': the size is what tells two objects apart."""

    modes = ("single",)
    slot_sets = (_slots("target"), _slots("size", "targets"))

    def candidates(self, scene, mode, template):
        out = []
        for o in scene.graph.referable:
            for subset in _SIZE_SUBSETS:
                if scene.says_too_much(o, subset):
                    continue
                desc = tuple((a, getattr(o, a)) for a in DESC_ATTRS if a in subset)
                unsized = desc[1:]
                if scene.matches(desc) == (o.id,) and sum(
                        scene.graph.by_id(i).referable for i in scene.matches(unsized)) >= 2:
                    out.append({"desc": desc})
        return out

    def slot_values(self, p):
        values = super().slot_values(p)
        values["size"] = dict(p["desc"])["size"]
        values["targets"] = tuple(kv for kv in p["desc"] if kv[0] != "size")
        return values

    def from_slots(self, s):
        p = super().from_slots(s)
        if "size" in s:
            p["desc"] = tuple(sorted((("size", s["size"]),) + tuple(s["targets"]),
                                     key=lambda kv: DESC_ATTRS.index(kv[0])))
        return p

    def relation(self, p):
        return "size"


class _AllDesc(_Builder):
    """'every striped object', 'all the cubes': a whole attribute class."""

    modes = ("single", "multi", "none")
    slot_sets = (_slots("target"), _slots("targets"))

    def candidates(self, scene, mode, template):
        if mode == "none":
            return [{"desc": d} for d in scene.absent_descs()]
        return [{"desc": d} for d in scene.classes if d]

    def program(self, p, between_width):
        if not p["desc"]:
            raise ValueError("'all objects' names no attribute")
        return _filter(p["desc"])

    def relation(self, p):
        return "all_" + _attrs(p["desc"])


class _CountDesc(_Builder):
    """'the two green objects'."""

    modes = ("multi",)
    slot_sets = (_slots("count", "targets"),)

    def candidates(self, scene, mode, template):
        top = len(scene.vocab.counts) + 1
        return [{"desc": d, "n": len(scene.matches(d))} for d in scene.classes
                if d and 2 <= len(scene.matches(d)) <= top]

    def program(self, p, between_width):
        return {"op": "count", "n": p["n"], "in": _filter(p["desc"])}

    def relation(self, p):
        return "count"


class _SameAll(_Builder):
    """'all objects with the same color as the blue cube'."""

    modes = ("single", "multi", "none")
    slot_sets = (_slots("attr", "anchor"),)

    def candidates(self, scene, mode, template):
        return [{"attr": a, "anchor": scene.anchor_desc(i)} for a in _SAME_ATTRS for i in scene.anchors
                if _has(scene.graph.by_id(i), a)]

    def program(self, p, between_width):
        return {"op": "same", "attr": p["attr"], "anchor": _the(p["anchor"]), "in": _SCENE}

    def relation(self, p):
        return "same_" + p["attr"]


class _SameOne(_SameAll):
    """'the sphere with the same color as the cube'."""

    modes = ("single", "none")
    slot_sets = (_slots("target", "attr", "anchor"),)

    def candidates(self, scene, mode, template):
        need = 1 if mode == "none" else 2
        return [{"attr": a, "anchor": scene.anchor_desc(i), "desc": d}
                for a in _SAME_ATTRS for i in scene.anchors if _has(scene.graph.by_id(i), a) for d in scene.classes
                if a not in dict(d) and scene.others(d, i) >= need]

    def program(self, p, between_width):
        return _unique({"op": "same", "attr": p["attr"], "anchor": _the(p["anchor"]),
                        "in": _filter(p["desc"])})


class _Relate(_Builder):
    """'the block left of the cup'."""

    modes = ("single", "none")
    slot_sets = (_slots("target", "rel", "anchor"),)
    rels = ("left_of", "right_of", "in_front_of", "behind")

    def candidates(self, scene, mode, template):
        # a relation must leave out a candidate (degeneracy): one more than the answer
        need = 1 if mode == "none" else 2 if mode == "single" else 3
        return [{"rel": r, "desc": d, "anchor": scene.anchor_desc(i)}
                for r in self.rels for i in scene.anchors for d in scene.classes
                if scene.others(d, i) >= need]

    def program(self, p, between_width):
        return _unique(self._relate(p))

    @staticmethod
    def _relate(p):
        return {"op": "relate", "rel": p["rel"], "anchor": _the(p["anchor"]), "in": _filter(p["desc"])}

    def relation(self, p):
        return p["rel"]


class _RelateAll(_Relate):
    """'all the blocks left of the cup'."""

    modes = ("single", "multi", "none")
    slot_sets = (_slots("targets", "rel", "anchor"), _slots("target", "rel", "anchor"))

    def program(self, p, between_width):
        return self._relate(p)


class _OnTop(_Builder):
    """'the object on top of the red block': stacked objects (ramp_lite's scenes have them)."""

    slot_sets = (_slots("target", "anchor"),)

    def candidates(self, scene, mode, template):
        return [{"desc": d, "anchor": scene.anchor_desc(i)} for i in scene.anchors for d in scene.classes
                if scene.others(d, i) >= 1]

    def program(self, p, between_width):
        return _unique({"op": "on_top", "anchor": _the(p["anchor"]), "in": _filter(p["desc"])})

    def relation(self, p):
        return "on_top"


class _Nearest(_Builder):
    """'the block nearest to the cup'."""

    slot_sets = (_slots("target", "anchor"),)

    def candidates(self, scene, mode, template):
        return [{"desc": d, "anchor": scene.anchor_desc(i)} for i in scene.anchors for d in scene.classes
                if scene.others(d, i) >= 2]

    def program(self, p, between_width):
        return {"op": "nearest", "anchor": _the(p["anchor"]), "in": _filter(p["desc"])}

    def relation(self, p):
        return "nearest"


class _Ordinal(_Builder):
    """'the second block from the left', 'the leftmost cube'."""

    slot_sets = (_slots("ord", "target", "side"), _slots("extreme", "target"))

    def candidates(self, scene, mode, template):
        top = len(scene.vocab.ordinals) if "ord" in template.slots else 1
        return [{"desc": d, "k": k, "side": side} for side in ("left", "right") for d in scene.classes
                for k in range(1, min(top, len(scene.matches(d))) + 1) if len(scene.matches(d)) >= 2]

    def from_slots(self, s):
        p = super().from_slots(s)
        p.setdefault("k", 1)
        return p

    def program(self, p, between_width):
        return {"op": "ordinal", "k": p["k"], "side": p["side"], "in": _filter(p["desc"])}

    def relation(self, p):
        return "ordinal_" + p["side"]


class _Between(_Builder):
    """'the cube between the ball and the cup'."""

    modes = ("single", "none")
    slot_sets = (_slots("target", "anchor", "anchor2"),)

    def candidates(self, scene, mode, template):
        pairs = [(i, j) for i in scene.anchors for j in scene.anchors if i < j]
        need = 1 if mode == "none" else 2
        return [{"desc": d, "anchor": scene.anchor_desc(i), "anchor2": scene.anchor_desc(j)}
                for i, j in pairs for d in scene.classes if scene.others(d, i, j) >= need]

    def program(self, p, between_width):
        return _unique({"op": "between", "anchors": [_the(p["anchor"]), _the(p["anchor2"])],
                        "width": between_width, "in": _filter(p["desc"])})

    def relation(self, p):
        return "between"


class _Middle(_Builder):
    """'the block in the middle' (of an odd row of blocks)."""

    slot_sets = (_slots("target"),)

    def candidates(self, scene, mode, template):
        return [{"desc": d} for d in scene.classes if len(scene.matches(d)) >= 3 and len(scene.matches(d)) % 2]

    def program(self, p, between_width):
        return {"op": "middle", "in": _filter(p["desc"])}

    def relation(self, p):
        return "middle_of"


class _MiddleOf(_Middle):
    """'the yellow block in the middle of the blue blocks'."""

    slot_sets = (_slots("target", "anchors"),)

    def candidates(self, scene, mode, template):
        sets = [a for a in scene.classes if a and len(scene.matches(a)) >= 2 and len(scene.matches(a)) % 2 == 0]
        return [{"desc": d, "anchors": a} for a in sets for d in scene.classes if d != a]

    def program(self, p, between_width):
        return _unique({"op": "middle_of", "anchors": _filter(p["anchors"]), "in": _filter(p["desc"])})


class _FactAll(_Builder):
    """'something I can eat': every object with a catalogue fact."""

    modes = ("single", "multi", "none")
    slot_sets = (_slots("fact_np"), _slots("fact_vp"))

    def candidates(self, scene, mode, template):
        return [{"fact": f} for f in (scene.absent_facts if mode == "none" else scene.facts)]

    def program(self, p, between_width):
        return {"op": "knowledge", "fact": p["fact"], "in": _SCENE}

    def relation(self, p):
        return "affordance"


class _FactOne(_FactAll):
    """'the object that tightens screws'."""

    modes = ("single", "none")
    slot_sets = (_slots("fact_vp"),)

    def program(self, p, between_width):
        return _unique(super().program(p, between_width))


class _CategoryFactOne(_FactAll):
    """'the tool that tightens screws'."""

    modes = ("single", "none")
    slot_sets = (_slots("category", "fact_vp"),)

    def candidates(self, scene, mode, template):
        facts = scene.vocab.facts
        return [{"category": c, "fact": f} for c in scene.categories for f in sorted(facts)]

    def program(self, p, between_width):
        return _unique({"op": "knowledge", "fact": p["fact"], "in": _filter((("category", p["category"]),))})


class _CategoryAll(_Builder):
    """'all the tools': category reasoning."""

    modes = ("single", "multi", "none")
    slot_sets = (_slots("categories"),)

    def candidates(self, scene, mode, template):
        return [{"category": c} for c in (scene.absent_categories if mode == "none" else scene.categories)]

    def program(self, p, between_width):
        return _filter((("category", p["category"]),))

    def relation(self, p):
        return "category"


class _CategoryOne(_CategoryAll):
    """'the fruit'."""

    modes = ("single", "none")
    slot_sets = (_slots("category"),)

    def program(self, p, between_width):
        return _unique(super().program(p, between_width))


BUILDERS: dict[str, _Builder] = {
    "unique_desc": _UniqueDesc(), "size_desc": _SizeDesc(), "all_desc": _AllDesc(),
    "count_desc": _CountDesc(), "same_all": _SameAll(), "same_one": _SameOne(),
    "relate": _Relate(), "relate_all": _RelateAll(), "on_top": _OnTop(), "nearest": _Nearest(),
    "ordinal": _Ordinal(),
    "between": _Between(), "middle": _Middle(), "middle_of": _MiddleOf(), "fact_all": _FactAll(),
    "fact_one": _FactOne(), "category_fact_one": _CategoryFactOne(), "category_one": _CategoryOne(),
    "category_all": _CategoryAll(),
}


def _mode_of(ids: list[int]) -> str:
    return "none" if not ids else "single" if len(ids) == 1 else "multi"


# ---------------------------------------------------------------------------- engine


class ExpressionEngine:
    """Generates referring expressions for scene graphs and reads them back.

    Every text the engine writes agrees in number with its answer (`wording_problem`) and
    reads back through `parse` to exactly the program's answer; a rendering that does not
    is dropped and another one (or another program) is tried. `generate(report=...)`
    counts what was dropped.

    Args:
        cfg: the expression config.
        templates_path: a templates YAML (default: the packaged `assets/templates.yaml`).
        catalogue: the asset catalogue the scenes come from. With it the vocabulary knows
            every catalogue value up front (one set of parse patterns for all its scenes),
            the lexicon is checked (no word names a shape and a category or fact:
            `lexicon.word_clashes`), and a color the shape's name implies ("the orange
            orange": oranges come in one color) is never said.
    """

    def __init__(self, cfg: ExpressionConfig | None = None, templates_path: str | Path | None = None,
                 catalogue: Any = None):
        self.cfg = cfg if cfg is not None else ExpressionConfig()
        self.cfg.validate()
        self.templates: TemplateSet = load_templates(templates_path)
        for t in self.templates.templates:
            builder = BUILDERS.get(t.builder)
            where = f"{self.templates.path}: template {t.id}"
            if builder is None:
                raise GcmpError(f"{where}: unknown builder {t.builder!r} (known: {', '.join(sorted(BUILDERS))})")
            if frozenset(t.slots) not in builder.slot_sets:
                expected = " or ".join("{" + "} {".join(sorted(s)) + "}" for s in builder.slot_sets)
                raise GcmpError(f"{where}: builder {t.builder} needs the slots {expected}, got {list(t.slots)}")
        known = set(self.template_ids())
        for tid in self.cfg.template_weights:
            if tid not in known:
                raise config_error(f"expressions.template_weights.{tid}",
                                   f"unknown template (known: {', '.join(self.template_ids())})")
        self.checks = Checks(self.cfg.spatial_margin, self.cfg.nearest_ratio)
        vocab = self.templates.vocab
        self.implied_colors: dict[str, str] = {}
        if catalogue is not None:
            vocab = with_catalogue(vocab, catalogue)
            clashes = word_clashes(vocab, catalogue)
            if clashes:
                raise GcmpError(f"{self.templates.path} with the catalogue: {clashes[0]}")
            colors: dict[str, set[str]] = {}
            for asset in catalogue.assets.values():
                colors.setdefault(asset.shape, set()).update(asset.colors)
            self.implied_colors = {shape: next(iter(c)) for shape, c in sorted(colors.items()) if len(c) == 1}
        self.base_vocab: Vocabulary = vocab
        # per set of scene values the base vocabulary lacks (bounded: a long run sees many scenes)
        self._vocabs: dict[tuple, Vocabulary] = {}
        self._patterns: dict[tuple, list[re.Pattern]] = {}

    def template_ids(self) -> list[str]:
        """Every template id, in file order."""
        return [t.id for t in self.templates.templates]

    def templates_of_type(self, type_: str) -> list[str]:
        """Template ids of one reference type."""
        return [t.id for t in self.templates.templates if t.type == type_]

    def _vocab_key(self, graph: SceneGraph) -> tuple:
        """Per attribute kind, the graph's values the base vocabulary has no words for."""
        words = self.base_vocab.words
        return tuple(
            tuple(sorted({v for v in (getattr(o, kind) for o in graph.objects)
                          if v not in words[kind] and not (kind == "texture" and v == _PLAIN)}))
            for kind in _VOCAB_KINDS)

    def vocabulary(self, graph: SceneGraph) -> Vocabulary:
        """The vocabulary extended by the attribute values of `graph`'s objects."""
        return self._vocabulary(self._vocab_key(graph))

    def _vocabulary(self, key: tuple) -> Vocabulary:
        if not any(key):
            return self.base_vocab
        if key not in self._vocabs:
            if len(self._vocabs) >= _CACHE_SCENES:
                self._vocabs.clear()
            vocab = self.base_vocab
            for kind, values in zip(_VOCAB_KINDS, key):
                vocab = vocab.with_values(kind, values)
            self._vocabs[key] = vocab
        return self._vocabs[key]

    def _allowed(self, allowed: Iterable[str] | None) -> list[Template]:
        if allowed is None:
            return list(self.templates.templates)
        allowed = list(allowed)
        known = set(self.template_ids())
        for tid in allowed:
            if tid not in known:
                raise GcmpError(f"unknown template id {tid!r} (known: {', '.join(self.template_ids())})")
        return [t for t in self.templates.templates if t.id in allowed]

    def generate(self, graph: SceneGraph, rng: np.random.Generator,
                 allowed_templates: Iterable[str] | None = None,
                 balancer: Balancer | None = None,
                 unseen_combos: Iterable[tuple[str, str]] = (),
                 report: collections.Counter | None = None) -> list[Expression]:
        """Up to `cfg.per_scene` expressions about `graph`, all choices drawn from `rng`.

        `allowed_templates` restricts the template ids (held-out splits); `balancer`
        carries usage counts across scenes when given (default: one per scene);
        `unseen_combos` are (shape, color) pairs held out of this split, which no-target
        expressions must not name either. `report`, when given, gets the counts of rendered
        texts that were dropped: `readback_dropped` (the text reads back to another answer)
        and `wording_dropped` (singular wording for several targets, "every thing").
        """
        cfg = self.cfg
        templates = self._allowed(allowed_templates)
        balancer = balancer if balancer is not None else Balancer()
        key = self._vocab_key(graph)
        scene = _Scene(graph, self._vocabulary(key), sorted(self.templates.vocab.facts),
                       sorted(self.templates.vocab.words["category"]), unseen_combos, self.implied_colors, key)
        out: list[Expression] = []
        seen: set[str] = set()
        impossible: set[str] = set()  # modes this scene has no answer for
        for _ in range(cfg.per_scene):
            u = rng.random()
            drawn = "none" if u < cfg.no_target_rate else (
                "multi" if u < cfg.no_target_rate + cfg.multi_target_rate else "single")
            mode = drawn
            if drawn == "single":
                # repay an earlier multi/no-target draw that had to become a single-target one
                mode = next((m for m in ("multi", "none") if m not in impossible
                             and balancer.counts.get(f"owed={m}", 0) > 0), "single")
            expr = None if mode in impossible else self._one(templates, mode, scene, rng, balancer, seen)
            if expr is None and mode != "single":
                # e.g. a scene where no two objects share anything has no multi-target answer
                impossible.add(mode)
                if mode == drawn:
                    balancer.record([f"owed={mode}"])
                expr = self._one(templates, "single", scene, rng, balancer, seen)
            elif expr is not None and mode != drawn:
                balancer.counts[f"owed={mode}"] -= 1
            if expr is not None:
                out.append(expr)
        if report is not None:
            report.update(scene.report)
        return out

    def _one(self, templates: list[Template], mode: str, scene: _Scene, rng: np.random.Generator,
             balancer: Balancer, seen: set[str]) -> Expression | None:
        """One expression with `mode`'s number of targets: a type, then a template of it."""
        cfg = self.cfg
        weight = cfg.template_weights
        options = [t for t in templates if mode in BUILDERS[t.builder].modes and weight.get(t.id, 1.0) > 0]
        ty, keep = None, False
        for _ in range(cfg.max_tries):
            # a template that failed for this expression is not drawn again for it
            types = [ty for ty in TYPES if cfg.type_weights.get(ty, 0.0) > 0
                     and any(t.type == ty for t in options)]
            if not types:
                return None
            # after a weighted template failed, its type is kept while it has templates left: a weight
            # moves draws between the templates of a type, not between types (a heavy template that
            # most scenes cannot answer would otherwise hand its type's draws to the other types)
            if not keep or ty not in types:
                weights = np.array([cfg.type_weights[ty] for ty in types])
                ty = types[int(rng.choice(len(types), p=weights / weights.sum()))]
            of_type = [t for t in options if t.type == ty]
            prior = [weight.get(t.id, 1.0) for t in of_type] if weight else None
            template = of_type[balancer.choose(rng, [[f"template={t.id}"] for t in of_type], prior)]
            expr = self._instantiate(template, mode, scene, rng, balancer, seen)
            if expr is not None:
                balancer.record([f"template={template.id}"])
                return expr
            options.remove(template)
            keep = weight.get(template.id, 1.0) != 1.0
        return None

    def _instantiate(self, template: Template, mode: str, scene: _Scene, rng: np.random.Generator,
                     balancer: Balancer, seen: set[str]) -> Expression | None:
        """One expression from `template` with `mode`'s number of targets, or None."""
        builder = BUILDERS[template.builder]
        candidates = scene.candidates(builder, mode, template)
        if not candidates:
            return None
        graph, width = scene.graph, self.cfg.between_width
        valid = []
        for index in rng.permutation(len(candidates))[: self.cfg.max_candidates]:
            params = candidates[int(index)]
            program = builder.program(params, width)
            try:
                ids = execute_checked(program, graph, self.checks, scene.memo)
            except Rejected:
                continue
            if _mode_of(ids) != mode or not all(graph.by_id(i).referable for i in ids):
                continue
            if dumps(program) in seen:
                continue
            valid.append((params, program, ids))
            if len(valid) >= _POOL:
                break
        keys = [self._answer_keys(builder.relation(p), ids, p, graph) for p, _, ids in valid]
        while valid:
            choice = balancer.choose(rng, keys)
            params, program, ids = valid[choice]
            params, program = self._vary_anchors(builder, params, program, ids, scene, rng)
            text = self._say(template, builder.slot_values(params), program, ids, scene, rng)
            if text is not None:
                balancer.record(keys[choice])
                seen.add(dumps(program))
                return Expression(text=text, type=template.type, relation=builder.relation(params),
                                  target_ids=list(ids), template=template.id, program=dumps(program))
            del valid[choice], keys[choice]
        return None

    def _say(self, template: Template, values: dict[str, Any], program: Program, ids: list[int],
             scene: _Scene, rng: np.random.Generator) -> str | None:
        """A rendering of `program` whose wording agrees with `ids` and that reads back to `ids`, or None."""
        vocab = scene.vocab
        for _ in range(_RENDER_TRIES):
            text = template.render({s: vocab.say_slot(s, values[s], rng) for s in template.slots}, rng)
            if _wording_problem(vocab, text, len(ids)) is not None:
                scene.report["wording_dropped"] += 1
                continue
            parsed = self._parse(text, vocab, scene.vocab_key)
            if parsed is None or run_program(parsed, scene.graph, scene.memo) != ids:
                scene.report["readback_dropped"] += 1
                continue
            return text
        return None

    def _vary_anchors(self, builder: _Builder, params: dict, program: Program, ids: list[int],
                      scene: _Scene, rng: np.random.Generator) -> tuple[dict, Program]:
        """Swap each anchor's shortest description for any description that names it alone."""
        varied = dict(params)
        for key in ("anchor", "anchor2"):
            if key in varied:
                options = scene.unique_descs[scene.owner[varied[key]]]
                varied[key] = options[int(rng.integers(len(options)))]
        if varied == params:
            return params, program
        new_program = builder.program(varied, self.cfg.between_width)
        try:
            if execute_checked(new_program, scene.graph, self.checks, scene.memo) == ids:
                return varied, new_program
        except Rejected:
            pass
        return params, program

    @staticmethod
    def _answer_keys(relation: str, ids: list[int], params: dict, graph: SceneGraph) -> list[str]:
        keys = {f"relation={relation}"}
        for i in ids:
            o = graph.by_id(i)
            keys |= {f"color={o.color}", f"shape={o.shape}"}
        if not ids:
            keys |= {f"absent={v}" for _, v in params.get("desc", ())}
        return sorted(keys)

    # ------------------------------------------------------------------------ reading text

    def _parse(self, text: str, vocab: Vocabulary, key: tuple) -> Program | None:
        norm = normalize(text)
        if key not in self._patterns:
            if len(self._patterns) >= _CACHE_SCENES:
                self._patterns.clear()
            self._patterns[key] = [re.compile(t.pattern(vocab)) for t in self.templates.templates]
        for t, pattern in zip(self.templates.templates, self._patterns[key]):
            match = pattern.fullmatch(norm)
            if match is None:
                continue
            builder = BUILDERS[t.builder]
            try:
                params = builder.from_slots(vocab.read_slots(match.groupdict(), t.slots))
                return builder.program(params, self.cfg.between_width)
            except (KeyError, ValueError):
                continue
        return None

    def parse(self, text: str, graph: SceneGraph) -> Program | None:
        """The program a referring expression in the templates' language describes, or None."""
        key = self._vocab_key(graph)
        return self._parse(text, self._vocabulary(key), key)

    def resolve(self, text: str, graph: SceneGraph) -> list[int] | None:
        """Target ids of a referring expression on `graph`; None if the text is not understood."""
        program = self.parse(text, graph)
        return None if program is None else run_program(program, graph)

    # ------------------------------------------------------------------------ checking text

    def wording_problem(self, text: str, num_targets: int, graph: SceneGraph) -> str | None:
        """Why the wording of `text` disagrees with an answer of `num_targets` objects, or None."""
        return _wording_problem(self.vocabulary(graph), text, num_targets)

    def program_problem(self, program: Program | str, graph: SceneGraph) -> str | None:
        """Why `program` asks something the generator never asks, or None: "the same texture
        as" an object without one, or a color its shape's name already implies."""
        if isinstance(program, str):
            program = json.loads(program)
        nodes = [program]
        while nodes:
            node = nodes.pop()
            if not isinstance(node, dict):
                nodes.extend(node if isinstance(node, list) else [])
                continue
            if node.get("op") == "same":
                anchor = run_program(node["anchor"], graph)
                if len(anchor) == 1 and not _has(graph.by_id(anchor[0]), node["attr"]):
                    return f"'the same {node['attr']} as' an object that has none"
            where = node.get("where") if node.get("op") == "filter" else None
            if where and "color" in where and self.implied_colors.get(where.get("shape")) == where["color"]:
                return f"the color '{where['color']}' is implied by the name '{where['shape']}'"
            nodes.extend(v for v in node.values() if isinstance(v, (dict, list)))
        return None


def _wording_problem(vocab: Vocabulary, text: str, num_targets: int) -> str | None:
    if num_targets > 1 and vocab.wording_number(text) == "one":
        return f"singular wording for {num_targets} targets"
    if splits_a_compound(text):
        return "a compound word written apart ('every thing')"
    return None


@functools.lru_cache(maxsize=1)
def _default_engine() -> ExpressionEngine:
    return ExpressionEngine(ExpressionConfig())


def resolve(text: str, graph: SceneGraph) -> list[int] | None:
    """Target ids of `text` on `graph` with the packaged templates; None if not understood."""
    return _default_engine().resolve(text, graph)
