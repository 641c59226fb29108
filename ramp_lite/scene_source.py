"""The task suite as a scene source of the data engine (`sources: {ramp_suite: ...}`).

A scene is the first frame of an episode of a suite task (with `ramp_suite.moved`, some scenes
after a few random pick-and-place actions of the robot): `Suite.episode` lays it out
(the code path `ramp-lite run` plays) and `TabletopEnv` builds, settles and renders it
with the tasks file's `env` settings, so a perceptor trained on these scenes sees what
it will see in the planner's episodes. See `gcmp.data_gen.config.SuiteSourceConfig`.

Scenes are level-L1 episodes (VIMA-Bench's placement generalization) of the L1 tasks unless
the config names tasks: L2's new combinations, L3's novel objects and L4's novel tasks stay
unseen by a perceptor trained on them. The suite's own asset catalogues (its `assets`) join
the dataset's catalogue (random scenes keep to the config's own), and its L3 objects must be
held out of the dataset's training splits (`splits.heldout_objects`), so that no random scene
shows them either; the other way round, no object or combination the suite shows outside L3
may be held out (`suite_looks`), or the planner would ask for what the perceptor never saw.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gcmp.config import config_error
from gcmp.data_gen.render import RenderedScene
from gcmp.errors import GcmpError
from ramp_lite.env import TabletopEnv
from ramp_lite.grammar import DEFAULT_SUITE, suite_assets
from ramp_lite.task_scenes import SWEEP_GENERATORS
from ramp_lite.tasks import ASSET_POOLS, grip_xy, load_suite

# Episode seeds of dataset scenes start here; `ramp-lite run` plays seeds --seed, --seed + 1, ...
SEED_BASE = 2**63
_DRAWS = 50  # episodes drawn per scene before a split's held-out objects are given up on


LEVEL = "L1"  # the level of every training scene


def check_tasks(names: list[str] | None, suite) -> list[str]:
    """The suite tasks a config names (when None: the L1 tasks, or all for a suite without levels);
    an unknown name is an error naming it."""
    if names is None:
        return suite.level_tasks(LEVEL) if suite.levels else suite.names
    for i, name in enumerate(names):
        if name not in suite.config.tasks:
            raise config_error(f"ramp_suite.tasks[{i}]", f"unknown task '{name}' (known: {', '.join(suite.names)})")
    return list(names)


def task_draws(names: list[str], weights: dict[str, float]) -> np.ndarray | None:
    """Cumulative draw weights of tasks `names` (`ramp_suite.task_weights`; a task it does not name
    weighs 1), None when every task weighs the same; a weight for a task not drawn, or weights
    that leave no task to draw, is an error naming the key."""
    if not weights:
        return None
    for name in weights:
        if name not in names:
            raise config_error(f"ramp_suite.task_weights.{name}",
                               f"is not one of the tasks drawn ({', '.join(dict.fromkeys(names))})")
    cum = np.cumsum([float(weights.get(name, 1.0)) for name in names])
    if not cum[-1] > 0:
        raise config_error("ramp_suite.task_weights", "leave no task to draw (every weight is 0)")
    return cum


def check_held_out(cfg, suite) -> None:
    """The suite's L3 objects must be among the dataset's held-out objects, and no held-out object
    or combination may be one the suite shows outside L3 (`suite_looks`): a perceptor trained
    without it would be asked for it in the planner's episodes. An error names the key."""
    missing = sorted(suite.held_out_assets - set(cfg.splits.heldout_objects))
    if missing:
        raise config_error("splits.heldout_objects",
                           f"the ramp_suite source's tasks hold {', '.join(missing)} out for level L3 (novel "
                           "objects); hold them out of the dataset's training splits too (configs/data/mix.yaml "
                           "does)")
    looks = suite_looks(suite)
    for i, name in enumerate(cfg.splits.heldout_objects):
        if name in looks:
            raise config_error(f"splits.heldout_objects[{i}]",
                               f"the ramp_suite source's tasks show '{name}' outside level L3, so the planner asks "
                               "for it; hold out an object the suite does not use (configs/data/mix.yaml does)")
    for i, (asset, color) in enumerate(cfg.splits.heldout_combos):
        if color in looks.get(asset, ()):
            raise config_error(f"splits.heldout_combos[{i}]",
                               f"the ramp_suite source's tasks show a {color} {asset} outside level L3, so the "
                               "planner asks for it; hold out a combination the suite does not use "
                               "(configs/data/mix.yaml does)")


