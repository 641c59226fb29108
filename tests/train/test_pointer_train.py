"""Training a pointer GCMP through the CLI: pointer labels, dense targets, loss logged, model saved."""

from __future__ import annotations

import json

from gcmp.data_gen.reader import load_split
from gcmp.model import GCMP
from gcmp.train.cli import main


def test_train_pointer_model_through_the_cli(tiny_args, data_dir, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(tiny_args(out, "model.pointer.enabled=true", "model.pointer.refine=true", "model.pointer.anchors=true", "model.aux.enabled=true",
                          "model.aux.tie_words=true", "model.aux.texture=true", "model.aux.category=true")) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["pointer_loss"] > 0 and summary["aux_loss"] > 0 and summary["refine_loss"] > 0
    assert "val_acc50" in summary
    lines = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert all("pointer_loss" in m and "refine_loss" in m for m in lines if "loss" in m)
    model = GCMP.from_pretrained(out / "final")
    assert model.pointer_head is not None and model.config.pointer.enabled
    assert model.pointer_head.refiner is not None
    # the anchor role vector and the position term start at zero: they moved, so the relational
    # pairs reached the decoder with their anchor pointers
    assert model.pointer_head.anchor_role.abs().sum() > 0 and model.pointer_head.relative.weight.abs().sum() > 0
    assert model.config.aux.textures == ["plain"] and model.config.aux.categories == ["shape"]  # the test data's
    row = load_split(str(data_dir), "val")[0]
    preds = model.predict([row["image"]] * 2, [e["text"] for e in row["expressions"][:2]], mode="box")
    for pred in preds:
        assert len(pred.boxes) == len(pred.scores) <= model.config.pointer.max_targets
        assert all(0 <= v <= max(row["width"], row["height"]) for box in pred.boxes for v in box)
