"""The vision feature cache: computed once into shards, reused, and the same losses as without it."""

from __future__ import annotations

import json

import pytest

from gcmp.config import ConfigError
from gcmp.train.cli import main

FROZEN = ("model.vision.freeze=true", "model.pointer.refine=false", "eval.val_samples=0", "max_steps=3")  # the refiner reads pixels


def _losses(out):
    return [json.loads(l)["loss"] for l in (out / "metrics.jsonl").read_text().splitlines()]


def test_cached_and_uncached_training_give_the_same_losses(tiny_args, tmp_path):
    plain, cached = tmp_path / "plain", tmp_path / "cached"
    assert main(tiny_args(plain, *FROZEN)) == 0
    assert main(tiny_args(cached, *FROZEN, "cache_vision_features=true")) == 0
    assert _losses(cached) == pytest.approx(_losses(plain), rel=1e-5)

    cache = cached / "feature_cache" / "train"
    shards = sorted(cache.glob("shard-*.safetensors"))
    meta = json.loads((cache / "meta.json").read_text())
    assert shards and meta["num_rows"] == 8 and meta["dtype"] == "float32"

    # a second run reuses the cache instead of recomputing it
    before = [s.stat().st_mtime_ns for s in shards]
    assert main(tiny_args(tmp_path / "again", *FROZEN, "cache_vision_features=true", f"cache_dir={cache}")) == 0
    assert [s.stat().st_mtime_ns for s in shards] == before
    assert _losses(tmp_path / "again") == pytest.approx(_losses(cached), rel=1e-6)


def test_cache_needs_a_frozen_encoder(tiny_args, tmp_path):
    with pytest.raises(ConfigError, match="cache_vision_features"):
        main(tiny_args(tmp_path / "r", "cache_vision_features=true", "model.vision.freeze=false"))


def test_box_refiner_is_refused_with_the_cache(tiny_args, tmp_path):
    with pytest.raises(ConfigError, match="model.pointer.refine"):
        main(tiny_args(tmp_path / "r", *FROZEN, "cache_vision_features=true", "model.pointer.enabled=true",
                       "model.pointer.refine=true"))
