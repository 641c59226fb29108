"""The task suite: instructions, scene generators, success checks and oracle policies.

The suite is data (`configs/ramp/tasks.yaml`, loaded by `load_suite`): per task a
description, instruction templates with `{slot}` fields, paraphrases of each
template (the "enriched" set, like the paper's GPT-4 enriched instructions), scene
parameters and tolerances. A task's `generator` names a scene generator here; it
places the objects, picks the slot values (object descriptions in the data
engine's words, so the expression engine reads them back) and states the `Goal`.

Success is checked in the VIMABench manner from the simulator state and the
gripper's event log (`check`): every target inside its goal container's outline
(plus `tolerance`), a rotated object within `yaw_tolerance_deg` of its goal yaw and
`position_tolerance` of where it was, a container sequence visited in order; it
fails when a distractor was moved into a goal container or an object left the
workspace. `run_oracle` solves an episode with ground-truth world actions (no
planner, no perception) and proves that each task is solvable.
"""

from __future__ import annotations

import math
import string
import zlib
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from gcmp.config import config_error, load_config
from gcmp.data_gen import camera as camlib
from gcmp.data_gen.catalogue import PLAIN, Catalogue
from gcmp.data_gen.scene import ObjectSpec
from gcmp.data_gen.templates import Vocabulary, desc_of, load_templates
from gcmp.errors import GcmpError
from ramp_lite.api import Point
from ramp_lite.env import EnvConfig, EnvScene, TabletopEnv, sample_view

DEFAULT_SUITE = Path(__file__).resolve().parent.parent / "configs" / "ramp" / "tasks.yaml"
VARIANTS = ("plain", "enriched")
_DESC_SUBSETS = (("shape",), ("color", "shape"), ("texture", "shape"), ("color", "texture", "shape"))


@dataclass
class TemplateSpec:
    """One instruction template and its paraphrases.

    Args:
        plain: the template, with `{slot}` fields (the suite's plain phrasing).
        enriched: paraphrases with the same slots (the enriched set).
    """

    plain: str
    enriched: list[str] = field(default_factory=list)


@dataclass
class SceneParams:
    """What a task's scenes are made of (a generator reads the fields it needs).

    Args:
        objects: assets the manipulated objects are drawn from.
        distractor_objects: assets the other objects are drawn from.
        containers: assets of the goal containers.
        colors: colors objects are drawn from (within each asset's own colors).
        textures: object textures drawn from ("plain" included).
        texture_prob: chance that an object is textured.
        distractors: range of distractor counts.
        num_containers: range of container counts.
        matches: range of objects that share the reference's attribute (same_* tasks).
        angles: rotation angles in degrees (rotate).
        relations: relation phrases of the expression engine (spatial).
        directions: neighbour directions, "left" or "right" (old neighbour).
        facts: knowledge fact ids (knowledge).
        anchors: assets of spatial anchors.
        blockers: assets lying on the target (interfering manipulation).
        margin: least camera-frame separation of objects a relation tells apart (m).
        object_size: size of the manipulated and distractor objects.
        container_size: size of the containers.
    """

    objects: list[str] = field(default_factory=lambda: ["block", "cylinder", "star", "heart", "hexagon", "pentagon",
                                                         "triangle", "cross", "diamond"])
    distractor_objects: list[str] = field(default_factory=list)
    containers: list[str] = field(default_factory=lambda: ["bowl"])
    colors: list[str] = field(default_factory=lambda: ["red", "green", "blue", "yellow", "purple", "orange", "pink",
                                                        "cyan", "white", "gray"])
    textures: list[str] = field(default_factory=lambda: [PLAIN, "stripes", "polka_dot", "checker", "swirl", "wood"])
    texture_prob: float = 0.3
    distractors: tuple[int, int] = (2, 4)
    num_containers: tuple[int, int] = (1, 2)
    matches: tuple[int, int] = (1, 2)
    angles: list[int] = field(default_factory=lambda: [30, 45, 60, 90, 120, 135, 150, 180])
    relations: list[str] = field(default_factory=lambda: ["left of", "right of", "in front of", "behind"])
    directions: list[str] = field(default_factory=lambda: ["left", "right"])
    facts: list[str] = field(default_factory=lambda: ["edible"])
    anchors: list[str] = field(default_factory=lambda: ["cup"])
    blockers: list[str] = field(default_factory=lambda: ["star", "hexagon", "pentagon", "diamond"])
    margin: float = 0.04
    object_size: str = "small"
    container_size: str = "large"


