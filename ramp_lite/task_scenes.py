"""Scene generators of the task suite: objects, layouts, slot values, goals and prompt parts.

Each generator (a key of `GENERATORS`) fills a `Layout` for one episode of its task: it
adds the objects (looks drawn from the task's `SceneParams`, so a level's pools and colors
apply), places them, picks the slot values of the instruction (object descriptions in the
data engine's words, so the expression engine reads them back) and states the `Goal`.
Where VIMA-Bench puts an image in the prompt (an object's picture, a goal scene, the frames
of a demonstration) the generator adds a `PromptPart`: the objects and poses of that image,
which the suite renders for image-capable planners, while the slot holds its text form
(`Layout.scene_text`): the objects in that image with the pixel positions (or turns) they
have there. The generators follow VIMA-Bench's task definitions
(vimalabs/VIMABench, vima_bench/tasks/task_suite/*); deviations are in docs/ramp_lite.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gcmp.data_gen import camera as camlib
from gcmp.data_gen.catalogue import PLAIN, Catalogue
from gcmp.data_gen.scene import ObjectSpec
from gcmp.data_gen.scene_graph import square_profile_shapes
from gcmp.data_gen.templates import Vocabulary, desc_of

_DESC_SUBSETS = (("shape",), ("color", "shape"), ("texture", "shape"), ("color", "texture", "shape"))
# neighbour directions (VIMA's compass words and ours) -> the relation phrase that finds them
DIRECTION_RELATIONS = {"north": "behind", "south": "in front of", "east": "right of", "west": "left of",
                       "left": "left of", "right": "right of"}
# relation phrase -> (camera axis, sign): x grows to the right, z (depth) away from the viewer
REL_AXIS = {"left of": (0, -1.0), "right of": (0, 1.0), "in front of": (2, -1.0), "behind": (2, 1.0)}
QUANTITIES = {"any": 1, "one": 1, "two": 2, "three": 3}  # VIMA's determiners; "all" means every swept object


@dataclass
class SceneParams:
    """What a task's scenes are made of (a generator reads the fields it needs).

    Args:
        objects: assets the manipulated objects are drawn from (levels L1, L2).
        novel_objects: the manipulated objects at level L3 (empty: the level's held-out objects).
        distractor_objects: assets the other objects are drawn from (empty: `objects`).
        containers: assets of the goal containers (levels L1, L2).
        novel_containers: the goal containers at level L3 (empty: the level's held-out containers).
        colors: colors of the manipulated objects (within each asset's own colors).
        container_colors: colors of the containers and fixtures (level L2 swaps the two sets).
        textures: object textures ("plain" included).
        container_textures: container textures (level L2 swaps them with `textures`).
        texture_prob: chance that an object is textured.
        distractors: range of distractor counts.
        num_containers: range of container counts.
        matches: range of objects that share the reference's attribute (same_* tasks).
        angles: rotation angles in degrees (rotate, twist; VIMA turns clockwise).
        relations: relation phrases of the expression engine (spatial).
        directions: neighbour directions (manipulate_old_neighbor): north, south, east, west, left, right.
        facts: knowledge fact ids (knowledge).
        anchors: assets of spatial anchors.
        blockers: assets lying on the target (interfering manipulation).
        novel_words: made-up nouns (novel_noun, novel_adj_and_noun).
        adjectives: made-up adjectives (novel_adj, novel_adj_and_noun).
        supports: example sentences that define the adjective.
        zone: the asset objects are swept into (sweep_*).
        line: the boundary line's asset (sweep_*).
        margin: least camera-frame separation of objects a relation tells apart (m).
        object_size: size of the manipulated and distractor objects.
        container_size: size of the containers.
    """

    objects: list[str] = field(default_factory=lambda: ["block", "cylinder", "heart", "pentagon", "triangle", "cross"])
    novel_objects: list[str] = field(default_factory=list)
    distractor_objects: list[str] = field(default_factory=list)
    containers: list[str] = field(default_factory=lambda: ["bowl"])
    novel_containers: list[str] = field(default_factory=list)
    colors: list[str] = field(default_factory=lambda: ["red", "green", "yellow", "orange", "pink"])
    container_colors: list[str] = field(default_factory=lambda: ["blue", "purple", "cyan", "white", "gray"])
    textures: list[str] = field(default_factory=lambda: [PLAIN, "stripes", "polka_dot", "swirl"])
    container_textures: list[str] = field(default_factory=lambda: [PLAIN, "checker", "wood", "granite"])
    texture_prob: float = 0.3
    distractors: tuple[int, int] = (2, 4)
    num_containers: tuple[int, int] = (1, 2)
    matches: tuple[int, int] = (1, 2)
    angles: list[int] = field(default_factory=lambda: [30, 60, 90, 120, 150])
    relations: list[str] = field(default_factory=lambda: ["left of", "right of", "in front of", "behind"])
    directions: list[str] = field(default_factory=lambda: ["north", "south", "east", "west"])
    facts: list[str] = field(default_factory=lambda: ["edible"])
    anchors: list[str] = field(default_factory=lambda: ["cup"])
    blockers: list[str] = field(default_factory=lambda: ["pentagon", "triangle", "cross"])
    novel_words: list[str] = field(default_factory=lambda: ["dax", "blicket", "wug", "zup"])
    adjectives: list[str] = field(default_factory=lambda: ["daxer", "blicker", "modier", "kobar"])
    supports: int = 3
    zone: str = "three_sided_rectangle"
    line: str = "line"
    margin: float = 0.04
    object_size: str = "small"
    container_size: str = "large"

    def problems(self) -> list[tuple[str, str]]:
        """(field, message) for each value no scene can be drawn with."""
        out = []
        for key in ("distractors", "num_containers", "matches"):
            lo, hi = getattr(self, key)
            if not 0 <= lo <= hi:
                out.append((key, f"range [{lo}, {hi}] is empty or negative"))
        if not 0.0 <= self.texture_prob <= 1.0:
            out.append(("texture_prob", "must lie in [0, 1]"))
        if self.supports < 1:
            out.append(("supports", "must be at least 1"))
        return out


@dataclass(frozen=True)
class PromptPart:
    """An image of the prompt: the objects it shows, posed as they are there (same camera)."""

    objects: tuple[ObjectSpec, ...]
    heights: tuple[float, ...]


@dataclass(frozen=True)
class SweepGoal:
    """Sweep `count` of `objects` into the zone, never touching the line (world rectangles:
    centre x, y and half extents); no `distractors` in the zone."""

    objects: tuple[int, ...]
    count: int
    zone: tuple[float, float, float, float]
    line: tuple[float, float, float, float]
    distractors: tuple[int, ...]


@dataclass
class Goal:
    """What success means for one episode (object ids of the scene; positions in world x, y)."""

    into: dict[int, int] = field(default_factory=dict)  # object -> container it must end in
    order: list[int] = field(default_factory=list)  # the order the oracle moves `into` objects in
    sequence: dict[int, list[int]] = field(default_factory=dict)  # object -> containers to visit, in order
    rotate: dict[int, float] = field(default_factory=dict)  # object -> degrees to turn (counter-clockwise)
    clear: list[int] = field(default_factory=list)  # objects the oracle sets aside first
    place: dict[int, tuple[float, float]] = field(default_factory=dict)  # object -> where it must end
    visit: dict[int, list[tuple[float, float]]] = field(default_factory=dict)  # object -> places its moves
    # must end at, in order (the last is where it must stay)
    moves: list[tuple[int, int | None, tuple[float, float]]] = field(default_factory=list)  # (object, object it is
    # stacked on or None for the table, where) in the order the moves must happen
    sweep: SweepGoal | None = None

    @property
    def containers(self) -> set[int]:
        """Every goal container."""
        return set(self.into.values()) | {c for seq in self.sequence.values() for c in seq}

    @property
    def targets(self) -> set[int]:
        """Every object the goal moves."""
        sweep = set(self.sweep.objects) if self.sweep else set()
        return (set(self.into) | set(self.sequence) | set(self.rotate) | set(self.place) | set(self.visit)
                | {m[0] for m in self.moves} | sweep)

    def renumbered(self, new_id: dict[int, int]) -> Goal:
        """The goal with object ids mapped through `new_id`."""
        n = new_id.__getitem__
        sweep = self.sweep
        if sweep is not None:
            sweep = SweepGoal(tuple(map(n, sweep.objects)), sweep.count, sweep.zone, sweep.line,
                              tuple(map(n, sweep.distractors)))
        return Goal(into={n(k): n(v) for k, v in self.into.items()}, order=[n(k) for k in self.order],
                    sequence={n(k): [n(c) for c in v] for k, v in self.sequence.items()},
                    rotate={n(k): v for k, v in self.rotate.items()}, clear=[n(k) for k in self.clear],
                    place={n(k): v for k, v in self.place.items()}, visit={n(k): v for k, v in self.visit.items()},
                    moves=[(n(o), None if s is None else n(s), xy) for o, s, xy in self.moves], sweep=sweep)


@dataclass
class Placed:
    """An object being laid out by a generator."""

    asset: str
    color: str
    texture: str
    size: str
    xy: tuple[float, float] | None = None  # set: a fixed place the layout keeps
    height: float = 0.0
    on: int | None = None  # lies on (or in) this object
    yaw: float | None = None  # None: drawn at random
    region: tuple[float, float, float, float] | None = None  # x0, x1, y0, y1 the layout places it in


class Retry(Exception):
    """This draw of a scene does not work out; the generator draws again."""


class Layout:
    """A generator's scratch pad: draws looks, lays objects out, says descriptions."""

    def __init__(self, params: SceneParams, cfg, catalogue: Catalogue, vocab: Vocabulary, camera,
                 rng: np.random.Generator):
        self.p, self.cfg, self.cat, self.vocab, self.camera, self.rng = params, cfg, catalogue, vocab, camera, rng
        self.objects: list[Placed] = []
        self.parts: dict[str, PromptPart] = {}
        self._words: dict[int, str] = {}
        self._synonyms: dict[tuple[str, str], str] = {}

    # -- drawing -------------------------------------------------------------------

    def choice(self, options):
        options = list(options)
        if not options:
            raise Retry("no option left")
        return options[int(self.rng.integers(len(options)))]

    def count(self, rng_range: tuple[int, int]) -> int:
        return int(self.rng.integers(rng_range[0], rng_range[1] + 1))

    def add(self, asset: str, color: str | None = None, texture: str | None = None, size: str | None = None,
            avoid: Callable[[str, str, str], bool] | None = None, container: bool = False) -> int:
        """Add an object; unset looks are drawn (containers from the container palette), rejecting
        looks for which `avoid(asset, color, texture)`."""
        a = self.cat.assets[asset]
        colors, textures = ((self.p.container_colors, self.p.container_textures) if container
                            else (self.p.colors, self.p.textures))
        for _ in range(50):
            c = color or self.choice([x for x in a.colors if x in colors] or a.colors)
            textured = [t for t in a.textures if t != PLAIN and t in textures]
            if texture is not None:
                t = texture
            elif textured and self.rng.random() < self.p.texture_prob:
                t = self.choice(textured)
            else:
                t = PLAIN if PLAIN in a.textures else self.choice(a.textures)
            if avoid is None or not avoid(asset, c, t):
                break
        else:
            raise Retry(f"no look of {asset} avoids the constraint")
        s = size or (self.p.container_size if container else self.p.object_size)
        self.objects.append(Placed(asset, c, t, s))
        return len(self.objects) - 1

    def fill(self, assets: list[str], count: int, avoid=None) -> list[int]:
        """Add `count` distractors drawn from `assets`."""
        return [self.add(self.choice(assets), avoid=avoid) for _ in range(count)]

    def containers(self, n: int) -> list[int]:
        """n containers with distinct colors."""
        out: list[int] = []
        for _ in range(n):
            used = {self.objects[c].color for c in out}
            out.append(self.add(self.choice(self.p.containers), container=True, avoid=lambda a, c, t: c in used))
        return out

    def fix(self, i: int, xy: tuple[float, float], yaw: float | None = None) -> None:
        """Object i stands at `xy` (with `yaw` if given); the layout places the others around it."""
        self.objects[i].xy, self.objects[i].yaw = (float(xy[0]), float(xy[1])), yaw

    def put_on(self, i: int, support: int, inside: bool = False) -> None:
        """Object i starts on top of (or inside) `support`."""
        self.objects[i].on = support
        self.objects[i].height = 0.15 * self.height(support) if inside else self.height(support) + 0.002

    # -- geometry ------------------------------------------------------------------

    def radius(self, i: int) -> float:
        o = self.objects[i]
        return self.cat.size_of(o.asset, o.size)

    def height(self, i: int) -> float:
        o = self.objects[i]
        return self.cat.assets[o.asset].height * self.cat.sizes[o.size]

    def area(self) -> tuple[float, float, float, float]:
        hx, hy = (a / 2 for a in self.cfg.scene.placement_area)
        return -hx, hx, -hy, hy

    def place(self, constraint: Callable[[dict[int, np.ndarray]], bool] | None = None, tries: int = 200) -> None:
        """Non-overlapping positions for every free object (fixed ones stay) such that
        `constraint(camera-frame positions)` holds."""
        fixed = {i: o.xy for i, o in enumerate(self.objects) if o.xy is not None and o.on is None}
        free = [i for i, o in enumerate(self.objects) if o.xy is None and o.on is None]
        taken = [(xy, self.radius(i)) for i, xy in fixed.items()]
        for _ in range(tries):
            xy = self.scatter(free, taken)
            if xy is None:
                continue
            xy.update(fixed)
            for i, o in enumerate(self.objects):
                if o.on is not None:
                    xy[i] = xy[o.on]
            if constraint is None or constraint(self.cam(xy)):
                for i, o in enumerate(self.objects):
                    o.xy = xy[i]
                return
        raise Retry("no layout satisfies the task's constraint")

    def scatter(self, items: list[int], taken: list[tuple[tuple[float, float], float]] = ()
                ) -> dict[int, tuple[float, float]] | None:
        """Random positions for `items` clear of each other and of the `taken` (place, radius) discs,
        each within its own region, else the placement area; None if none was found."""
        clearance = self.cfg.scene.clearance
        out: dict[int, tuple[float, float]] = {}
        discs = list(taken)
        for i in items:
            x0, x1, y0, y1 = self.objects[i].region or self.area()
            r = self.radius(i)
            for _ in range(60):
                x, y = self.rng.uniform(x0 + r, x1 - r), self.rng.uniform(y0 + r, y1 - r)
                if all(math.hypot(x - px, y - py) >= r + pr + clearance for (px, py), pr in discs):
                    out[i] = (float(x), float(y))
                    discs.append((out[i], r))
                    break
            else:
                return None
        return out

    def cam(self, xy: dict[int, tuple[float, float]]) -> dict[int, np.ndarray]:
        """Camera-frame positions (x right, z = depth) of object centres at `xy`."""
        return {i: camlib.to_camera_frame(self.camera, np.array([[x, y, self.objects[i].height + self.height(i) / 2]]))[0]
                for i, (x, y) in xy.items()}

    def pixel(self, xy: tuple[float, float], z: float = 0.0) -> tuple[int, int]:
        """The pixel (rounded) where world point (x, y, z) is seen."""
        uv, _ = camlib.project(self.camera, np.array([[xy[0], xy[1], z]]))
        return int(round(float(uv[0, 0]))), int(round(float(uv[0, 1])))

    # -- words ---------------------------------------------------------------------

    def attrs(self, i: int) -> dict[str, str]:
        o = self.objects[i]
        return {"shape": self.cat.assets[o.asset].shape, "color": o.color, "texture": o.texture}

    def describe(self, i: int, subsets=_DESC_SUBSETS) -> str:
        """The words of the shortest description that names object i alone (the same words each time)."""
        if i in self._words:
            return self._words[i]
        mine = self.attrs(i)
        for subset in subsets:
            if "texture" in subset and mine["texture"] == PLAIN:
                continue
            values = {k: mine[k] for k in subset}
            if not any(all(self.attrs(j)[k] == v for k, v in values.items()) for j in range(len(self.objects)) if j != i):
                self._words[i] = self.say(**values)
                return self._words[i]
        raise Retry(f"object {i} cannot be told apart")

    def say(self, **values: str | None) -> str:
        """The words of a description ('small red striped cube'), each value said by one word
        throughout the episode ("gray" is not "grey" elsewhere in the same instruction)."""
        desc = dict(desc_of(**values))
        words = [self.word(a, desc[a]) for a in ("size", "color", "texture") if a in desc]
        words.append(self.word("shape", desc["shape"]) if "shape" in desc else self.word("generic", ""))
        return " ".join(words)

    def word(self, kind: str, value: str) -> str:
        """The word for one attribute value ("red", "striped"; kind "generic": the noun of a
        description without a shape), the same each time in the episode."""
        key = (kind, value)
        if key not in self._synonyms:
            if kind == "generic":
                self._synonyms[key] = self.choice(self.vocab.generic)
            else:
                self._synonyms[key] = self.vocab.with_values(kind, [value]).say(kind, value, self.rng)
        return self._synonyms[key]

    def look_words(self, asset: str, color: str | None = None, texture: str | None = None, size: str | None = None) -> str:
        """The full description of a look ('small red striped heart'; plain is never said)."""
        return self.say(size=size, color=color, texture=None if texture in (None, PLAIN) else texture,
                        shape=self.cat.assets[asset].shape)

    def full_words(self, i: int) -> str:
        """Color, texture and shape of object i (how its own picture in a prompt reads)."""
        o = self.objects[i]
        return self.look_words(o.asset, o.color, o.texture)

    def scene_text(self, word: str, items: list[tuple[str, tuple[float, float], float]]) -> str:
        """The text form of a scene image: '<word> with the red heart at (80, 120) and the ...' for
        (description, world x-y, height of the object's bottom) items."""
        parts = [f"the {words} at ({u}, {v})" for words, xy, z in items for u, v in [self.pixel(xy, z)]]
        return f"{word} with " + " and ".join(parts)

    # -- prompt images -------------------------------------------------------------

    def part(self, name: str, items: list[tuple[int | Placed, tuple[float, float], float, float]]) -> None:
        """Prompt image `name`: (object index or look, world x-y, bottom height, yaw) items."""
        objects, heights = [], []
        for what, xy, z, yaw in items:
            o = self.objects[what] if isinstance(what, int) else what
            objects.append(ObjectSpec(o.asset, o.color, o.texture, o.size, float(xy[0]), float(xy[1]), float(yaw)))
            heights.append(float(z))
        self.parts[name] = PromptPart(tuple(objects), tuple(heights))

    def object_part(self, name: str, what: int | Placed) -> None:
        """Prompt image `name`: one object (index or look) alone in the middle of the table."""
        self.part(name, [(what, (0.0, 0.0), 0.0, 0.0)])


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
    lay.object_part("obj", target)
    lay.object_part("container", goal_c)
    return {"obj": lay.describe(target), "container": lay.describe(goal_c)}, Goal(into={target: goal_c}, order=[target])


def gen_scene_understanding(lay: Layout) -> tuple[dict, Goal]:
    """VIMA: the object of one color that appears in the scene image (same-colored objects of other
    shapes and same-shaped containers of other colors distract in the workspace)."""
    p = lay.p
    color = lay.choice(p.colors)
    base_color = lay.choice([c for c in p.container_colors if c != color])
    shape = lay.choice(p.objects)
    target = lay.add(shape, color=color, texture=PLAIN)
    base_asset = lay.choice(p.containers)
    base = lay.add(base_asset, color=base_color, texture=PLAIN, container=True)
    for _ in range(lay.count(p.distractors)):
        if lay.rng.random() < 0.5:
            lay.add(lay.choice([a for a in _distractor_assets(p) if a != shape]), color=color, texture=PLAIN)
        else:
            lay.add(base_asset, color=lay.choice([c for c in p.container_colors if c not in (color, base_color)]),
                    texture=PLAIN, container=True)
    lay.place()
    # the scene image: the target elsewhere and an object of another color
    other = Placed(lay.choice(_distractor_assets(p)), lay.choice([c for c in p.colors if c != color]), PLAIN,
                   p.object_size)
    lay.objects.append(other)
    k = len(lay.objects) - 1
    spots = lay.scatter([target, k])
    lay.objects.pop()
    if spots is None:
        raise Retry("no room for the scene image")
    items = [(target, spots[target]), (other, spots[k])]
    order = lay.rng.permutation(2)
    lay.part("scene", [(items[j][0], items[j][1], 0.0, 0.0) for j in order])
    words = [lay.full_words(target), lay.look_words(other.asset, other.color)]
    scene = lay.scene_text("scene", [(words[j], items[j][1], 0.0) for j in order])
    lay.object_part("base_texture", base)
    return ({"texture": lay.word("color", color), "scene": scene, "base_texture": lay.word("color", base_color)},
            Goal(into={target: base}, order=[target]))


def gen_rotate(lay: Layout) -> tuple[dict, Goal]:
    """VIMA turns clockwise seen from above: the goal turns by minus the angle."""
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    lay.fill(_distractor_assets(p), lay.count(p.distractors))
    lay.place()
    angle = int(lay.choice(p.angles))
    lay.object_part("obj", target)
    return {"obj": lay.describe(target), "angle": str(angle)}, Goal(rotate={target: -float(angle)})


def _rearranged(lay: Layout) -> tuple[list[int], dict[int, tuple[float, float]], str]:
    """Objects, their goal places (clear of every object now) and the goal scene's text form."""
    p = lay.p
    n = int(lay.rng.choice([1, 2, 3], p=[0.4, 0.4, 0.2]))
    dragged = [lay.add(lay.choice(p.objects)) for _ in range(n)]
    lay.fill(_distractor_assets(p), 1 if n == 1 else 0)
    lay.place()
    taken = [(o.xy, lay.radius(i)) for i, o in enumerate(lay.objects)]  # clear of where everything stands now
    spots = None
    for _ in range(50):
        spots = lay.scatter(dragged, taken)
        if spots is not None:
            break
    if spots is None:
        raise Retry("no room for the goal places")
    goals = {i: spots[i] for i in dragged}
    lay.part("scene", [(i, goals[i], 0.0, lay.objects[i].yaw or 0.0) for i in dragged])
    text = lay.scene_text("scene", [(lay.describe(i), goals[i], 0.0) for i in dragged])
    return dragged, goals, text


def gen_rearrange(lay: Layout) -> tuple[dict, Goal]:
    dragged, goals, text = _rearranged(lay)
    return {"scene": text}, Goal(place=goals)


def gen_rearrange_then_restore(lay: Layout) -> tuple[dict, Goal]:
    dragged, goals, text = _rearranged(lay)
    return {"scene": text}, Goal(visit={i: [goals[i], lay.objects[i].xy] for i in dragged})


def _adjective_scene(lay: Layout, distractors: int) -> tuple[dict, int, int]:
    """novel_adj's scene: two objects of one shape and look that differ in size, a container, and
    distractors of other shapes. The slots define the adjective by example pairs."""
    p = lay.p
    adjective = lay.choice(p.adjectives)
    less = bool(lay.rng.random() < 0.5)
    means_smaller = bool(lay.rng.random() < 0.5)  # VIMA's "smaller/larger" (its height and shade variants
    # need non-uniform scaling and color shades the catalogue does not have)
    want_small = means_smaller != less
    shape = lay.choice(p.objects)
    target = lay.add(shape, size="small" if want_small else "large")
    o = lay.objects[target]
    lay.add(shape, color=o.color, texture=o.texture, size="large" if want_small else "small")
    base = lay.containers(1)[0]
    lay.fill([a for a in _distractor_assets(p) if a != shape], distractors)
    lay.place()
    slots = {"adj": adjective, "adv": "less " if less else "", "obj": lay.say(shape=lay.cat.assets[shape].shape),
             "base": lay.describe(base)}
    blicker, other = ("small", "large") if means_smaller else ("large", "small")
    for k in range(1, p.supports + 1):
        asset, color = lay.choice(p.objects), lay.choice(p.colors)
        for slot, size in ((f"blicker{k}", blicker), (f"less_blicker{k}", other)):
            slots[slot] = lay.look_words(asset, color, size=size)
            lay.object_part(slot, Placed(asset, color, PLAIN, size))
    lay.object_part("obj", Placed(shape, "gray", PLAIN, "small"))  # VIMA: a neutral picture, no hint at the size
    lay.object_part("base", base)
    return slots, target, base


def gen_novel_adj(lay: Layout) -> tuple[dict, Goal]:
    slots, target, base = _adjective_scene(lay, lay.count(lay.p.distractors))
    return slots, Goal(into={target: base}, order=[target])


def _noun_slots(lay: Layout, target: int, base: int) -> dict:
    """Made-up names for the target and the container, defined by their (neutral) pictures."""
    obj_noun, base_noun = (str(w) for w in lay.rng.choice(lay.p.novel_words, size=2, replace=False))
    for slot, i in (("obj_picture", target), ("base_picture", base)):
        o = lay.objects[i]
        lay.object_part(slot, Placed(o.asset, "gray", PLAIN, o.size))
    return {"obj_noun": obj_noun, "base_noun": base_noun,
            "obj_picture": lay.say(shape=lay.attrs(target)["shape"]),
            "base_picture": lay.say(shape=lay.attrs(base)["shape"])}


def gen_novel_noun(lay: Layout) -> tuple[dict, Goal]:
    """VIMA: distractors share no shape with the target or the container (their pictures are neutral)."""
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    base = lay.containers(1)[0]
    shape = lay.objects[target].asset
    lay.fill([a for a in _distractor_assets(p) if a != shape], lay.count(p.distractors))
    lay.place()
    return _noun_slots(lay, target, base), Goal(into={target: base}, order=[target])


def gen_novel_adj_and_noun(lay: Layout) -> tuple[dict, Goal]:
    slots, target, base = _adjective_scene(lay, 2)
    del lay.parts["obj"], lay.parts["base"]
    slots.pop("obj"), slots.pop("base")
    return {**slots, **_noun_slots(lay, target, base)}, Goal(into={target: base}, order=[target])


def gen_twist(lay: Layout) -> tuple[dict, Goal]:
    """VIMA: 'twist' is defined by three before/after pictures of an object turned by one angle;
    every object of one color (one or two of the three) must be turned by it."""
    p = lay.p
    color = lay.choice(p.colors)
    n = 1 + int(lay.rng.integers(2))
    dragged = [lay.add(lay.choice(p.objects), color=color, texture=PLAIN) for _ in range(n)]
    for _ in range(3 - n):
        lay.add(lay.choice(p.objects), color=lay.choice([c for c in p.colors if c != color]))
    lay.place()
    angle = int(lay.choice(p.angles))
    slots = {"texture": lay.word("color", color)}
    x0, x1, y0, y1 = lay.area()
    for k in range(1, p.supports + 1):
        example = Placed(lay.objects[lay.choice(dragged)].asset, lay.choice([c for c in p.colors if c != color]),
                         PLAIN, p.object_size)
        xy = (float(lay.rng.uniform(x0 / 2, x1 / 2)), float(lay.rng.uniform(y0 / 2, y1 / 2)))
        before = int(lay.rng.integers(360))
        after = (before - angle) % 360
        words = lay.look_words(example.asset, example.color)
        for slot, deg in ((f"before{k}", before), (f"after{k}", after)):
            slots[slot] = f"the {words} turned {deg} degrees"
            lay.part(slot, [(example, xy, 0.0, math.radians(deg))])
    return slots, Goal(rotate={i: -float(angle) for i in dragged})


def gen_follow_motion(lay: Layout) -> tuple[dict, Goal]:
    """VIMA: the object walks over corners of a polygon around the centre (one step left or right
    each frame) past a distractor standing in the middle."""
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    other = lay.add(lay.choice(_distractor_assets(p)))
    x0, x1, y0, y1 = lay.area()
    rx, ry = 0.65 * x1, 0.62 * y1
    corners = [(rx * math.cos(2 * math.pi * k / 5), ry * math.sin(2 * math.pi * k / 5)) for k in range(5)]
    k = int(lay.rng.integers(5))
    walk = [k]
    for _ in range(2):
        walk.append((walk[-1] + (1 if lay.rng.random() < 0.5 else -1)) % 5)
    lay.fix(target, corners[k], 0.0)
    lay.fix(other, (0.0, 0.0), 0.0)
    lay.place()
    words = [lay.describe(target), lay.describe(other)]
    slots = {"obj": words[0]}
    for f, c in enumerate(walk, start=1):
        lay.part(f"frame{f}", [(target, corners[c], 0.0, 0.0), (other, (0.0, 0.0), 0.0, 0.0)])
        slots[f"frame{f}"] = lay.scene_text("frame", [(words[0], corners[c], 0.0), (words[1], (0.0, 0.0), 0.0)])
    lay.object_part("obj", target)
    return slots, Goal(visit={target: [corners[c] for c in walk[1:]]})


def gen_follow_order(lay: Layout) -> tuple[dict, Goal]:
    """VIMA: three objects of one shape in a row; the frames show two moves, each taking the top
    object of one stack onto another stack."""
    p = lay.p
    shape = lay.choice(p.objects)
    colors = [str(c) for c in lay.rng.choice(p.colors, size=3, replace=False)]
    blocks = [lay.add(shape, color=c, texture=PLAIN) for c in colors]
    x0, x1, _, _ = lay.area()
    bases = [(0.55 * x0, -0.02), (0.0, -0.02), (0.55 * x1, -0.02)]
    for i, xy in zip(blocks, bases):
        lay.fix(i, xy, 0.0)
    lay.fill([a for a in _distractor_assets(p) if a != shape], 1)
    lay.place()
    stacks = [[b] for b in blocks]
    frames = [[list(s) for s in stacks]]
    moves = []
    for _ in range(2):
        source = lay.choice([k for k, s in enumerate(stacks) if s])
        dest = lay.choice([k for k in range(3) if k != source])
        obj = stacks[source].pop()
        support = stacks[dest][-1] if stacks[dest] else None
        stacks[dest].append(obj)
        moves.append((obj, support, bases[dest]))
        frames.append([list(s) for s in stacks])
    h = lay.height(blocks[0])
    slots = {}
    for f, frame in enumerate(frames, start=1):
        items = [(b, bases[k], level * h) for k, stack in enumerate(frame) for level, b in enumerate(stack)]
        lay.part(f"frame{f}", [(b, xy, z, 0.0) for b, xy, z in items])
        slots[f"frame{f}"] = lay.scene_text("frame", [(lay.describe(b), xy, z) for b, xy, z in items])
    return slots, Goal(moves=moves)


def _zone_inside(lay: Layout, i: int) -> tuple[float, float, float, float]:
    """The inside of a three-sided rectangle (open towards -y) at its place: between its side walls,
    from its open side to its back wall."""
    o = lay.objects[i]
    boxes = [(m.vertices.min(axis=0), m.vertices.max(axis=0)) for m in lay.cat.part_meshes(o.asset, lay.cat.sizes[o.size])]
    back = max(boxes, key=lambda b: b[1][1])
    sides = [b for b in boxes if b is not back]
    left = max(b[1][0] for b in sides if b[1][0] <= 0)
    right = min(b[0][0] for b in sides if b[0][0] >= 0)
    y_open, y_back = min(b[0][1] for b in sides), back[0][1]
    x, y = o.xy
    return x + (left + right) / 2, y + (y_open + y_back) / 2, (right - left) / 2, (y_back - y_open) / 2


def _half_extents(lay: Layout, i: int) -> tuple[float, float]:
    """Half extents (x, y) of object i's footprint box at yaw 0."""
    o = lay.objects[i]
    verts = np.concatenate([m.vertices for m, _ in lay.cat.meshes(o.asset, lay.cat.sizes[o.size])])
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    return float(hi[0] - lo[0]) / 2, float(hi[1] - lo[1]) / 2


def _rect(lay: Layout, i: int) -> tuple[float, float, float, float]:
    """Centre and half extents of object i's footprint box (yaw 0)."""
    return (*lay.objects[i].xy, *_half_extents(lay, i))


def _gen_sweep(touching: bool) -> Callable[[Layout], tuple[dict, Goal]]:
    """VIMA: sweep some small blocks of one color into a three-sided rectangle with the spatula; the
    boundary line lies inside the rectangle (not to be exceeded) or across the way in front of its
    open side (not to be touched). As many blocks of another color wait aside."""

    def gen(lay: Layout) -> tuple[dict, Goal]:
        p = lay.p
        n = int(lay.rng.choice([1, 2, 3], p=[0.5, 0.25, 0.25]))
        zone_color = lay.choice(p.container_colors)
        zone = lay.add(p.zone, color=zone_color, texture=PLAIN, size="small", container=True)
        lay.fix(zone, (0.0, 0.05), 0.0)
        inside = _zone_inside(lay, zone)
        cx, cy, hx, hy = inside
        y_open = cy - hy
        line = lay.add(p.line, color=lay.choice([c for c in p.container_colors if c != zone_color]), texture=PLAIN,
                       size="tiny" if touching else "small", container=True)
        if touching:  # across the way in: it reaches past one side wall and leaves a gap at the other
            side = 1.0 if lay.rng.random() < 0.5 else -1.0
            lay.fix(line, (cx + side * (hx + 0.02 - _half_extents(lay, line)[0]), y_open - 0.03), 0.0)
        else:  # inside, across the rectangle
            lay.fix(line, (cx, y_open + float(lay.rng.uniform(0.5, 0.7)) * 2 * hy), 0.0)
        color = lay.choice(p.colors)
        other = lay.choice([c for c in p.colors if c != color])
        x0, x1, y0, _ = lay.area()
        front = y_open - (0.06 if touching else 0.03)
        swept = [lay.add(p.objects[0], color=color, texture=PLAIN, size="tiny") for _ in range(n)]
        for i in swept:
            lay.objects[i].region = (cx - 0.7 * hx, cx + 0.7 * hx, y0, front)
        aside = [lay.add(p.objects[0], color=other, texture=PLAIN, size="tiny") for _ in range(n)]
        right = lay.rng.random() < 0.5
        for i in aside:
            lay.objects[i].region = (cx + hx + 0.03, x1, y0, front) if right else (x0, cx - hx - 0.03, y0, front)
        lay.place()
        quantity = lay.choice([w for w, k in QUANTITIES.items() if k <= n] + ["all"])
        count = n if quantity == "all" else QUANTITIES[quantity]
        lay.object_part("swept", swept[0])
        lay.object_part("bounds", zone)
        lay.object_part("constraint", line)
        slots = {"quantity": quantity, "swept": lay.full_words(swept[0]), "bounds": lay.full_words(zone),
                 "constraint": lay.full_words(line)}
        return slots, Goal(sweep=SweepGoal(tuple(swept), count, inside, _rect(lay, line), tuple(aside)))

    return gen


def _gen_same(attr: str) -> Callable[[Layout], tuple[dict, Goal]]:
    """Our same_color: every object sharing the reference object's color goes into a container."""

    def gen(lay: Layout) -> tuple[dict, Goal]:
        p = lay.p
        ref = lay.add(lay.choice(p.objects))
        value = lay.attrs(ref)[attr]
        same = lambda a, c, t: {"shape": lay.cat.assets[a].shape, "color": c, "texture": t}[attr] == value  # noqa: E731
        matches = [lay.add(lay.choice(p.objects), **{attr: value}) for _ in range(lay.count(p.matches))]
        box = lay.add(lay.choice(p.containers), container=True, avoid=same)
        lay.fill(_distractor_assets(p), lay.count(p.distractors), avoid=same)
        lay.place()
        return ({"ref": lay.describe(ref), "container": lay.describe(box)},
                Goal(into={m: box for m in matches}, order=matches))

    return gen


def gen_same_texture(lay: Layout) -> tuple[dict, Goal]:
    """VIMA: the container has a texture; two objects share it and go into the container, one does not."""
    p = lay.p
    base_asset = lay.choice(p.containers)
    texture = lay.choice([t for t in lay.cat.assets[base_asset].textures if t != PLAIN and t in p.container_textures])
    base = lay.add(base_asset, texture=texture, container=True)
    matches = [lay.add(lay.choice(p.objects), texture=texture) for _ in range(2)]
    lay.fill(_distractor_assets(p), max(1, lay.count(p.distractors)), avoid=lambda a, c, t: t == texture)
    lay.place()
    lay.object_part("base", base)
    return {"base": lay.full_words(base)}, Goal(into={m: base for m in matches}, order=matches)


def gen_same_shape(lay: Layout) -> tuple[dict, Goal]:
    """VIMA's same profile: objects whose outline seen from above is of the container's kind (square or
    round) go into it, the others stay."""
    p = lay.p
    square = square_profile_shapes()
    base = lay.add(lay.choice(p.containers), container=True)
    base_square = lay.attrs(base)["shape"] in square
    alike = [a for a in p.objects if (lay.cat.assets[a].shape in square) == base_square]
    unlike = [a for a in _distractor_assets(p) if (lay.cat.assets[a].shape in square) != base_square]
    matches = [lay.add(lay.choice(alike)) for _ in range(2)]
    lay.fill(unlike, max(1, lay.count(p.distractors)))
    lay.place()
    lay.object_part("base", base)
    return {"base": lay.full_words(base)}, Goal(into={m: base for m in matches}, order=matches)


def gen_old_neighbor(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    target = lay.add(lay.choice(p.objects))
    neighbor = lay.add(lay.choice(p.objects))
    box = lay.containers(1)[0]
    others = lay.fill(_distractor_assets(p), lay.count(p.distractors))
    direction = lay.choice(p.directions)
    axis, sign = REL_AXIS[DIRECTION_RELATIONS[direction]]

    def ok(cam: dict[int, np.ndarray]) -> bool:
        # the neighbour is the only object on that side of the target
        t = cam[target][axis]
        if sign * (cam[neighbor][axis] - t) < p.margin:
            return False
        return all(sign * (cam[j][axis] - t) < -p.margin for j in [box, *others])

    lay.place(ok)
    lay.object_part("obj", target)
    lay.object_part("container", box)
    return ({"obj": lay.describe(target), "container": lay.describe(box), "direction": direction},
            Goal(into={target: box, neighbor: box}, order=[target, neighbor]))


def gen_pick_in_order(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    start, first, second = lay.containers(3)
    target = lay.add(lay.choice(p.objects))
    lay.put_on(target, start, inside=True)
    lay.fill(_distractor_assets(p), lay.count(p.distractors))
    lay.place()
    for slot, i in (("obj", target), ("first", first), ("second", second)):
        lay.object_part(slot, i)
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


def gen_spatial(lay: Layout) -> tuple[dict, Goal]:
    p = lay.p
    shape_asset = lay.choice(p.objects)
    anchor = lay.add(lay.choice(p.anchors))
    group = [lay.add(shape_asset) for _ in range(lay.count((2, 3)))]
    target = group[0]
    box = lay.containers(1)[0]
    lay.fill([a for a in _distractor_assets(p) if a != shape_asset], lay.count((1, 2)))
    relation = lay.choice(p.relations)
    axis, sign = REL_AXIS[relation]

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


def _supports(*names: str, k: int = 3) -> tuple[str, ...]:
    return tuple(f"{n}{i}" for i in range(1, k + 1) for n in names)


SWEEP_GENERATORS = ("sweep_without_exceeding", "sweep_without_touching")  # they read `zone` and `line`
_ADJ_SLOTS = ("adj", "adv") + _supports("blicker", "less_blicker")
_NOUN_SLOTS = ("obj_noun", "base_noun", "obj_picture", "base_picture")

GENERATORS: dict[str, tuple[Callable[[Layout], tuple[dict, Goal]], tuple[str, ...]]] = {
    # name: (generator, the slots it fills)
    "visual_manipulation": (gen_visual_manipulation, ("obj", "container")),
    "scene_understanding": (gen_scene_understanding, ("texture", "scene", "base_texture")),
    "rotate": (gen_rotate, ("obj", "angle")),
    "rearrange": (gen_rearrange, ("scene",)),
    "rearrange_then_restore": (gen_rearrange_then_restore, ("scene",)),
    "novel_adj": (gen_novel_adj, _ADJ_SLOTS + ("obj", "base")),
    "novel_noun": (gen_novel_noun, _NOUN_SLOTS),
    "novel_adj_and_noun": (gen_novel_adj_and_noun, _ADJ_SLOTS + _NOUN_SLOTS),
    "twist": (gen_twist, ("texture",) + _supports("before", "after")),
    "follow_motion": (gen_follow_motion, ("obj", "frame1", "frame2", "frame3")),
    "follow_order": (gen_follow_order, ("frame1", "frame2", "frame3")),
    "sweep_without_exceeding": (_gen_sweep(False), ("quantity", "swept", "bounds", "constraint")),
    "sweep_without_touching": (_gen_sweep(True), ("quantity", "swept", "bounds", "constraint")),
    "same_texture": (gen_same_texture, ("base",)),
    "same_shape": (gen_same_shape, ("base",)),
    "same_color": (_gen_same("color"), ("ref", "container")),
    "manipulate_old_neighbor": (gen_old_neighbor, ("obj", "container", "direction")),
    "pick_in_order_then_restore": (gen_pick_in_order, ("obj", "first", "second")),
    "interfering_manipulation": (gen_interfering, ("obj", "container")),
    "spatial": (gen_spatial, ("obj", "relation", "anchor", "container")),
    "knowledge": (gen_knowledge, ("fact_np", "fact_vp", "container")),
}
