"""Fixtures: a small synthetic dataset in the real format, built once per test session."""

from __future__ import annotations

import pytest

from gcmp.data_gen.synthetic import make_synthetic_dataset


@pytest.fixture(scope="session")
def dataset_dir(tmp_path_factory):
    """60 synthetic scenes over every split (10 per split), seed 0."""
    return make_synthetic_dataset(tmp_path_factory.mktemp("eval_data") / "ds", num_scenes=60, seed=0)
