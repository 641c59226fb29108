"""Fixtures of the environment tests: the suite and one environment per test session."""

from __future__ import annotations

import pytest

from ramp_lite.env import TabletopEnv
from ramp_lite.tasks import load_suite


@pytest.fixture(scope="session")
def suite():
    return load_suite()


@pytest.fixture(scope="session")
def env(suite):
    with TabletopEnv(suite.config.env, suite.catalogue) as e:
        yield e
