"""Fixtures: a small synthetic dataset in the real format and an untrained tiny GCMP saved for real,
built once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gcmp.config import from_dict
from gcmp.data_gen.reader import iter_refs
from gcmp.data_gen.synthetic import make_synthetic_dataset

TINY_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "train" / "tiny_cpu.yaml"


@pytest.fixture(scope="session")
def dataset_dir(tmp_path_factory):
    """60 synthetic scenes over every split (10 per split), seed 0."""
    return make_synthetic_dataset(tmp_path_factory.mktemp("eval_data") / "ds", num_scenes=60, seed=0)


@pytest.fixture(scope="session")
def checkpoint(dataset_dir, tmp_path_factory):
    """An untrained GCMP of the tiny_cpu shape (pointer head, refiner, aux head with the training
    split's colours and shapes) saved with save_pretrained."""
    import torch

    from gcmp.model import GCMP, GCMPConfig
    from gcmp.model.tokenizer import build_tokenizer

    from gcmp.data_gen.reader import load_split
    from gcmp.train.data import object_values

    config = from_dict(GCMPConfig, yaml.safe_load(TINY_CONFIG.read_text())["model"])
    train = load_split(dataset_dir, "train", columns=["objects"])
    config.aux.colors, config.aux.shapes = object_values(train, "color"), object_values(train, "shape")  # as training fills them
    tokenizer = build_tokenizer(r.text for r in iter_refs(dataset_dir, "train"))
    path = tmp_path_factory.mktemp("ckpt") / "tiny"
    torch.manual_seed(0)  # the same untrained weights whatever ran before
    GCMP.build(config, tokenizer).save_pretrained(path)
    return path