def suite_looks(suite) -> dict[str, set[str]]:
    """The colours each asset may take in the suite's scenes outside its L3 objects: per asset of
    a task's pools (and sweep zone and line) at any level, its own colours among the task's object
    and container colours at that level."""
    looks: dict[str, set[str]] = {}
    for level in suite.levels or ["L1"]:
        for name in (suite.level_tasks(level) if suite.levels else suite.names):
            p = suite.scene_params(name, level)
            assets = {a for key in ASSET_POOLS for a in getattr(p, key)}
            if suite.task(name).generator in SWEEP_GENERATORS:
                assets |= {p.zone, p.line}
            colors = set(p.colors) | set(p.container_colors)
            for asset in assets - suite.held_out_assets:
                looks.setdefault(asset, set()).update(colors & set(suite.catalogue.assets[asset].colors))
    return looks


class SuiteScenes:
    """Episodes' first frames of the suite's tasks (with `ramp_suite.moved`, some after random moves
    of the robot), rendered by ramp_lite's environment."""

    @staticmethod
    def catalogue_extra(cfg) -> list:
        """The asset catalogues the tasks file names (its `assets`)."""
        path = cfg.ramp_suite.tasks_file
        return suite_assets(Path(path) if path else DEFAULT_SUITE)

    def __init__(self, cfg, catalogue):
        src = cfg.ramp_suite
        self.suite = load_suite(src.tasks_file, catalogue=catalogue)
        self.tasks = check_tasks(src.tasks, self.suite)
        self.draws = task_draws(self.tasks, src.task_weights)
        self.held_out = self.suite.held_out_assets
        self.moved, self.max_moves, self.into = src.moved, src.max_moves, src.into
        self.env = TabletopEnv(self.suite.config.env, catalogue)

    def _moves(self, rng: np.random.Generator) -> int:
        """Play 1 to `max_moves` random pick-and-place actions in the reset scene (`ramp_suite.moved`),
        gripping where the oracle's policies do (`grip_xy`): each takes a random object (drawn
        anew each time) that is neither a container nor a fixture into a random container (with
        chance `ramp_suite.into`) or onto a free spot. The number of actions that carried their object (one
        whose grip spot shows another object, e.g. one lying on it, is skipped)."""
        env = self.env
        movable = [i for i in range(env.num_objects) if not (env.is_container(i) or env.is_static(i))]
        containers = [i for i in range(env.num_objects) if env.is_container(i)]
        carried = 0
        for _ in range(int(rng.integers(1, self.max_moves + 1)) if movable else 0):
            held = movable[int(rng.integers(len(movable)))]
            if containers and rng.random() < self.into:
                place = env.poses()[containers[int(rng.integers(len(containers)))]][0][:2]
            else:
                place = env.free_xy(rng)
            grip = grip_xy(env, held)
            if env.surface(grip)[1] == held:
                carried += env.pick_place_world(grip, place)
        return carried

    def render(self, rng: np.random.Generator, rules: Any) -> RenderedScene:
        pool = rules.pool
        allowed = set(pool.assets) if pool.assets is not None else None
        forbidden = {tuple(c) for c in pool.forbidden}
        for _ in range(_DRAWS):
            if self.draws is None:
                task = self.tasks[int(rng.integers(len(self.tasks)))]
            else:
                task = self.tasks[int(np.searchsorted(self.draws, rng.random() * self.draws[-1], side="right"))]
            seed = SEED_BASE + int(rng.integers(2**62))
            episode = self.suite.episode(task, seed, LEVEL)
            objects = episode.scene.spec.objects
            if any((allowed is not None and o.asset not in allowed) or (o.asset, o.color) in forbidden
                   or o.asset in self.held_out for o in objects):
                continue
            self.env.reset(episode.scene)
            moves = self._moves(rng) if self.moved and rng.random() < self.moved else 0
            obs = self.env.observe()
            meta = {**obs.graph.meta, "source": "ramp_suite", "task": task, "episode_seed": seed}
            if self.moved:
                meta["moves"] = moves
            return RenderedScene(image=obs.image, depth=obs.depth, masks=[], graph=obs.graph, meta=meta)
        raise GcmpError(f"ramp_suite: no episode of {', '.join(self.tasks)} in {_DRAWS} draws avoids the held-out "
                        "objects and combinations (splits.heldout_objects / heldout_combos)")

    def close(self) -> None:
        self.env.close()
