"""The shipped training and accelerate configs load, and the paper config says what the paper did."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from accelerate.commands.config.config_args import load_config_from_file

from gcmp.config import load_config
from gcmp.train.config import TrainConfig

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("path", sorted((REPO / "configs" / "train").glob("*.yaml")), ids=lambda p: p.name)
def test_train_configs_load(path):
    load_config(TrainConfig, path, ["data_dir=somewhere"])


@pytest.mark.parametrize("path", sorted((REPO / "configs" / "accelerate").glob("*.yaml")), ids=lambda p: p.name)
def test_accelerate_configs_parse(path):
    assert load_config_from_file(str(path)).num_processes >= 1


def test_paper_config_matches_the_paper():
    cfg = load_config(TrainConfig, REPO / "configs" / "train" / "paper_flant5xl.yaml", ["data_dir=x"])
    assert cfg.model.vision.name == "eva_giant_patch14_clip_224" and cfg.model.vision.freeze
    assert cfg.model.lm.name == "google/flan-t5-xl" and cfg.model.lm.freeze
    assert cfg.model.lm.lora.enabled and cfg.model.lm.lora.target_modules == ["q", "k", "v", "o"]
    assert cfg.model.projector.kind == "mlp2x_gelu"
    assert (cfg.optim.lr_projector, cfg.optim.lr_lora) == (3e-5, 1e-4)
    assert (cfg.effective_batch_size, cfg.epochs) == (128, 10)


def test_paper_shaped_model_on_meta_device():
    spec = importlib.util.spec_from_file_location("bench_train", REPO / "bench" / "train.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    counts = bench.bench_paper_shape()
    assert counts["paper_vision_tokens"] == 256
    assert 0.95e9 < counts["paper_params_vision"] < 1.02e9  # EVA-CLIP/g without its last block
    assert 2.7e9 < counts["paper_params_lm"] < 2.9e9  # flan-t5-xl (+ LoRA)
    # LoRA r=16 on q,k,v,o of 72 attention blocks (24 enc self, 24 dec self, 24 dec cross), 2048 -> 2048
    assert counts["paper_params_lora"] == 72 * 4 * 16 * (2048 + 2048)
    assert counts["paper_params_projector"] == 1408 * 2048 + 2048 + 2048 * 2048 + 2048
    assert counts["paper_params_trainable"] == counts["paper_params_lora"] + counts["paper_params_projector"]
