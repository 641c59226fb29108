"""Fixtures for the training tests: a synthetic dataset and overrides that shrink tiny_cpu.yaml."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
os.environ.setdefault("WANDB_MODE", "offline")

import pytest

REPO = Path(__file__).resolve().parents[2]
TINY_CONFIG = REPO / "configs" / "train" / "tiny_cpu.yaml"


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory) -> Path:
    from gcmp.data_gen.synthetic import make_synthetic_dataset

    return make_synthetic_dataset(tmp_path_factory.mktemp("data"), num_scenes=12, seed=0, image_size=48,
                                  splits=("train", "train", "val"))


@pytest.fixture(scope="session")
def tiny_args(data_dir):
    """`tiny_args(out, *more)`: CLI arguments for a seconds-long run of tiny_cpu.yaml on the fixture data."""

    def make(out, *more: str) -> list[str]:
        return [
            "--config", str(TINY_CONFIG), f"data_dir={data_dir}", f"output_dir={out}",
            "model.vision.model_kwargs={img_size: 32, patch_size: 8, depth: 2, embed_dim: 32, num_heads: 2}",
            "model.lm.t5_config={d_model: 32, d_ff: 64, d_kv: 8, num_heads: 2, num_layers: 1, num_decoder_layers: 1}",
            "batch_size=2", "effective_batch_size=4", "max_steps=4", "checkpoint_every=0",
            "optim.warmup_steps=1", "eval.val_samples=4", "eval.max_new_tokens=12",
            "tracking.log_every=1", "data.point_ratio=0.5", *more,
        ]

    return make
