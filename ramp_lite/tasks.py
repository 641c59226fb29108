"""The task suite: instructions, levels, episodes, success checks and oracle policies.

The suite is data (`configs/ramp/tasks.yaml`, loaded by `load_suite`): per task a
description, the robot primitives it needs, a scene generator
(`ramp_lite.task_scenes.GENERATORS`), instruction templates with `{slot}` fields (VIMA-Bench's
own prompt template first, then plain phrasings) each with paraphrases (the "enriched" set,
like the paper's GPT-4 enriched instructions), scene parameters and tolerances; and the
generalization levels of VIMA-Bench (`levels`): L1 new placements, L2 new combinations of
looks (objects take the containers' colors and textures and the other way round), L3 objects
held out of the codebase's demonstrations and of the perceptor's training data
(`Suite.held_out_assets`), L4 tasks whose demonstrations the planner does not get.

Success is checked in the VIMABench manner from the simulator state, the robot's event log
and the motion trace (`Suite.check`): targets inside their goal containers (plus
`tolerance`), rotated objects within `yaw_tolerance_deg` of their goal yaw and
`position_tolerance` of where they were, objects where a goal scene has them
(`place_tolerance`), visits and moves in the asked order, stacks as shown, the asked number of
objects swept into a zone without touching its line; it fails when a distractor was moved into
a goal container or an object left the workspace. `Suite.run_oracle` solves an episode with
ground-truth world actions (no planner, no perception) and proves that each task is solvable.
"""

from __future__ import annotations

import math
import string
import zlib
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np

from gcmp.config import config_error, load_config
from gcmp.data_gen import camera as camlib
from gcmp.data_gen.catalogue import Catalogue
from gcmp.data_gen.scene import ObjectSpec
from gcmp.data_gen.templates import Vocabulary, load_templates
from gcmp.errors import GcmpError
from ramp_lite.api import ACTION_NAMES, Point
from ramp_lite.env import EnvConfig, EnvScene, TabletopEnv, sample_view
from ramp_lite.grammar import DEFAULT_SUITE
from ramp_lite.tables import LEVELS
from ramp_lite.task_scenes import (DIRECTION_RELATIONS, GENERATORS, REL_AXIS, SWEEP_GENERATORS, Goal, Layout,
                                   PromptPart, Retry, SceneParams)

VARIANTS = ("plain", "enriched")
ASSET_POOLS = (  # the SceneParams fields that list assets a scene may show
    "objects", "distractor_objects", "containers", "anchors", "blockers")


@dataclass
class TemplateSpec:
    """One instruction template and its paraphrases.

    Args:
        plain: the template, with `{slot}` fields.
        enriched: paraphrases with the same slots (the enriched set).
    """

    plain: str
    enriched: list[str] = field(default_factory=list)


@dataclass
class TaskSpec:
    """One task of the suite.

    Args:
        description: one line on what the task asks.
        generator: the scene generator (a key of `ramp_lite.task_scenes.GENERATORS`).
        primitives: the robot API actions a program needs for it (pick_place, rotate, push, sweep).
        templates: instruction templates with their paraphrases (VIMA-Bench's wording first).
        scene: scene parameters.
        tolerance: a target counts as inside a container up to this far beyond its outline (m).
        position_tolerance: a rotated object may move this far (m).
        place_tolerance: an object counts as where a goal scene or frame has it within this distance (m).
        yaw_tolerance_deg: a rotated object's yaw must be this close to its goal (degrees).
    """

    description: str
    generator: str
    templates: list[TemplateSpec]
    primitives: list[str] = field(default_factory=lambda: ["pick_place"])
    scene: SceneParams = field(default_factory=SceneParams)
    tolerance: float = 0.005
    position_tolerance: float = 0.03
    place_tolerance: float = 0.03
    yaw_tolerance_deg: float = 15.0


