"""The task suite as a scene source of the data engine (`sources: {ramp_suite: ...}`).

A scene is the first frame of an episode of a suite task: `Suite.episode` lays it out
(the code path `ramp-lite run` plays) and `TabletopEnv` builds, settles and renders it
with the tasks file's `env` settings, so a perceptor trained on these scenes sees what
it will see in the planner's episodes. See `gcmp.data_gen.config.SuiteSourceConfig`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gcmp.config import config_error
from gcmp.data_gen.render import RenderedScene
from gcmp.errors import GcmpError
from ramp_lite.env import TabletopEnv
from ramp_lite.tasks import load_suite

# Episode seeds of dataset scenes start here; `ramp-lite run` plays seeds --seed, --seed + 1, ...
SEED_BASE = 2**63
_DRAWS = 50  # episodes drawn per scene before a split's held-out objects are given up on


def check_tasks(names: list[str] | None, suite) -> list[str]:
    """The suite tasks a config names (all when None); an unknown name is an error naming it."""
    if names is None:
        return suite.names
    for i, name in enumerate(names):
        if name not in suite.config.tasks:
            raise config_error(f"ramp_suite.tasks[{i}]", f"unknown task '{name}' (known: {', '.join(suite.names)})")
    return list(names)


class SuiteScenes:
    """Episodes' first frames of the suite's tasks, rendered by ramp_lite's environment."""

    def __init__(self, cfg, catalogue):
        src = cfg.ramp_suite
        self.suite = load_suite(src.tasks_file, catalogue=catalogue)
        self.tasks = check_tasks(src.tasks, self.suite)
        self.env = TabletopEnv(self.suite.config.env, catalogue)

    def render(self, rng: np.random.Generator, rules: Any) -> RenderedScene:
        pool = rules.pool
        allowed = set(pool.assets) if pool.assets is not None else None
        forbidden = {tuple(c) for c in pool.forbidden}
        for _ in range(_DRAWS):
            task = self.tasks[int(rng.integers(len(self.tasks)))]
            seed = SEED_BASE + int(rng.integers(2**62))
            episode = self.suite.episode(task, seed)
            objects = episode.scene.spec.objects
            if any((allowed is not None and o.asset not in allowed) or (o.asset, o.color) in forbidden
                   for o in objects):
                continue
            self.env.reset(episode.scene)
            obs = self.env.observe()
            meta = {**obs.graph.meta, "source": "ramp_suite", "task": task, "episode_seed": seed}
            return RenderedScene(image=obs.image, depth=obs.depth, masks=[], graph=obs.graph, meta=meta)
        raise GcmpError(f"ramp_suite: no episode of {', '.join(self.tasks)} in {_DRAWS} draws avoids the held-out "
                        "objects and combinations (splits.heldout_objects / heldout_combos)")

    def close(self) -> None:
        self.env.close()
