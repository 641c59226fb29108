"""Fixtures for the model tests: a tiny GCMP config, tokenizer and model, a synthetic dataset."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

import numpy as np
import pytest
import torch

from gcmp.config import from_dict
from gcmp.model import GCMP, GCMPConfig
from gcmp.model.tokenizer import build_tokenizer

TEXTS = ["the red block", "the blue cylinder left of the green block", "every yellow object", "the leftmost object"]


def make_tiny_config(**overrides) -> GCMPConfig:
    """A GCMPConfig with a ~200K-parameter ViT + T5."""
    data = {
        "vision": {"name": "vit_tiny_patch16_224", "freeze": False,
                   "model_kwargs": {"img_size": 32, "patch_size": 8, "depth": 2, "embed_dim": 32, "num_heads": 2}},
        "projector": {"kind": "mlp2x_gelu", "layer_norm": True},
        "lm": {"t5_config": {"d_model": 32, "d_ff": 64, "d_kv": 8, "num_heads": 4, "num_layers": 2,
                             "num_decoder_layers": 2, "dropout_rate": 0.0}},
    }
    for key, value in overrides.items():
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return from_dict(GCMPConfig, data)


@pytest.fixture(scope="session")
def tiny_config():
    """`tiny_config(**{"dotted.key": value})` -> GCMPConfig."""
    return make_tiny_config


@pytest.fixture(scope="session")
def tokenizer():
    return build_tokenizer(TEXTS)


@pytest.fixture(scope="session")
def tiny_model(tokenizer):
    torch.manual_seed(0)
    return GCMP.build(make_tiny_config(), tokenizer).eval()


@pytest.fixture(scope="session")
def images():
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (40, 60, 3), dtype=np.uint8) for _ in range(3)]


@pytest.fixture(scope="session")
def synthetic_data(tmp_path_factory):
    from gcmp.data_gen.synthetic import make_synthetic_dataset

    return make_synthetic_dataset(tmp_path_factory.mktemp("data"), num_scenes=8, seed=0, splits=("train", "val"))