@dataclass
class TaskSpec:
    """One task of the suite.

    Args:
        description: one line on what the task asks.
        generator: the scene generator (a key of `GENERATORS`).
        templates: instruction templates with their paraphrases.
        scene: scene parameters.
        tolerance: a target counts as inside a container up to this far beyond its outline (m).
        position_tolerance: a rotated object may move this far (m).
        yaw_tolerance_deg: a rotated object's yaw must be this close to its goal (degrees).
    """

    description: str
    generator: str
    templates: list[TemplateSpec]
    scene: SceneParams = field(default_factory=SceneParams)
    tolerance: float = 0.005
    position_tolerance: float = 0.03
    yaw_tolerance_deg: float = 15.0


@dataclass
class SuiteConfig:
    """The task suite (`configs/ramp/tasks.yaml`).

    Args:
        env: the environment settings.
        tasks: task name -> task.
    """

    tasks: dict[str, TaskSpec]
    env: EnvConfig = field(default_factory=EnvConfig)

    def validate(self) -> None:
        if not self.tasks:
            raise config_error("tasks", "the suite has no tasks")
        for name, task in self.tasks.items():
            if task.generator not in GENERATORS:
                raise config_error(f"tasks.{name}.generator",
                                   f"unknown generator '{task.generator}' (known: {', '.join(sorted(GENERATORS))})")
            if not task.templates:
                raise config_error(f"tasks.{name}.templates", "needs at least one template")
            for i, t in enumerate(task.templates):
                slots = _slots(t.plain, f"tasks.{name}.templates[{i}].plain")
                for j, p in enumerate(t.enriched):
                    key = f"tasks.{name}.templates[{i}].enriched[{j}]"
                    if _slots(p, key) != slots:
                        raise config_error(key, f"uses slots {sorted(_slots(p, key))}, the template {sorted(slots)}")
            _check_scene_params(task.scene, task, f"tasks.{name}")


def _check_scene_params(p: SceneParams, task: TaskSpec, key: str) -> None:
    for field_name in ("distractors", "num_containers", "matches"):
        lo, hi = getattr(p, field_name)
        if not 0 <= lo <= hi:
            raise config_error(f"{key}.scene.{field_name}", f"must be a range [low, high] with 0 <= low <= high, "
                                                            f"got [{lo}, {hi}]")
    if not 0.0 <= p.texture_prob <= 1.0:
        raise config_error(f"{key}.scene.texture_prob", f"must be in [0, 1], got {p.texture_prob}")
    for field_name in ("tolerance", "position_tolerance", "yaw_tolerance_deg"):
        if getattr(task, field_name) < 0:
            raise config_error(f"{key}.{field_name}", f"must be >= 0, got {getattr(task, field_name)}")
    if p.margin < 0:
        raise config_error(f"{key}.scene.margin", f"must be >= 0, got {p.margin}")


def _slots(text: str, key: str = "template") -> set[str]:
    """The `{slot}` names of a template; a malformed one is a `ConfigError` naming `key`."""
    try:
        return {f for _, f, _, _ in string.Formatter().parse(text) if f is not None}
    except ValueError as exc:
        raise config_error(key, f"not a valid template ({exc}): {text!r}") from None


@dataclass
class Goal:
    """What success means for one episode (object ids of the scene)."""

    into: dict[int, int] = field(default_factory=dict)  # object -> container it must end in
    order: list[int] = field(default_factory=list)  # the order the oracle moves `into` objects in
    sequence: dict[int, list[int]] = field(default_factory=dict)  # object -> containers to visit, in order
    rotate: dict[int, float] = field(default_factory=dict)  # object -> degrees to turn
    clear: list[int] = field(default_factory=list)  # objects the oracle sets aside first

    @property
    def containers(self) -> set[int]:
        """Every goal container."""
        return set(self.into.values()) | {c for seq in self.sequence.values() for c in seq}


