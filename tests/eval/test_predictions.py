"""Prediction JSONL files: round trip and errors that name the line."""

from __future__ import annotations

import json

import pytest

from gcmp.errors import GcmpError
from gcmp.eval.predictions import PredictionRecord, read_predictions, write_predictions


def write_lines(path, *lines):
    path.write_text("".join(line + "\n" for line in lines))
    return path


GOOD = json.dumps({"scene_id": "0-000001", "expression_index": 0, "boxes": [[1, 2, 3, 4]], "scores": [0.5]})


def test_round_trip(tmp_path):
    records = [
        PredictionRecord("0-000001", 0, [[1.0, 2.0, 3.0, 4.0]], [0.9], "<box>", None),
        PredictionRecord("0-000001", 1, [], [0.7], "<point>", [[5.5, 6.5]]),
    ]
    write_predictions(tmp_path / "p.jsonl", records)
    assert read_predictions(tmp_path / "p.jsonl") == records


@pytest.mark.parametrize(
    "line, message",
    [
        ("{not json", r"line 2: malformed JSON"),
        ('{"scene_id": "a", "expression_index": 0, "boxes": [[0,0,1,1]], "scores": [NaN]}', r"line 2.*finite"),
        ('{"scene_id": "a", "expression_index": 0, "boxes": [[0,0,1,1]], "scores": [-0.1]}', r"line 2.*non-negative"),
        ('{"scene_id": "a", "expression_index": 0, "boxes": [[0,0,1,1]], "scores": []}',
         r"line 2: 0 scores for 1 boxes"),
        ('{"scene_id": "a", "expression_index": 0, "boxes": [[0,0,1]], "scores": [1]}', r"line 2: boxes\[0\]"),
        ('{"scene_id": "a", "expression_index": 0, "boxes": [[5,0,1,1]], "scores": [1]}', r"line 2.*x2 < x1"),
        ('{"scene_id": "a", "boxes": [], "scores": []}', r"line 2: missing key 'expression_index'"),
        ('{"scene_id": "a", "expression_index": 0, "boxes": [], "scores": [], "box": 1}', r"line 2: unknown keys"),
        ('[1, 2]', r"line 2: expected a JSON object"),
        (GOOD, r"line 2: second prediction .*first on line 1"),
    ],
)
def test_errors_name_the_line(tmp_path, line, message):
    path = write_lines(tmp_path / "p.jsonl", GOOD, line)
    with pytest.raises(GcmpError, match=message):
        read_predictions(path)


def test_blank_lines_and_missing_file(tmp_path):
    assert len(read_predictions(write_lines(tmp_path / "p.jsonl", GOOD, ""))) == 1
    with pytest.raises(GcmpError, match="not found"):
        read_predictions(tmp_path / "nope.jsonl")
