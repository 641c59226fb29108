"""`gcmp.model.settings`: a checkpoint copy with prediction settings in its config."""

from __future__ import annotations

import json

import pytest
import torch

from gcmp.errors import ConfigError, GcmpError
from gcmp.model import GCMP

CROPS = {"pointer.enabled": True, "pointer.refine": True, "pointer.word_match": True, "pointer.crops": True,
         "pointer.crop_proposals": 3, "aux.enabled": True, "aux.tie_words": True, "aux.centre_cells": True,
         "aux.colors": ["red", "blue"]}


def test_copy_with_settings_changes_the_config_and_keeps_the_weights(tiny_config, tokenizer, images, tmp_path):
    from gcmp.model.settings import copy_with_settings

    torch.manual_seed(0)
    model = GCMP.build(tiny_config(**{**CROPS, "aux.shapes": ["block", "pencil"], "pointer.crop_class_match": True}),
                       tokenizer)
    model.save_pretrained(tmp_path / "final")
    before = {p.name: p.read_bytes() for p in (tmp_path / "final").rglob("*") if p.is_file()}
    out = copy_with_settings(tmp_path / "final", tmp_path / "predict",
                             ["model.pointer.crop_fact_match=true", "pointer.crop_nms=0.3"])
    pointer = json.loads((out / "config.json").read_text())["config"]["pointer"]
    assert (pointer["crop_fact_match"], pointer["crop_nms"]) == (True, 0.3)
    after = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != "config.json"}
    assert after == {k: v for k, v in before.items() if k != "config.json"}  # the same weights, byte for byte
    assert {p.name: p.read_bytes() for p in (tmp_path / "final").rglob("*") if p.is_file()} == before
    loaded = GCMP.from_pretrained(out)
    assert loaded.config.pointer.crop_fact_match and loaded.pointer_head.fact_groups == [[2]]  # for_writing: pencil
    assert [torch.equal(a, b) for a, b in zip(loaded.state_dict().values(), model.state_dict().values())] == \
        [True] * len(model.state_dict())

    copy_with_settings(tmp_path / "final", tmp_path / "predict", ["pointer.crop_nms=0.4"])  # replaces the copy
    assert json.loads((out / "config.json").read_text())["config"]["pointer"]["crop_nms"] == 0.4
    with pytest.raises(ConfigError, match="pointer.nope"):
        copy_with_settings(tmp_path / "final", tmp_path / "bad", ["pointer.nope=1"])
    with pytest.raises(ConfigError, match="model.pointer.class_boost"):
        copy_with_settings(tmp_path / "final", tmp_path / "bad", ["pointer.class_boost=-1"])
    with pytest.raises(GcmpError, match="not a GCMP checkpoint folder"):
        copy_with_settings(tmp_path / "nothing", tmp_path / "bad", ["pointer.crop_nms=0.3"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["final", "predict"]  # nothing half written
