"""`gcmp-eval` baseline -> score -> report through the real entry point, and its error exits."""

from __future__ import annotations

import json

import pytest

from gcmp.errors import run_cli
from gcmp.eval.cli import main


def test_baseline_score_report(dataset_dir, tmp_path):
    for kind in ("name-only", "random"):
        assert main(["baseline", "--kind", kind, "--data", str(dataset_dir), "--split", "test",
                     "--out", str(tmp_path / f"{kind}.jsonl"), "--seed", "1"]) == 0
        assert main(["score", "--predictions", str(tmp_path / f"{kind}.jsonl"), "--data", str(dataset_dir),
                     "--split", "test", "--out", str(tmp_path / f"{kind}.json")]) == 0
    metrics = json.loads((tmp_path / "name-only.json").read_text())
    assert metrics["splits"] == ["test"]
    assert set(metrics["by_group"]) == {"simple", "complex"}
    assert metrics["by_group"]["simple"]["mAP@0.5"] == pytest.approx(1.0)
    assert main(["report", "--metrics", str(tmp_path / "name-only.json"), str(tmp_path / "random.json"),
                 "--names", "name-only", "random", "--out", str(tmp_path / "report"),
                 "--data", str(dataset_dir), "--split", "test",
                 "--predictions", str(tmp_path / "name-only.jsonl"), str(tmp_path / "random.jsonl")]) == 0
    page = (tmp_path / "report" / "report.html").read_text()
    assert "Complex perception" in page and "name-only" in page
    assert (tmp_path / "report" / "bars.png").stat().st_size > 1000


def test_score_several_splits_adds_by_split(dataset_dir, tmp_path):
    preds = tmp_path / "p.jsonl"
    preds.write_text("")  # no predictions at all
    main(["score", "--predictions", str(preds), "--data", str(dataset_dir), "--split", "test", "test_l2_combos",
          "--out", str(tmp_path / "m.json")])
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert set(metrics["by_split"]) == {"test", "test_l2_combos"}
    assert metrics["overall"]["mAP@0.5"] == 0.0
    assert metrics["overall"]["n_predicted"] == 0


def test_score_limit_scores_the_predicted_view(dataset_dir, tmp_path):
    full = tmp_path / "name-only.jsonl"
    main(["baseline", "--kind", "name-only", "--data", str(dataset_dir), "--split", "test", "--out", str(full)])
    lines = full.read_text().splitlines()
    (tmp_path / "first.jsonl").write_text("\n".join(lines[:5]) + "\n")
    args = ["--data", str(dataset_dir), "--split", "test"]
    main(["score", "--predictions", str(tmp_path / "first.jsonl"), *args, "--out", str(tmp_path / "a.json"),
          "--limit", "5"])
    main(["score", "--predictions", str(full), *args, "--out", str(tmp_path / "b.json"), "--limit", "5"])
    main(["score", "--predictions", str(tmp_path / "first.jsonl"), *args, "--out", str(tmp_path / "c.json")])
    a, b, c = (json.loads((tmp_path / f"{n}.json").read_text())["overall"] for n in "abc")
    assert a["n_expressions"] == b["n_expressions"] == 5 and a == b  # extra predictions are outside the view
    assert c["n_expressions"] == len(lines) and c["mAP@0.5"] < a["mAP@0.5"]  # without --limit: misses


@pytest.mark.parametrize(
    "content, message",
    [
        ('{"scene_id": "nope", "expression_index": 0, "boxes": [], "scores": []}\n', "not in split"),
        ('{"scene_id": "x", "expression_index": 0, "boxes": [[0,0,1,1]], "scores": [-1]}\n', "line 1"),
        ("oops\n", "line 1: malformed JSON"),
    ],
)
def test_score_errors_are_one_line(dataset_dir, tmp_path, capsys, content, message):
    preds = tmp_path / "p.jsonl"
    preds.write_text(content)
    code = run_cli(main, ["score", "--predictions", str(preds), "--data", str(dataset_dir), "--split", "test",
                          "--out", str(tmp_path / "m.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "m.json").exists()


def test_score_input_and_output_errors_are_one_line(dataset_dir, tmp_path, capsys):
    preds = tmp_path / "p.jsonl"
    preds.write_bytes(b'{"scene_id": "x", "expression_index": 0, "boxes": [], "scores": []}\n\xff\xfe not text\n')
    score = ["score", "--predictions", str(preds), "--data", str(dataset_dir), "--out", str(tmp_path / "m.json")]
    assert run_cli(main, score) == 2
    assert f"{preds} line 2: not UTF-8 text" in capsys.readouterr().err
    preds.write_text("")
    assert run_cli(main, [*score, "--split", "test", "test"]) == 2
    assert "--split names test more than once" in capsys.readouterr().err
    folder = tmp_path / "out"
    folder.mkdir()
    assert run_cli(main, [*score[:-1], str(folder)]) == 2
    err = capsys.readouterr().err
    assert f"--out {folder} is a folder" in err and err.count("\n") == 1
    assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("flag", ["--batch-size", "--num-beams", "--max-new-tokens"])
def test_predict_counts_must_be_positive(dataset_dir, tmp_path, capsys, flag):
    assert run_cli(main, ["predict", "--checkpoint", str(tmp_path / "none"), "--data", str(dataset_dir),
                          "--out", str(tmp_path / "p.jsonl"), flag, "0"]) == 2
    assert f"{flag} must be at least 1, got 0" in capsys.readouterr().err


def test_missing_split_and_bad_names(dataset_dir, tmp_path, capsys):
    assert run_cli(main, ["baseline", "--kind", "random", "--data", str(dataset_dir), "--split", "nope",
                          "--out", str(tmp_path / "p.jsonl")]) == 2
    assert "nope" in capsys.readouterr().err
    (tmp_path / "m.json").write_text("{}")
    assert run_cli(main, ["report", "--metrics", str(tmp_path / "m.json"), "--names", "a", "b",
                          "--out", str(tmp_path / "r")]) == 2
    assert "--names has 2 names for 1 metrics files" in capsys.readouterr().err