@dataclass
class Episode:
    """One episode of a task: the scene, the instruction (plain and enriched) and the goal."""

    task: str
    seed: int
    scene: EnvScene
    slots: dict[str, str]
    goal: Goal
    template: int
    plain: str
    enriched: str

    def instruction(self, variant: str) -> str:
        """The plain or the enriched instruction."""
        if variant not in VARIANTS:
            raise GcmpError(f"unknown instruction variant '{variant}' (choose {' or '.join(VARIANTS)})")
        return self.plain if variant == "plain" else self.enriched


def check_variants(variants: Sequence[str]) -> None:
    """A clear error for an instruction variant that is not plain or enriched."""
    for v in variants:
        if v not in VARIANTS:
            raise GcmpError(f"unknown instruction variant '{v}' (choose from {', '.join(VARIANTS)})")


@dataclass
class Placed:
    """An object being laid out by a generator."""

    asset: str
    color: str
    texture: str
    size: str
    xy: tuple[float, float] | None = None  # None: the layout places it
    height: float = 0.0
    on: int | None = None  # lies on (or in) this object


class Layout:
    """A generator's scratch pad: draws looks, lays objects out, says descriptions."""

    def __init__(self, params: SceneParams, cfg: EnvConfig, catalogue: Catalogue, vocab: Vocabulary,
                 camera, rng: np.random.Generator):
        self.p, self.cfg, self.cat, self.vocab, self.camera, self.rng = params, cfg, catalogue, vocab, camera, rng
        self.objects: list[Placed] = []

    def choice(self, options):
        options = list(options)
        if not options:
            raise _Retry("no option left")
        return options[int(self.rng.integers(len(options)))]

    def add(self, asset: str, color: str | None = None, texture: str | None = None, size: str | None = None,
            avoid: Callable[[str, str, str], bool] | None = None, container: bool = False) -> int:
        """Add an object; unset looks are drawn, rejecting looks for which `avoid(asset, color, texture)`."""
        a = self.cat.assets[asset]
        for _ in range(50):
            c = color or self.choice([x for x in a.colors if x in self.p.colors] or a.colors)
            textured = [t for t in a.textures if t != PLAIN and t in self.p.textures]
            if texture is not None:
                t = texture
            elif textured and self.rng.random() < self.p.texture_prob:
                t = self.choice(textured)
            else:
                t = PLAIN if PLAIN in a.textures else self.choice(a.textures)
            if avoid is None or not avoid(asset, c, t):
                break
        else:
            raise _Retry(f"no look of {asset} avoids the constraint")
        s = size or (self.p.container_size if container else self.p.object_size)
        self.objects.append(Placed(asset, c, t, s))
        return len(self.objects) - 1

    def put_on(self, i: int, support: int, inside: bool = False) -> None:
        """Object i starts on top of (or inside) `support`."""
        s = self.objects[support]
        h = self.cat.assets[s.asset].height * self.cat.sizes[s.size]
        self.objects[i].on = support
        self.objects[i].height = 0.15 * h if inside else h + 0.002

    def radius(self, i: int) -> float:
        o = self.objects[i]
        return self.cat.size_of(o.asset, o.size)

    def place(self, constraint: Callable[[dict[int, np.ndarray]], bool] | None = None, tries: int = 200) -> None:
        """Non-overlapping positions for every free object such that `constraint(cam positions)` holds."""
        free = [i for i, o in enumerate(self.objects) if o.on is None]
        clearance = self.cfg.scene.clearance
        hx, hy = (a / 2 for a in self.cfg.scene.placement_area)
        for _ in range(tries):
            xy: dict[int, tuple[float, float]] = {}
            for i in free:
                r = self.radius(i)
                for _ in range(60):
                    x, y = self.rng.uniform(-hx + r, hx - r), self.rng.uniform(-hy + r, hy - r)
                    if all(math.hypot(x - px, y - py) >= r + self.radius(j) + clearance for j, (px, py) in xy.items()):
                        xy[i] = (float(x), float(y))
                        break
                else:
                    break
            if len(xy) < len(free):
                continue
            for i, o in enumerate(self.objects):
                if o.on is not None:
                    xy[i] = xy[o.on]
            if constraint is None or constraint(self.cam(xy)):
                for i, o in enumerate(self.objects):
                    o.xy = xy[i]
                return
        raise _Retry("no layout satisfies the task's constraint")

    def cam(self, xy: dict[int, tuple[float, float]]) -> dict[int, np.ndarray]:
        """Camera-frame positions (x right, z = depth) of object centres at `xy`."""
        out = {}
        for i, (x, y) in xy.items():
            o = self.objects[i]
            h = self.cat.assets[o.asset].height * self.cat.sizes[o.size]
            out[i] = camlib.to_camera_frame(self.camera, np.array([[x, y, o.height + h / 2]]))[0]
        return out

    def attrs(self, i: int) -> dict[str, str]:
        o = self.objects[i]
        return {"shape": self.cat.assets[o.asset].shape, "color": o.color, "texture": o.texture}

    def describe(self, i: int, subsets=_DESC_SUBSETS) -> str:
        """The words of the shortest description that names object i alone."""
        mine = self.attrs(i)
        for subset in subsets:
            if "texture" in subset and mine["texture"] == PLAIN:
                continue
            values = {k: mine[k] for k in subset}
            if not any(all(self.attrs(j)[k] == v for k, v in values.items()) for j in range(len(self.objects)) if j != i):
                return self.say(**values)
        raise _Retry(f"object {i} cannot be told apart")

    def say(self, **values: str) -> str:
        return self.vocab.say_desc(desc_of(**values), False, self.rng)

    def fill(self, assets: list[str], count: int, avoid=None) -> list[int]:
        """Add `count` distractors drawn from `assets`."""
        return [self.add(self.choice(assets), avoid=avoid) for _ in range(count)]

    def count(self, rng_range: tuple[int, int]) -> int:
        return int(self.rng.integers(rng_range[0], rng_range[1] + 1))

    def containers(self, n: int) -> list[int]:
        """n containers with distinct colors."""
        out: list[int] = []
        for _ in range(n):
            used = {self.objects[c].color for c in out}
            out.append(self.add(self.choice(self.p.containers), container=True,
                                avoid=lambda a, c, t: c in used))
        return out


