"""`gcmp-eval predict` and `gcmp-bench perception` with a tiny GCMP saved and loaded for real."""

from __future__ import annotations

import json

import pytest

from gcmp.eval.bench_perception import main as bench_main
from gcmp.eval.bench_perception import parse_perceptors
from gcmp.eval.cli import main
from gcmp.eval.predictions import read_predictions
from gcmp.eval.references import load_truth
from gcmp.errors import GcmpError



@pytest.mark.slow
@pytest.mark.parametrize("mode", ["box", "point"])
def test_predict_writes_one_valid_line_per_expression(checkpoint, dataset_dir, tmp_path, mode):
    out = tmp_path / "p.jsonl"
    assert main(["predict", "--checkpoint", str(checkpoint), "--data", str(dataset_dir), "--split", "test",
                 "--out", str(out), "--mode", mode, "--batch-size", "4", "--num-beams", "2",
                 "--max-new-tokens", "12", "--limit", "6"]) == 0
    records = read_predictions(out)  # the untrained model's garbage still parses into valid lines
    truths = load_truth(dataset_dir, "test")
    assert [r.key for r in records] == [t.key for t in truths[:6]]
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert all(("points" in line) == (mode == "point") for line in lines)
    assert all(isinstance(line["raw_text"], str) for line in lines)
    assert main(["score", "--predictions", str(out), "--data", str(dataset_dir), "--split", "test",
                 "--out", str(tmp_path / "m.json")]) == 0


@pytest.mark.slow
def test_bench_perception_runs_every_perceptor(checkpoint, dataset_dir, tmp_path):
    out = tmp_path / "bench"
    assert bench_main(["perception", "--data", str(dataset_dir), "--split", "test",
                       "--perceptors", f"gcmp:{checkpoint},name-only,random", "--out", str(out),
                       "--limit", "8", "--batch-size", "8", "--num-beams", "1", "--max-new-tokens", "12"]) == 0
    for name in ("gcmp", "name-only", "random"):
        metrics = json.loads((out / "metrics" / f"{name}.json").read_text())
        assert metrics["overall"]["n_expressions"] == 8
        assert len(read_predictions(out / "predictions" / f"{name}.jsonl")) == 8
    page = (out / "report.html").read_text()
    assert all(name in page for name in ("gcmp", "name-only", "random"))


def test_parse_perceptors():
    assert [p.name for p in parse_perceptors("gcmp:a/b,name-only, random")] == ["gcmp", "name-only", "random"]
    assert [p.name for p in parse_perceptors("gcmp:runs/x,gcmp:runs/y")] == ["gcmp-x", "gcmp-y"]
    with pytest.raises(GcmpError, match="unknown perceptor 'yolo'"):
        parse_perceptors("yolo")
