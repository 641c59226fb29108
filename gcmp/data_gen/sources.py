"""Scene sources: where a dataset's scenes come from (the data config's `sources`).

A source turns a scene's RNG and its split's rules into a `RenderedScene` (image, depth,
masks, labelled scene graph, meta); the expression engine then writes that scene's
expressions, whatever the source. Two sources exist:

- `random`: the scene randomizer (`gcmp.data_gen.scene.sample_scene`) rendered by the
  data engine's `SceneRenderer`, with the config's `scene` and `render` settings;
- `ramp_suite`: ramp_lite's task suite as its environment shows it
  (`ramp_lite.scene_source.SuiteScenes`, see `SuiteSourceConfig`).

Sources are imported by name when a worker first needs one, so a dataset of random
scenes never imports ramp_lite.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

import numpy as np

SOURCE_CLASSES = {
    "random": "gcmp.data_gen.sources:RandomScenes",
    "ramp_suite": "ramp_lite.scene_source:SuiteScenes",
}


class SceneSource(Protocol):
    """What the generator asks of a source (one instance per worker process)."""

    def render(self, rng: np.random.Generator, rules: Any):
        """One rendered scene (`gcmp.data_gen.render.RenderedScene`) drawn with `rng` under the
        split's `rules` (its asset pool: held-out objects and combinations)."""

    def close(self) -> None:
        """Release GL contexts."""


def make_source(name: str, cfg, catalogue) -> SceneSource:
    """The source `name` for data config `cfg` (its class imported on first use)."""
    module, cls = SOURCE_CLASSES[name].split(":")
    return getattr(importlib.import_module(module), cls)(cfg, catalogue)


class RandomScenes:
    """The scene randomizer and the data engine's renderer."""

    def __init__(self, cfg, catalogue):
        from gcmp.data_gen.render import SceneRenderer

        self.cfg, self.catalogue = cfg, catalogue
        self.renderer = SceneRenderer(cfg.render, catalogue)

    def render(self, rng: np.random.Generator, rules: Any):
        from gcmp.data_gen.scene import sample_scene

        return self.renderer.render(sample_scene(self.cfg.scene, self.catalogue, rules.pool, rng))

    def close(self) -> None:
        self.renderer.close()
