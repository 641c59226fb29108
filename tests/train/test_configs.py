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


def _bench_train():
    spec = importlib.util.spec_from_file_location("bench_train", REPO / "bench" / "train.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_cache_benchmark_encoders_are_the_sizes_it_names():
    """bench/train.py's frozen encoders for the feature-cache figure: tiny_cpu's own and a ViT-S/16 shape."""
    from gcmp.model.vision import VisionEncoder

    bench = _bench_train()
    params = {}
    for name, overrides in bench.CACHE_ENCODERS.items():
        cfg = load_config(TrainConfig, bench.TINY, ["data_dir=x", *overrides])
        encoder = VisionEncoder(cfg.model.vision)
        params[name] = sum(p.numel() for p in encoder.parameters())
        assert encoder.num_tokens == 64  # both read tiny_cpu's 128x128 images as 8x8 patches
    # up to the second-to-last block, the layer read: 3 of 4 blocks, 11 of ViT-S/16's 12 (22.0M in all)
    assert 0.25e6 < params["tiny"] < 0.35e6
    assert 19e6 < params["vit_small"] < 21e6


def test_paper_shaped_model_on_meta_device():
    counts = _bench_train().bench_paper_shape()
    assert counts["paper_vision_tokens"] == 256
    assert 0.95e9 < counts["paper_params_vision"] < 1.02e9  # EVA-CLIP/g without its last block
    assert 2.7e9 < counts["paper_params_lm"] < 2.9e9  # flan-t5-xl (+ LoRA)
    # LoRA r=16 on q,k,v,o of 72 attention blocks (24 enc self, 24 dec self, 24 dec cross), 2048 -> 2048
    assert counts["paper_params_lora"] == 72 * 4 * 16 * (2048 + 2048)
    assert counts["paper_params_projector"] == 1408 * 2048 + 2048 + 2048 * 2048 + 2048
    assert counts["paper_params_trainable"] == counts["paper_params_lora"] + counts["paper_params_projector"]
