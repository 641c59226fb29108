"""Fixtures for the expression-engine tests; `expr_scenes.py` builds the scene graphs."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from expr_scenes import random_graph  # noqa: E402

from gcmp.data_gen.expressions import ExpressionConfig, ExpressionEngine  # noqa: E402


@pytest.fixture(scope="session")
def engine():
    return ExpressionEngine(ExpressionConfig())


@pytest.fixture(scope="session")
def generated(engine):
    """(graph, expressions) for 200 random scenes with the default config."""
    out = []
    for index in range(200):
        g = random_graph(np.random.default_rng([7, index]))
        out.append((g, engine.generate(g, np.random.default_rng([8, index]))))
    return out