@dataclass
class LevelSpec:
    """One generalization level (VIMA-Bench's evaluation partitions).

    Args:
        description: one line on what is new at this level.
        tasks: the tasks played at this level.
        swap_looks: manipulated objects take the containers' colors and textures and the
            other way round (new combinations of seen looks, L2).
        held_out_objects: assets the manipulated objects are drawn from instead (L3); no
            scene of another level, no demonstration and no training scene has them.
        held_out_containers: assets the containers are drawn from instead (L3).
        without_demonstrations: the planner's codebase loses the demonstrations of this
            level's tasks (L4).
    """

    description: str
    tasks: list[str]
    swap_looks: bool = False
    held_out_objects: list[str] = field(default_factory=list)
    held_out_containers: list[str] = field(default_factory=list)
    without_demonstrations: bool = False


@dataclass
class SuiteConfig:
    """The task suite (`configs/ramp/tasks.yaml`).

    Args:
        tasks: task name -> task.
        levels: level name (L1..L4) -> level.
        assets: extra asset catalogues (paths relative to the suite file) the suite's scenes use.
        env: the environment settings.
    """

    tasks: dict[str, TaskSpec]
    levels: dict[str, LevelSpec] = field(default_factory=dict)
    assets: list[str] = field(default_factory=list)
    env: EnvConfig = field(default_factory=EnvConfig)

    def validate(self) -> None:
        if not self.tasks:
            raise config_error("tasks", "the suite has no tasks")
        for name, task in self.tasks.items():
            where = f"tasks.{name}"
            if task.generator not in GENERATORS:
                raise config_error(f"{where}.generator",
                                   f"unknown generator '{task.generator}' (known: {', '.join(sorted(GENERATORS))})")
            for i, primitive in enumerate(task.primitives):
                if primitive not in ACTION_NAMES:
                    raise config_error(f"{where}.primitives[{i}]",
                                       f"unknown primitive '{primitive}' (known: {', '.join(ACTION_NAMES)})")
            if not task.templates:
                raise config_error(f"{where}.templates", "needs at least one template")
            known = GENERATORS[task.generator][1]
            for i, t in enumerate(task.templates):
                slots = _template_slots(t.plain, f"{where}.templates[{i}].plain", known)
                for j, p in enumerate(t.enriched):
                    key = f"{where}.templates[{i}].enriched[{j}]"
                    if _template_slots(p, key, known) != slots:
                        raise config_error(key, f"uses slots {sorted(_template_slots(p, key, known))}, "
                                                f"the template {sorted(slots)}")
            for key, message in task.scene.problems():
                raise config_error(f"{where}.scene.{key}", message)
            for key, value in (("tolerance", task.tolerance), ("position_tolerance", task.position_tolerance),
                               ("place_tolerance", task.place_tolerance), ("yaw_tolerance_deg", task.yaw_tolerance_deg)):
                if value < 0:
                    raise config_error(f"{where}.{key}", "must be >= 0")
        for level, spec in self.levels.items():
            if level not in LEVELS:
                raise config_error(f"levels.{level}", f"unknown level (known: {', '.join(LEVELS)})")
            for i, task in enumerate(spec.tasks):
                if task not in self.tasks:
                    raise config_error(f"levels.{level}.tasks[{i}]", f"unknown task '{task}'")


def _template_slots(text: str, key: str, known: Sequence[str]) -> set[str]:
    """The `{slot}` names of a template; a malformed template or a slot the task's generator
    does not fill is an error naming `key`."""
    try:
        fields = list(string.Formatter().parse(text))
    except ValueError as exc:
        raise config_error(key, f"malformed template '{text}' ({exc})") from None
    slots = set()
    for _, name, spec, conversion in fields:
        if name is None:
            continue
        if not name.isidentifier() or spec or conversion:
            raise config_error(key, f"malformed slot '{{{name}{'!' + conversion if conversion else ''}"
                                    f"{':' + spec if spec else ''}}}' (write {{name}})")
        if name not in known:
            raise config_error(key, f"unknown slot '{{{name}}}' (this task's generator fills: {', '.join(known)})")
        slots.add(name)
    return slots


