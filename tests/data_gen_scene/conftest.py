"""Fixtures for the scene sampler and renderer tests: one catalogue and one small renderer per session."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

import pytest  # noqa: E402

from gcmp.data_gen.catalogue import Catalogue  # noqa: E402


@pytest.fixture(scope="session")
def catalogue() -> Catalogue:
    return Catalogue.load()


@pytest.fixture(scope="session")
def renderer(catalogue):
    from gcmp.data_gen.render import RenderConfig, SceneRenderer

    with SceneRenderer(RenderConfig(width=160, height=120, min_visible_pixels=20), catalogue) as r:
        yield r
