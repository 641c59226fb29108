"""Scene sources: where a dataset's scenes come from (the data config's `sources`).

A source turns a scene's RNG and its split's rules into a `RenderedScene` (image, depth,
masks, labelled scene graph, meta); the expression engine then writes that scene's
expressions, whatever the source. Two sources exist:

- `random`: the scene randomizer (`gcmp.data_gen.scene.sample_scene`) rendered by the
  data engine's `SceneRenderer`, with the config's `scene` and `render` settings;
- `ramp_suite`: ramp_lite's task suite as its environment shows it
  (`ramp_lite.scene_source.SuiteScenes`, see `SuiteSourceConfig`).

Sources are imported by name when a worker first needs one, so a dataset of random
scenes never imports ramp_lite. A source may bring assets of its own (`catalogue_extra`: the
suite's VIMA-Bench objects, containers, fixtures and markings); the dataset's catalogue
(`dataset_catalogue`) then holds them for every source and for the COCO categories.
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

    @staticmethod
    def catalogue_extra(cfg) -> list:
        """Asset catalogue files the source's scenes need beyond the config's `catalogue_extra`."""

    def render(self, rng: np.random.Generator, rules: Any):
        """One rendered scene (`gcmp.data_gen.render.RenderedScene`) drawn with `rng` under the
        split's `rules` (its asset pool: held-out objects and combinations)."""

    def close(self) -> None:
        """Release GL contexts."""


def source_class(name: str):
    """The class of source `name` (imported on first use)."""
    module, cls = SOURCE_CLASSES[name].split(":")
    return getattr(importlib.import_module(module), cls)


def dataset_catalogue(cfg):
    """The asset catalogue of data config `cfg`: the built-in one, the config's `catalogue_extra`
    and the catalogues its sources (those with a weight above 0) bring."""
    from gcmp.data_gen.catalogue import Catalogue

    extra = list(cfg.catalogue_extra)
    for name in SOURCE_CLASSES:
        if cfg.weight(name) > 0:
            extra += [str(p) for p in source_class(name).catalogue_extra(cfg) if str(p) not in extra]
    return Catalogue.load(extra=extra)


def own_assets(cfg) -> set[str]:
    """The assets of the config's own catalogue (built-in plus `catalogue_extra`): what random
    scenes are made of, whatever other sources bring."""
    from gcmp.data_gen.catalogue import Catalogue

    return set(Catalogue.load(extra=cfg.catalogue_extra).assets)


def random_pool(pool, own: set[str]):
    """`pool` restricted to the `own` assets (its must-include objects too)."""
    from dataclasses import replace

    assets = [a for a in pool.assets if a in own] if pool.assets is not None else sorted(own)
    return replace(pool, assets=assets, must_include=[(a, c) for a, c in pool.must_include if a in own])


def make_source(name: str, cfg, catalogue) -> SceneSource:
    """The source `name` for data config `cfg` (its class imported on first use)."""
    return source_class(name)(cfg, catalogue)


class RandomScenes:
    """The scene randomizer and the data engine's renderer."""

    def __init__(self, cfg, catalogue):
        from gcmp.data_gen.render import SceneRenderer

        self.cfg, self.catalogue = cfg, catalogue
        self.own = own_assets(cfg)
        self._pools: dict[int, tuple[Any, Any]] = {}  # id(rules) -> (rules, its pool restricted to `own`)
        self.renderer = SceneRenderer(cfg.render, catalogue)

    @staticmethod
    def catalogue_extra(cfg) -> list:
        """No assets beyond the config's own."""
        return []

    def render(self, rng: np.random.Generator, rules: Any):
        from gcmp.data_gen.scene import sample_scene

        cached = self._pools.get(id(rules))
        if cached is None or cached[0] is not rules:  # holding `rules` keeps its id from being reused
            cached = self._pools[id(rules)] = (rules, random_pool(rules.pool, self.own))
        pool = cached[1]
        return self.renderer.render(sample_scene(self.cfg.scene, self.catalogue, pool, rng))

    def close(self) -> None:
        self.renderer.close()