class _Retry(Exception):
    """This draw of a scene does not work out; the generator draws again."""


# ----------------------------------------------------------------------------- generators
# Each returns (slots, goal) after filling the layout.

def _distractor_assets(p: SceneParams) -> list[str]:
    return p.distractor_objects or p.objects


def gen_visual_manipulation(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    boxes = lay.containers(lay.count(p.num_containers))
    lay.fill(_distractor_assets(p), lay.count(p.distractors))
    lay.place()
    goal_c = lay.choice(boxes)
    return {"obj": lay.describe(target), "container": lay.describe(goal_c)}, Goal(into={target: goal_c}, order=[target])


def gen_rotate(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    lay.containers(lay.count((0, 1)))
    lay.fill(_distractor_assets(p), lay.count(p.distractors))
    lay.place()
    angle = int(lay.choice(p.angles))
    return {"obj": lay.describe(target), "angle": str(angle)}, Goal(rotate={target: float(angle)})


def _gen_same(attr: str) -> Callable[[Layout], tuple[dict, Goal]]:
    def gen(lay: Layout) -> tuple[dict, Goal]:
        p = lay.p
        shapes = p.objects
        if attr == "texture":
            ref = lay.add(lay.choice(shapes), texture=lay.choice([t for t in p.textures if t != PLAIN]))
        else:
            ref = lay.add(lay.choice(shapes))
        value = lay.attrs(ref)[attr]
        same = lambda a, c, t: {"shape": lay.cat.assets[a].shape, "color": c, "texture": t}[attr] == value  # noqa: E731
        matches = []
        for _ in range(lay.count(p.matches)):
            if attr == "shape":
                matches.append(lay.add(lay.objects[ref].asset))
            elif attr == "color":
                matches.append(lay.add(lay.choice(shapes), color=value))
            else:
                matches.append(lay.add(lay.choice(shapes), texture=value))
        (box,) = [lay.add(lay.choice(p.containers), container=True, avoid=same)]
        lay.fill(_distractor_assets(p), lay.count(p.distractors), avoid=same)
        lay.place()
        return ({"ref": lay.describe(ref), "container": lay.describe(box)},
                Goal(into={m: box for m in matches}, order=matches))
    return gen


def gen_old_neighbor(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    neighbor = lay.add(lay.choice(p.objects))
    box = lay.containers(1)[0]
    others = lay.fill(_distractor_assets(p), lay.count(p.distractors))
    direction = lay.choice(p.directions)
    sign = -1.0 if direction == "left" else 1.0

    def ok(cam: dict[int, np.ndarray]) -> bool:
        # the neighbour is the only object on that side of the target
        tx = cam[target][0]
        if sign * (cam[neighbor][0] - tx) < p.margin:
            return False
        return all(sign * (cam[j][0] - tx) < -p.margin for j in [box, *others])

    lay.place(ok)
    return ({"obj": lay.describe(target), "container": lay.describe(box), "direction": direction},
            Goal(into={target: box, neighbor: box}, order=[target, neighbor]))


def gen_pick_in_order(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    start, first, second = lay.containers(3)
    target = lay.add(lay.choice([a for a in p.objects if a in ("block", "cylinder")] or p.objects))
    lay.put_on(target, start, inside=True)
    lay.fill(_distractor_assets(p), lay.count(p.distractors))
    lay.place()
    return ({"obj": lay.describe(target), "first": lay.describe(first), "second": lay.describe(second)},
            Goal(sequence={target: [first, second, start]}))


def gen_interfering(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    blocker = lay.add(lay.choice(p.blockers))
    lay.put_on(blocker, target)
    box = lay.containers(1)[0]
    lay.fill(_distractor_assets(p), lay.count(p.distractors))
    lay.place()
    return ({"obj": lay.describe(target), "container": lay.describe(box)},
            Goal(into={target: box}, order=[target], clear=[blocker]))


# relation phrase -> (camera axis, sign): x grows to the right, z (depth) away from the viewer
_REL_AXIS = {"left of": (0, -1.0), "right of": (0, 1.0), "in front of": (2, -1.0), "behind": (2, 1.0)}
_DIRECTIONS = ("left", "right")  # the expression engine says "to the left of" / "to the right of"


def gen_spatial(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    shape_asset = lay.choice(p.objects)
    anchor = lay.add(lay.choice(p.anchors))
    group = [lay.add(shape_asset) for _ in range(lay.count((2, 3)))]
    target = group[0]
    box = lay.containers(1)[0]
    lay.fill([a for a in _distractor_assets(p) if a != shape_asset], lay.count((1, 2)))
    relation = lay.choice(p.relations)
    axis, sign = _REL_AXIS[relation]

    def ok(cam: dict[int, np.ndarray]) -> bool:
        a = cam[anchor][axis]
        if sign * (cam[target][axis] - a) < p.margin:
            return False
        return all(sign * (cam[j][axis] - a) < -p.margin for j in group[1:])

    lay.place(ok)
    words = lay.say(shape=lay.cat.assets[shape_asset].shape)
    return ({"obj": words, "relation": relation, "anchor": lay.describe(anchor), "container": lay.describe(box)},
            Goal(into={target: box}, order=[target]))


def gen_knowledge(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    fact = lay.choice(p.facts)
    holders = [a for a in p.objects if fact in lay.cat.assets[a].facts]
    target = lay.add(lay.choice(holders))
    box = lay.containers(1)[0]
    others = [a for a in _distractor_assets(p) if fact not in lay.cat.assets[a].facts]
    lay.fill(others, lay.count(p.distractors))
    lay.place()
    phrases = lay.vocab.facts[fact]
    np_forms = [s[len("something "):] for s in phrases["np"] if s.lower().startswith("something ")]
    return ({"fact_np": lay.choice(np_forms).lower(), "fact_vp": lay.choice(phrases["vp"]).lower(),
             "container": lay.describe(box)}, Goal(into={target: box}, order=[target]))


GENERATORS: dict[str, Callable[[Layout], tuple[dict, Goal]]] = {
    "visual_manipulation": gen_visual_manipulation,
    "rotate": gen_rotate,
    "same_shape": _gen_same("shape"),
    "same_color": _gen_same("color"),
    "same_texture": _gen_same("texture"),
    "manipulate_old_neighbor": gen_old_neighbor,
    "pick_in_order_then_restore": gen_pick_in_order,
    "interfering_manipulation": gen_interfering,
    "spatial": gen_spatial,
    "knowledge": gen_knowledge,
}


# ----------------------------------------------------------------------------- the suite

@lru_cache(maxsize=1)
def _vocabulary() -> Vocabulary:
    return load_templates().vocab


class Suite:
    """The loaded task suite: makes episodes, checks them, runs oracles."""

    def __init__(self, config: SuiteConfig, catalogue: Catalogue | None = None):
        self.config = config
        self.catalogue = catalogue or Catalogue.load()
        for name, task in config.tasks.items():
            p = task.scene
            for key in ("objects", "distractor_objects", "containers", "anchors", "blockers"):
                for i, asset in enumerate(getattr(p, key)):
                    if asset not in self.catalogue.assets:
                        raise config_error(f"tasks.{name}.scene.{key}[{i}]", f"unknown asset '{asset}'")
            for c in p.containers:
                if c not in config.env.containers:
                    raise config_error(f"tasks.{name}.scene.containers", f"'{c}' is not one of env.containers")
            for key, known in (("relations", _REL_AXIS), ("directions", _DIRECTIONS), ("facts", _vocabulary().facts)):
                unknown = [v for v in getattr(p, key) if v not in known]
                if unknown:
                    raise config_error(f"tasks.{name}.scene.{key}",
                                       f"unknown value '{unknown[0]}' (known: {', '.join(sorted(known))})")

    @property
    def names(self) -> list[str]:
        return list(self.config.tasks)

    def task(self, name: str) -> TaskSpec:
        if name not in self.config.tasks:
            raise GcmpError(f"unknown task '{name}' (known: {', '.join(self.config.tasks)})")
        return self.config.tasks[name]

    def episode(self, name: str, seed: int) -> Episode:
        """Episode `seed` of task `name` (the same for the same suite, name and seed)."""
        task = self.task(name)
        rng = np.random.default_rng([int(seed), zlib.crc32(name.encode())])
        cfg = self.config.env
        for _ in range(50):
            view = sample_view(cfg, self.catalogue, [], rng)
            camera = camlib.make_camera(cfg.render.width, cfg.render.height, view.camera.fovy,
                                        view.camera.eye, view.camera.target)
            lay = Layout(task.scene, cfg, self.catalogue, _vocabulary(), camera, rng)
            try:
                slots, goal = GENERATORS[task.generator](lay)
            except _Retry:
                continue
            break
        else:
            raise GcmpError(f"task '{name}': could not generate a scene for seed {seed}; loosen its scene parameters")
        # shuffle ids so that no perceptor gains from the order objects were added in
        perm = rng.permutation(len(lay.objects))
        new_id = {int(old): new for new, old in enumerate(perm)}
        objects, heights = [], []
        for old in perm:
            o = lay.objects[int(old)]
            objects.append(ObjectSpec(o.asset, o.color, o.texture, o.size, o.xy[0], o.xy[1],
                                      float(rng.uniform(-math.pi, math.pi))))
            heights.append(o.height)
        goal = Goal(into={new_id[k]: new_id[v] for k, v in goal.into.items()}, order=[new_id[k] for k in goal.order],
                    sequence={new_id[k]: [new_id[c] for c in v] for k, v in goal.sequence.items()},
                    rotate={new_id[k]: v for k, v in goal.rotate.items()}, clear=[new_id[k] for k in goal.clear])
        for i, t in enumerate(task.templates):
            unknown = sorted(_slots(t.plain) - set(slots))
            if unknown:
                raise config_error(f"tasks.{name}.templates[{i}].plain",
                                   f"unknown slot '{{{unknown[0]}}}' (the {task.generator} generator fills: "
                                   f"{', '.join(sorted(slots))})")
        k = int(rng.integers(len(task.templates)))
        template = task.templates[k]
        enriched = template.enriched[int(rng.integers(len(template.enriched)))] if template.enriched else template.plain
        scene = EnvScene(spec=replace(view, objects=tuple(objects)), heights=tuple(heights))
        return Episode(task=name, seed=int(seed), scene=scene, slots=slots, goal=goal, template=k,
                       plain=template.plain.format(**slots), enriched=enriched.format(**slots))

    def check(self, env: TabletopEnv, episode: Episode) -> tuple[bool, str | None]:
        """(success, failure reason) of the env's current state for `episode`."""
        task, goal = self.task(episode.task), episode.goal
        n = env.num_objects
        for i in range(n):
            if not env.in_workspace(i):
                return False, "an object left the workspace"
        goals = goal.containers
        targets = set(goal.into) | set(goal.sequence) | set(goal.rotate)
        start = env.start_poses()
        for i in range(n):
            if i in targets or env.is_container(i):
                continue
            c = env.container_of(i, task.tolerance)
            if c in goals and not self._inside_at(env, i, c, start):
                return False, "a distractor was moved into a goal container"
        for i, c in goal.into.items():
            if env.container_of(i, task.tolerance, only=c) != c:
                return False, "a target is not in its goal container"
        for i, seq in goal.sequence.items():
            visited = [e.container_id for e in env.events if e.moved and e.object_id == i]
            if visited != seq:
                return False, "the containers were not visited in the asked order"
            if env.container_of(i, task.tolerance, only=seq[-1]) != seq[-1]:
                return False, "a target is not in its goal container"
        for i, degrees in goal.rotate.items():
            (p0, yaw0), (p1, yaw1) = start[i], env.poses()[i]
            turned = math.degrees(math.atan2(math.sin(yaw1 - yaw0), math.cos(yaw1 - yaw0)))
            error = abs((turned - degrees + 180.0) % 360.0 - 180.0)
            if error > task.yaw_tolerance_deg:
                return False, f"rotated by {turned:.0f} degrees instead of {degrees:.0f}"
            if np.linalg.norm(p1[:2] - p0[:2]) > task.position_tolerance:
                return False, "the rotated object moved away"
        return True, None

    @staticmethod
    def _inside_at(env: TabletopEnv, i: int, c: int, start) -> bool:
        """Whether object i already lay in container c at the start."""
        p, q = start[i][0], start[c][0]
        return math.hypot(p[0] - q[0], p[1] - q[1]) <= env.radius(c)

    def run_oracle(self, env: TabletopEnv, episode: Episode) -> tuple[bool, str | None]:
        """Reset `env` to `episode` and solve it with ground-truth world actions; the check's result."""
        env.reset(episode.scene)
        goal = episode.goal
        for i in goal.clear:
            env.pick_place_world(_grip_xy(env, i), env.free_xy())
        for i, degrees in goal.rotate.items():
            env.rotate_world(_grip_xy(env, i), math.radians(degrees))
        for i, seq in goal.sequence.items():
            for c in seq:
                env.pick_place_world(_grip_xy(env, i), env.poses()[c][0][:2])
        for i in goal.order:
            env.pick_place_world(_grip_xy(env, i), env.poses()[goal.into[i]][0][:2])
        return self.check(env, episode)


def _grip_xy(env: TabletopEnv, i: int) -> np.ndarray:
    """Where the oracle puts the suction cup on object i: the visible point of its mask, else its centre."""
    obj = env.observe().graph.by_id(i)
    if obj.point is not None:
        xyz = env.pixel_to_world(Point(*obj.point))
        z, hit = env.surface(xyz[:2])
        if hit == i:
            return xyz[:2]
    return env.poses()[i][0][:2]


def load_suite(path: str | Path | None = None, overrides=(), catalogue: Catalogue | None = None) -> Suite:
    """The suite from `path` (default `configs/ramp/tasks.yaml`) with `key=value` overrides."""
    path = Path(path) if path is not None else DEFAULT_SUITE
    return Suite(load_config(SuiteConfig, path, overrides), catalogue)
