"""Expression programs: small JSON trees executed on a `SceneGraph`.

A program node is a dict with an `op` and its arguments; every node evaluates to a
sorted tuple of object ids. Anchors (`anchor`, `anchors`) are nodes too and must
name exactly one object (`anchors` of `middle_of`: a set).

    {"op": "scene"}                                        every object, referable or not
    {"op": "filter", "where": {"color": "red", "shape": "block"}, "in": N}
    {"op": "knowledge", "fact": "edible", "in": N}          objects with a catalogue fact
    {"op": "unique", "in": N}                               "the X": exactly one
    {"op": "count", "n": 2, "in": N}                        "the two Xs": exactly n
    {"op": "relate", "rel": "left_of", "anchor": A, "in": N}
    {"op": "nearest", "anchor": A, "in": N}
    {"op": "same", "attr": "color", "anchor": A, "in": N}   excluding the anchor (attr: SAME_ATTRS)
    {"op": "ordinal", "k": 2, "side": "left", "in": N}
    {"op": "between", "anchors": [A, B], "width": 0.5, "in": N}
    {"op": "middle", "in": N}                               the median of an odd set (by x)
    {"op": "middle_of", "anchors": S, "in": N}              as many anchors left as right of it
    {"op": "on_top", "anchor": A, "in": N}                  stacked on the anchor

`run_program` gives the plain answer. The generator runs the same program with
`Checks`: then every condition that would make the text ambiguous or degenerate
raises `Rejected` instead (a near-tie within the margin, "the X" with several Xs, an
anchor that is not one visible object, a relation that removes no candidate —
CLEVR's degeneracy check).

Geometry: left/right compare the camera-frame x, front/behind the depth along the
table (`SceneObject.ground_depth`, smaller = in front); nearest and between use
world-frame table-plane distances (x, y); on_top compares world positions: an object is
on top of the anchor when its centre lies within `STACK_XY` of the anchor's centre on the
table plane and more than `STACK_Z` higher.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

from gcmp.data_gen.scene_graph import SceneGraph, SceneObject
from gcmp.errors import GcmpError

Program = dict[str, Any]
Ids = tuple[int, ...]

FILTER_ATTRS = ("size", "color", "texture", "shape", "name", "category")
SAME_ATTRS = FILTER_ATTRS + ("profile",)  # "profile": square or round outline, `SceneObject.profile`
RELATIONS = ("left_of", "right_of", "in_front_of", "behind")
SIDES = ("left", "right")
STACK_XY = 0.03  # m: a stacked object's centre lies this close (x, y) to its support's ...
STACK_Z = 0.008  # m: ... and this much higher


class Rejected(Exception):
    """The program is ambiguous or degenerate on this scene (raised only under `Checks`)."""


@dataclass(frozen=True)
class Checks:
    """Margins under which an answer counts as clear; see `ExpressionConfig`."""

    margin: float
    nearest_ratio: float


def dumps(program: Program) -> str:
    """The canonical JSON text of a program (sorted keys, no spaces)."""
    return json.dumps(program, sort_keys=True, separators=(",", ":"))


def run_program(program: Program | str, graph: SceneGraph, memo: dict | None = None) -> list[int]:
    """Execute `program` (a node or its JSON) on `graph` and return the referent ids.

    `memo` (a dict kept per graph) caches filters over the whole scene across calls.
    """
    if isinstance(program, str):
        try:
            program = json.loads(program)
        except json.JSONDecodeError as exc:
            raise GcmpError(f"program is not valid JSON: {exc}") from None
    return list(_Executor(graph, None, memo).eval(program))


def anchor_ids(program: Program | str, objects: list[dict[str, Any]]) -> list[int]:
    """Ids of the objects the anchors of `program` name (`anchor`, `anchors`), in program order
    and without repeats; [] when it has none or an anchor cannot be read from the stored objects.

    `objects` are a dataset row's object records (`docs/dataset_format.md`): anchors are
    filters over the scene's attributes, which the records keep; an anchor needing geometry
    the records do not keep (none of the packaged templates' does) gives [].
    """
    if isinstance(program, str):
        if not program.strip():  # a dataset written without programs
            return []
        program = json.loads(program)
    nodes: list[Program] = []

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "anchor":
                    nodes.append(value)
                elif key == "anchors":
                    nodes.extend(value if isinstance(value, list) else [value])
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(program)
    if not nodes:
        return []
    records = tuple(SimpleNamespace(**{**o, "facts": tuple(o.get("facts", ()))}) for o in objects)
    executor = _Executor(SimpleNamespace(objects=records), None)
    out: list[int] = []
    try:
        for node in nodes:
            out += [i for i in executor.eval(node) if i not in out]
    except (AttributeError, KeyError, GcmpError):
        return []
    return out


def execute_checked(program: Program, graph: SceneGraph, checks: Checks,
                    memo: dict | None = None) -> list[int]:
    """Execute `program` with the generator's checks; raises `Rejected` where unclear.

    `memo` (a dict kept per graph) caches filters over the whole scene across calls.
    """
    return list(_Executor(graph, checks, memo).eval(program))


def _xy(o: SceneObject) -> tuple[float, float]:
    return float(o.position[0]), float(o.position[1])


def _side_key(o: SceneObject, rel: str) -> float:
    """Signed coordinate such that `rel` holds for a candidate whose key is larger than the anchor's."""
    if rel == "left_of":
        return -float(o.cam_position[0])
    if rel == "right_of":
        return float(o.cam_position[0])
    if rel == "in_front_of":
        return -o.ground_depth
    return o.ground_depth


class _Executor:
    def __init__(self, graph: SceneGraph, checks: Checks | None, memo: dict | None = None):
        self.graph = graph
        self.objects = graph.objects
        self.checks = checks
        self.strict = checks is not None
        self.memo = memo if memo is not None else {}

    def reject(self, why: str) -> None:
        if self.strict:
            raise Rejected(why)

    def visible(self, ids: Ids) -> Ids:
        return tuple(i for i in ids if self.objects[i].referable)

    def all_visible(self, ids: Ids, what: str) -> None:
        if len(self.visible(ids)) != len(ids):
            self.reject(f"{what} includes an object that is not referable")

    def eval(self, node: Program) -> Ids:
        op = node.get("op") if isinstance(node, dict) else None
        fn = getattr(self, f"op_{op}", None) if isinstance(op, str) else None
        if fn is None:
            raise GcmpError(f"unknown program op {op!r} in {node!r}")
        return fn(node)

    def anchor(self, node: Program) -> int | None:
        """The one object an anchor node names; None (plain run) or Rejected (checked) otherwise."""
        ids = self.eval(node)
        if len(ids) != 1:
            self.reject(f"anchor matches {len(ids)} objects")
            return None
        self.all_visible(ids, "anchor")
        return ids[0]

    def degenerate_unless(self, candidates: Ids, answer: Ids) -> None:
        """CLEVR's check: the relation must remove at least one visible candidate."""
        if len(self.visible(candidates)) <= len(answer):
            self.reject("relation does not change the answer")

    def op_scene(self, node: Program) -> Ids:
        return tuple(o.id for o in self.objects)

    def op_filter(self, node: Program) -> Ids:
        where = node["where"]
        key = tuple(where.items()) if node["in"] == {"op": "scene"} else None
        if key is not None and key in self.memo:
            return self.memo[key]
        for attr in where:
            if attr not in FILTER_ATTRS:
                raise GcmpError(f"program filter on unknown attribute {attr!r}")
        out = tuple(
            i for i in self.eval(node["in"])
            if all(getattr(self.objects[i], k) == v for k, v in where.items())
        )
        if key is not None:
            self.memo[key] = out
        return out

    def op_knowledge(self, node: Program) -> Ids:
        fact = node["fact"]
        return tuple(i for i in self.eval(node["in"]) if fact in self.objects[i].facts)

    def op_unique(self, node: Program) -> Ids:
        ids = self.eval(node["in"])
        if len(ids) > 1:
            self.reject(f"'the' matches {len(ids)} objects")
        return ids

    def op_count(self, node: Program) -> Ids:
        ids = self.eval(node["in"])
        if len(ids) != int(node["n"]):
            self.reject(f"count {node['n']} but {len(ids)} objects match")
        self.all_visible(ids, "counted set")
        return ids

    def op_relate(self, node: Program) -> Ids:
        rel = node["rel"]
        if rel not in RELATIONS:
            raise GcmpError(f"unknown relation {rel!r} (known: {', '.join(RELATIONS)})")
        a = self.anchor(node["anchor"])
        if a is None:
            return ()
        ref = _side_key(self.objects[a], rel)
        candidates = tuple(i for i in self.eval(node["in"]) if i != a)
        out = []
        for i in candidates:
            delta = _side_key(self.objects[i], rel) - ref
            if self.strict and abs(delta) < self.checks.margin:
                raise Rejected(f"object {i} is within the margin of the anchor")
            if delta > 0:
                out.append(i)
        self.degenerate_unless(candidates, tuple(out))
        return tuple(out)

    def op_nearest(self, node: Program) -> Ids:
        a = self.anchor(node["anchor"])
        if a is None:
            return ()
        ax, ay = _xy(self.objects[a])
        candidates = [i for i in self.eval(node["in"]) if i != a]
        if not candidates:
            return ()
        ranked = sorted((math.hypot(_xy(self.objects[i])[0] - ax, _xy(self.objects[i])[1] - ay), i)
                        for i in candidates)
        if self.strict:
            if len(self.visible(tuple(candidates))) < 2:
                raise Rejected("nearest among fewer than two candidates")
            if ranked[1][0] < ranked[0][0] * self.checks.nearest_ratio:
                raise Rejected("nearest and second nearest are too close to call")
        return (ranked[0][1],)

    def op_same(self, node: Program) -> Ids:
        attr = node["attr"]
        if attr not in SAME_ATTRS:
            raise GcmpError(f"program 'same' on unknown attribute {attr!r}")
        a = self.anchor(node["anchor"])
        if a is None:
            return ()
        value = getattr(self.objects[a], attr)
        candidates = tuple(i for i in self.eval(node["in"]) if i != a)
        out = tuple(i for i in candidates if getattr(self.objects[i], attr) == value)
        self.degenerate_unless(candidates, out)
        return out

    def _sorted_by_x(self, ids: Ids) -> list[int]:
        return sorted(ids, key=lambda i: (float(self.objects[i].cam_position[0]), i))

    def _clear_gaps(self, order: list[int], index: int) -> None:
        """The object at `index` of the x-sorted `order` is clearly apart from its neighbours."""
        if not self.strict:
            return
        x = [float(self.objects[i].cam_position[0]) for i in order]
        for j in (index - 1, index + 1):
            if 0 <= j < len(x) and abs(x[j] - x[index]) < self.checks.margin:
                raise Rejected("ordinal neighbours are within the margin")

    def op_ordinal(self, node: Program) -> Ids:
        k, side = int(node["k"]), node["side"]
        if side not in SIDES:
            raise GcmpError(f"unknown ordinal side {side!r} (known: left, right)")
        ids = self.eval(node["in"])
        self.all_visible(ids, "ordinal set")
        if self.strict and len(ids) < 2:
            raise Rejected("ordinal over fewer than two objects")
        if not 1 <= k <= len(ids):
            self.reject(f"ordinal {k} of {len(ids)} objects")
            return ()
        order = self._sorted_by_x(ids)
        index = k - 1 if side == "left" else len(order) - k
        self._clear_gaps(order, index)
        return (order[index],)

    def op_middle(self, node: Program) -> Ids:
        ids = self.eval(node["in"])
        self.all_visible(ids, "middle set")
        if len(ids) < 3 or len(ids) % 2 == 0:
            self.reject("middle of a set that is not odd and at least three")
            return ()
        order = self._sorted_by_x(ids)
        index = len(order) // 2
        self._clear_gaps(order, index)
        return (order[index],)

    def op_middle_of(self, node: Program) -> Ids:
        anchors = self.eval(node["anchors"])
        self.all_visible(anchors, "middle_of anchors")
        if len(anchors) < 2 or len(anchors) % 2:
            self.reject("middle_of needs an even number (two or more) of anchors")
            return ()
        ax = [float(self.objects[a].cam_position[0]) for a in anchors]
        candidates = tuple(i for i in self.eval(node["in"]) if i not in anchors)
        out = []
        for i in candidates:
            x = float(self.objects[i].cam_position[0])
            if self.strict and min(abs(x - v) for v in ax) < self.checks.margin:
                raise Rejected(f"object {i} is within the margin of an anchor")
            if 2 * sum(v < x for v in ax) == len(ax):
                out.append(i)
        self.degenerate_unless(candidates, tuple(out))
        return tuple(out)

    def op_between(self, node: Program) -> Ids:
        first, second = (self.anchor(n) for n in node["anchors"])
        if first is None or second is None or first == second:
            self.reject("between needs two different anchors")
            return ()
        (ax, ay), (bx, by) = _xy(self.objects[first]), _xy(self.objects[second])
        length = math.hypot(bx - ax, by - ay)
        if length == 0.0:
            return ()
        ux, uy = (bx - ax) / length, (by - ay) / length
        half_width = float(node["width"]) * length
        margin = self.checks.margin if self.strict else 0.0
        candidates = tuple(i for i in self.eval(node["in"]) if i not in (first, second))
        out = []
        for i in candidates:
            px, py = _xy(self.objects[i])
            along = (px - ax) * ux + (py - ay) * uy
            across = abs(-(px - ax) * uy + (py - ay) * ux)
            inside = margin <= along <= length - margin and across <= half_width - margin
            outside = along <= -margin or along >= length + margin or across >= half_width + margin
            if self.strict and not (inside or outside):
                raise Rejected(f"object {i} is near the edge of the between region")
            if 0.0 < along < length and across <= half_width:
                out.append(i)
        self.degenerate_unless(candidates, tuple(out))
        return tuple(out)

    def op_on_top(self, node: Program) -> Ids:
        a = self.anchor(node["anchor"])
        if a is None:
            return ()
        (ax, ay), az = _xy(self.objects[a]), float(self.objects[a].position[2])
        out = []
        for i in self.eval(node["in"]):
            if i == a:
                continue
            (x, y), z = _xy(self.objects[i]), float(self.objects[i].position[2])
            near = math.hypot(x - ax, y - ay)
            if self.strict and z > az + STACK_Z and abs(near - STACK_XY) < self.checks.margin / 2:
                raise Rejected(f"object {i} is near the edge of the anchor's top")
            if near < STACK_XY and z > az + STACK_Z:
                out.append(i)
        return tuple(out)