@dataclass
class Episode:
    """One episode of a task at a level: the scene, the instruction (plain and enriched), the goal
    and the prompt's image parts (slot -> what that image shows)."""

    task: str
    seed: int
    scene: EnvScene
    slots: dict[str, str]
    goal: Goal
    template: int
    plain: str
    enriched: str
    level: str = "L1"
    parts: dict[str, PromptPart] = field(default_factory=dict)

    def instruction(self, variant: str) -> str:
        """The plain or the enriched instruction."""
        check_variants([variant])
        return self.plain if variant == "plain" else self.enriched

    def part_scene(self, name: str) -> EnvScene:
        """The scene of prompt image `name` (seen by the episode's camera)."""
        part = self.parts[name]
        return EnvScene(spec=replace(self.scene.spec, objects=part.objects), heights=part.heights)


def check_variants(variants: Sequence[str]) -> None:
    """A clear error for an instruction variant that is not plain or enriched."""
    for v in variants:
        if v not in VARIANTS:
            raise GcmpError(f"unknown instruction variant '{v}' (choose from {', '.join(VARIANTS)})")


@lru_cache(maxsize=1)
def _vocabulary() -> Vocabulary:
    return load_templates().vocab


class Suite:
    """The loaded task suite: makes episodes, checks them, runs oracles."""

    def __init__(self, config: SuiteConfig, catalogue: Catalogue | None = None):
        self.config = config
        self.catalogue = catalogue or Catalogue.load()
        assets = self.catalogue.assets
        for key in ("containers", "fixtures", "markings"):
            for i, name in enumerate(getattr(config.env, key)):
                if name not in assets:
                    raise config_error(f"env.{key}[{i}]", f"unknown asset '{name}'")
        held_out = self.held_out_assets
        for level, spec in config.levels.items():
            for key in ("held_out_objects", "held_out_containers"):
                for i, name in enumerate(getattr(spec, key)):
                    if name not in assets:
                        raise config_error(f"levels.{level}.{key}[{i}]", f"unknown asset '{name}'")
        for name, task in config.tasks.items():
            p = task.scene
            for key in (*ASSET_POOLS, "novel_objects", "novel_containers"):
                for i, asset in enumerate(getattr(p, key)):
                    if asset not in assets:
                        raise config_error(f"tasks.{name}.scene.{key}[{i}]", f"unknown asset '{asset}'")
                    if key in ASSET_POOLS and asset in held_out:
                        raise config_error(f"tasks.{name}.scene.{key}[{i}]",
                                           f"'{asset}' is held out for level L3; it may only be in novel_objects "
                                           "or novel_containers")
            for key in ("containers", "novel_containers"):
                for c in getattr(p, key):
                    if c not in config.env.containers:
                        raise config_error(f"tasks.{name}.scene.{key}", f"'{c}' is not one of env.containers")
            for key in ("zone", "line") if task.generator in SWEEP_GENERATORS else ():
                if getattr(p, key) not in assets:
                    raise config_error(f"tasks.{name}.scene.{key}", f"unknown asset '{getattr(p, key)}'")
            for key in ("colors", "container_colors"):
                unknown = [c for c in getattr(p, key) if c not in self.catalogue.colors]
                if unknown:
                    raise config_error(f"tasks.{name}.scene.{key}", f"unknown color '{unknown[0]}'")
            for key in ("textures", "container_textures"):
                unknown = [t for t in getattr(p, key) if t not in self.catalogue.textures]
                if unknown:
                    raise config_error(f"tasks.{name}.scene.{key}", f"unknown texture '{unknown[0]}'")
            for key, known in (("relations", REL_AXIS), ("directions", DIRECTION_RELATIONS),
                               ("facts", _vocabulary().facts)):
                unknown = [v for v in getattr(p, key) if v not in known]
                if unknown:
                    raise config_error(f"tasks.{name}.scene.{key}",
                                       f"unknown value '{unknown[0]}' (known: {', '.join(sorted(known))})")

    @property
    def names(self) -> list[str]:
        return list(self.config.tasks)

    @property
    def levels(self) -> list[str]:
        """The suite's levels, in order."""
        return [level for level in LEVELS if level in self.config.levels]

    @property
    def held_out_assets(self) -> set[str]:
        """Assets held out for level L3: no scene of another level, no demonstration and no
        perceptor training scene may show them."""
        return {a for spec in self.config.levels.values() for a in (*spec.held_out_objects, *spec.held_out_containers)}

    def task(self, name: str) -> TaskSpec:
        if name not in self.config.tasks:
            raise GcmpError(f"unknown task '{name}' (known: {', '.join(self.config.tasks)})")
        return self.config.tasks[name]

    def level(self, name: str) -> LevelSpec:
        if name not in self.config.levels:
            raise GcmpError(f"unknown level '{name}' (the suite has: {', '.join(self.levels) or 'none'})")
        return self.config.levels[name]

    def level_tasks(self, level: str) -> list[str]:
        """The tasks played at `level`."""
        return list(self.level(level).tasks)

    def scene_params(self, name: str, level: str = "L1") -> SceneParams:
        """Task `name`'s scene parameters as `level` changes them."""
        p = self.task(name).scene
        spec = self.config.levels.get(level)
        if spec is None:
            if level != "L1":
                self.level(level)  # the error names the levels there are
            return p
        if spec.swap_looks:
            p = replace(p, colors=p.container_colors, container_colors=p.colors,
                        textures=p.container_textures, container_textures=p.textures)
        if spec.held_out_objects or spec.held_out_containers:
            p = replace(p, objects=p.novel_objects or list(spec.held_out_objects),
                        containers=p.novel_containers or list(spec.held_out_containers))
        return p

    def episode(self, name: str, seed: int, level: str = "L1") -> Episode:
        """Episode `seed` of task `name` at `level` (the same for the same suite, name, seed and level)."""
        task = self.task(name)
        params = self.scene_params(name, level)
        rng = np.random.default_rng([int(seed), zlib.crc32(name.encode()), zlib.crc32(level.encode())])
        cfg = self.config.env
        generate = GENERATORS[task.generator][0]
        for _ in range(50):
            view = sample_view(cfg, self.catalogue, [], rng)
            camera = camlib.make_camera(cfg.render.width, cfg.render.height, view.camera.fovy,
                                        view.camera.eye, view.camera.target)
            lay = Layout(params, cfg, self.catalogue, _vocabulary(), camera, rng)
            try:
                slots, goal = generate(lay)
            except Retry:
                continue
            break
        else:
            raise GcmpError(f"task '{name}' ({level}): could not generate a scene for seed {seed}; "
                            "loosen its scene parameters")
        # shuffle ids so that no perceptor gains from the order objects were added in
        perm = rng.permutation(len(lay.objects))
        new_id = {int(old): new for new, old in enumerate(perm)}
        objects, heights = [], []
        for old in perm:
            o = lay.objects[int(old)]
            yaw = o.yaw if o.yaw is not None else float(rng.uniform(-math.pi, math.pi))
            objects.append(ObjectSpec(o.asset, o.color, o.texture, o.size, o.xy[0], o.xy[1], yaw))
            heights.append(o.height)
        k = int(rng.integers(len(task.templates)))
        template = task.templates[k]
        enriched = template.enriched[int(rng.integers(len(template.enriched)))] if template.enriched else template.plain
        scene = EnvScene(spec=replace(view, objects=tuple(objects)), heights=tuple(heights))
        return Episode(task=name, seed=int(seed), scene=scene, slots=slots, goal=goal.renumbered(new_id), template=k,
                       plain=template.plain.format(**slots), enriched=enriched.format(**slots), level=level,
                       parts=dict(lay.parts))

    def part_images(self, env: TabletopEnv, episode: Episode) -> dict[str, np.ndarray]:
        """The prompt's images (slot -> RGB) rendered by `env`, in slot order (leaves `env` in the last one)."""
        out = {}
        for name in episode.slots:
            if name in episode.parts:
                env.reset(episode.part_scene(name))
                out[name] = env.get_image().copy()
        return out

    # -- success -------------------------------------------------------------------

    def check(self, env: TabletopEnv, episode: Episode) -> tuple[bool, str | None]:
        """(success, failure reason) of the env's current state for `episode`."""
        task, goal = self.task(episode.task), episode.goal
        n = env.num_objects
        for i in range(n):
            if not env.is_static(i) and not env.in_workspace(i):
                return False, "an object left the workspace"
        goals = goal.containers
        targets = goal.targets
        start = env.start_poses()
        for i in range(n):
            if i in targets or env.is_container(i) or env.is_static(i):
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
        poses = env.poses()
        for i, xy in goal.place.items():
            if math.dist(poses[i][0][:2], xy) > task.place_tolerance:
                return False, "an object is not where the goal scene has it"
        for i, places in goal.visit.items():
            ends = [e.position for e in env.events if e.moved and e.object_id == i]
            if not _visits(ends, places, task.place_tolerance):
                return False, "an object did not go through the shown places in order"
            if math.dist(poses[i][0][:2], places[-1]) > task.place_tolerance:
                return False, "an object is not where it should end"
        if goal.moves:
            moved = [e.object_id for e in env.events if e.moved and e.kind == "pick_place"]
            if moved != [m[0] for m in goal.moves]:
                return False, "the objects were not moved in the shown order"
            last = {obj: (support, xy) for obj, support, xy in goal.moves}
            for obj, (support, xy) in last.items():
                if not self._stacked(env, obj, support, xy, task.place_tolerance):
                    return False, "the objects are not stacked as shown"
        if goal.sweep is not None:
            return self._check_sweep(env, goal.sweep)
        return True, None

    @staticmethod
    def _inside_at(env: TabletopEnv, i: int, c: int, start) -> bool:
        """Whether object i already lay in container c at the start."""
        p, q = start[i][0], start[c][0]
        return math.hypot(p[0] - q[0], p[1] - q[1]) <= env.radius(c)

    @staticmethod
    def _stacked(env: TabletopEnv, obj: int, support: int | None, xy, tolerance: float) -> bool:
        """Object `obj` rests on `support` (None: on the table at `xy`)."""
        p = env.poses()[obj][0]
        if support is None:
            return math.dist(p[:2], xy) <= tolerance and p[2] < 0.01
        q = env.poses()[support][0]
        return math.dist(p[:2], q[:2]) <= tolerance and p[2] > q[2] + 0.5 * env.height(support)

    @staticmethod
    def _check_sweep(env: TabletopEnv, sweep) -> tuple[bool, str | None]:
        lx, ly, lhx, lhy = sweep.line
        for positions in env.trace:
            for i in sweep.objects:
                x, y, z = positions[i]
                gap = math.hypot(max(abs(x - lx) - lhx, 0.0), max(abs(y - ly) - lhy, 0.0))
                if gap < env.radius(i) and z < 0.01:
                    return False, "a swept object touched the line"
        cx, cy, hx, hy = sweep.zone

        def inside(i: int, whole: bool) -> bool:
            x, y = env.poses()[i][0][:2]
            r = 0.7 * env.radius(i) * (1.0 if whole else -1.0)
            return abs(x - cx) <= hx - r and abs(y - cy) <= hy - r

        if any(inside(i, whole=False) for i in sweep.distractors):
            return False, "a distractor was swept into the zone"
        count = sum(inside(i, whole=True) for i in sweep.objects)
        if count != sweep.count:
            return False, f"{count} objects swept into the zone instead of {sweep.count}"
        return True, None

    # -- oracle policies -----------------------------------------------------------

    def run_oracle(self, env: TabletopEnv, episode: Episode) -> tuple[bool, str | None]:
        """Reset `env` to `episode` and solve it with ground-truth world actions; the check's result."""
        env.reset(episode.scene)
        goal = episode.goal
        for i in goal.clear:
            env.pick_place_world(grip_xy(env, i), env.free_xy())
        for i, degrees in goal.rotate.items():
            env.rotate_world(grip_xy(env, i), math.radians(degrees))
        for i, seq in goal.sequence.items():
            for c in seq:
                env.pick_place_world(grip_xy(env, i), env.poses()[c][0][:2])
        for i in goal.order:
            env.pick_place_world(grip_xy(env, i), env.poses()[goal.into[i]][0][:2])
        for i, xy in goal.place.items():
            env.pick_place_world(grip_xy(env, i), xy)
        for i, places in goal.visit.items():
            for xy in places:
                env.pick_place_world(grip_xy(env, i), xy)
        for obj, support, xy in goal.moves:
            env.pick_place_world(grip_xy(env, obj), xy if support is None else env.poses()[support][0][:2])
        if goal.sweep is not None:
            sweep = goal.sweep
            chosen = sorted(sweep.objects[:sweep.count], key=lambda i: env.poses()[i][0][0])
            for i, goal_xy in zip(chosen, sweep_goals(sweep.zone, sweep.line, len(chosen))):
                env.sweep_world(env.poses()[i][0][:2], goal_xy, avoid=sweep.line)
        return self.check(env, episode)


