"""The paper's path at CPU size learns: configs/train/paper_shape_cpu.yaml memorises 8 boxes as text."""

from __future__ import annotations

import json
from pathlib import Path

from gcmp.eval.cli import main as eval_main
from gcmp.model import GCMP
from gcmp.train.cli import main as train_main
from gcmp.train.config import TrainConfig

PAPER_SHAPE = Path(__file__).resolve().parents[2] / "configs" / "train" / "paper_shape_cpu.yaml"


def test_paper_shape_config_is_the_papers_path():
    from gcmp.config import load_config

    cfg = load_config(TrainConfig, PAPER_SHAPE, ["data_dir=unused"]).model
    assert not cfg.pointer.enabled and cfg.vision.freeze and not cfg.vision.pretrained
    assert cfg.lm.name is None and cfg.lm.freeze and cfg.tokenizer is None
    assert cfg.lm.lora.enabled and sorted(cfg.lm.lora.target_modules) == ["k", "o", "q", "v"]
    assert cfg.projector.kind == "mlp2x_gelu"


def test_paper_shape_memorises_eight_boxes_as_text(data_dir, tmp_path, capsys):
    """gcmp-train with the config's defaults on 8 pairs, then gcmp-eval predict and score on them."""
    out = tmp_path / "run"
    assert train_main(["--config", str(PAPER_SHAPE), f"data_dir={data_dir}", f"output_dir={out}",
                       "data.max_train_pairs=8", "num_threads=1"]) == 0  # one thread: the sweeps' setting
    model = GCMP.from_pretrained(out / "final")
    assert type(model) is GCMP and set(model.parameter_groups()) == {"projector", "lora"}
    preds, metrics = tmp_path / "pred.jsonl", tmp_path / "metrics.json"
    assert eval_main(["predict", "--checkpoint", str(out / "final"), "--data", str(data_dir), "--split", "train",
                      "--limit", "8", "--out", str(preds), "--device", "cpu"]) == 0
    assert eval_main(["score", "--predictions", str(preds), "--data", str(data_dir), "--split", "train",
                      "--limit", "8", "--out", str(metrics)]) == 0
    records = [json.loads(line) for line in preds.read_text().splitlines()]
    assert len(records) == 8 and any(r["boxes"] for r in records)
    # boxes spelled as BoxCodec digits, decoded by beam search (not pointer tokens)
    assert all(r["raw_text"] == "none" or r["raw_text"][0].isdigit() for r in records)
    overall = json.loads(metrics.read_text())["overall"]
    assert overall["acc@0.5"] >= 0.75, overall
    capsys.readouterr()
