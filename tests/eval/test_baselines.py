"""Offline baselines: name-only understands words but no relations; runs are deterministic."""

from __future__ import annotations

import pytest

from gcmp.data_gen.reader import load_split
from gcmp.errors import GcmpError
from gcmp.eval.baselines import ROW_COLUMNS, name_only, run_baseline
from gcmp.eval.metrics import score_predictions
from gcmp.eval.references import load_truth


def obj(i, color, shape, bbox, category="shape", texture="plain", name=None, referable=True):
    return {"id": i, "name": name or shape, "shape": shape, "color": color, "texture": texture,
            "category": category, "bbox": bbox, "referable": referable}


OBJECTS = [
    obj(0, "red", "block", [0, 0, 10, 10]),
    obj(1, "blue", "block", [20, 0, 30, 10], texture="stripes"),
    obj(2, "red", "heart", [40, 0, 50, 10]),
    obj(3, "yellow", "banana", [60, 0, 70, 10], category="fruit"),
    obj(4, "red", "block", [80, 0, 90, 10], referable=False),
]


@pytest.mark.parametrize(
    "text, expected",
    [
        ("the red block", [[0, 0, 10, 10]]),  # the hidden red block is never returned
        ("the red cube", [[0, 0, 10, 10]]),  # synonym
        ("all the blocks", [[0, 0, 10, 10], [20, 0, 30, 10]]),  # plural
        ("the striped block", [[20, 0, 30, 10]]),
        ("the fruit", [[60, 0, 70, 10]]),  # category word
        ("every red object", [[0, 0, 10, 10], [40, 0, 50, 10]]),
        # no relations: a bag of words, so every object whose color and noun both occur comes back
        ("the red heart left of the blue block", [[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10]]),
        ("something I can eat", []),  # no knowledge
    ],
)
def test_name_only_words(text, expected):
    boxes, scores = name_only(text, OBJECTS)
    assert sorted(boxes) == sorted([list(map(float, b)) for b in expected])
    assert len(scores) == len(boxes) and all(0 < s <= 1 for s in scores)


def test_baselines_are_deterministic_and_ordered_like_the_paper(dataset_dir):
    rows = load_split(dataset_dir, "test", columns=ROW_COLUMNS)
    truths = load_truth(dataset_dir, "test")
    results = {}
    for kind in ("name-only", "random-object", "random"):
        first = list(run_baseline(kind, rows, seed=5))
        assert first == list(run_baseline(kind, rows, seed=5))
        assert len(first) == len(truths)
        results[kind] = score_predictions(truths, first)
    assert list(run_baseline("random", rows, seed=5)) != list(run_baseline("random", rows, seed=6))
    by_group = {k: m["by_group"] for k, m in results.items()}
    assert by_group["name-only"]["simple"]["mAP@0.5"] == pytest.approx(1.0)
    assert by_group["name-only"]["simple"]["mAP@0.5"] > by_group["name-only"]["complex"]["mAP@0.5"]
    assert results["name-only"]["by_type"]["spatial"]["acc@0.5"] == 0.0
    assert results["random"]["overall"]["mAP@0.5"] < results["random-object"]["overall"]["mAP@0.5"]


def test_unknown_baseline_kind():
    with pytest.raises(GcmpError, match="unknown baseline"):
        list(run_baseline("oracle", []))