def sweep_goals(zone, line, n: int) -> list[np.ndarray]:
    """Where n swept objects go in a zone (left to right): between the open side and the line when the
    line lies inside the zone, else in the middle of the zone."""
    cx, cy, hx, hy = zone
    lx, ly, _, lhy = line
    near, far = cy - hy, cy + hy
    if near < ly < far:
        far = ly - lhy
    return [np.array([cx - hx + (k + 1) * 2 * hx / (n + 1), (near + far) / 2]) for k in range(n)]


def _visits(ends: list, places: list, tolerance: float) -> bool:
    """Whether the moves' end positions pass through `places` in order (other moves in between allowed)."""
    k = 0
    for xy in ends:
        if k < len(places) and xy is not None and math.dist(xy, places[k]) <= tolerance:
            k += 1
    return k == len(places)


# offsets (m) tried around the oracle's grip point, nearest first: 1 mm steps out to 1.5 cm
_GRIP_RING = sorted(((dx, dy) for dx in np.arange(-15, 16) * 1e-3 for dy in np.arange(-15, 16) * 1e-3
                     if dx * dx + dy * dy <= 0.015 ** 2), key=lambda d: d[0] ** 2 + d[1] ** 2)


def grip_xy(env: TabletopEnv, i: int) -> np.ndarray:
    """Where the oracle puts the suction cup on object i: the nearest spot to the visible point of its
    mask (else its centre) where a vertical ray meets object i. The mask's point can lie on a side
    wall seen by the oblique camera, and a hollow shape's centre (a letter A, a ring) is table."""
    obj = env.observe().graph.by_id(i)
    centre = env.poses()[i][0][:2]
    starts = [centre] if obj.point is None else [env.pixel_to_world(Point(*obj.point))[:2], centre]
    for start in starts:
        for dx, dy in _GRIP_RING:
            xy = np.array([start[0] + dx, start[1] + dy])
            if env.surface(xy)[1] == i:
                return xy
    return centre


def load_suite(path: str | Path | None = None, overrides=(), catalogue: Catalogue | None = None) -> Suite:
    """The suite from `path` (default `configs/ramp/tasks.yaml`) with `key=value` overrides; its
    `assets` catalogues (relative to the suite file) are loaded with the built-in one."""
    path = Path(path) if path is not None else DEFAULT_SUITE
    config = load_config(SuiteConfig, path, overrides)
    if catalogue is None:
        extra = [Path(a) if Path(a).is_absolute() else path.parent / a for a in config.assets]
        for i, a in enumerate(extra):
            if not a.is_file():
                raise config_error(f"assets[{i}]", f"asset catalogue not found: {a}")
        catalogue = Catalogue.load(extra=extra)
    return Suite(config, catalogue)
