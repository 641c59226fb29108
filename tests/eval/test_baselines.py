"""Offline baselines: name-only understands words but no relations; runs are deterministic."""

from __future__ import annotations

import pytest

from gcmp.data_gen.reader import load_split
from gcmp.errors import GcmpError
from gcmp.eval.baselines import ROW_COLUMNS, KnownWords, name_only, run_baseline, training_vocabulary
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


def test_name_only_ties_do_not_follow_the_order_objects_are_listed_in():
    """Two look-alikes (the large and the small letter V of ramp_lite's novel_adj, listed target
    first): the first box is the same whichever is listed first, and over many scenes it is the
    listed-first one about half the time, so it gives no target away."""
    firsts = []
    for k in range(40):
        pair = [obj(0, "red", "letter V", [k, 0, k + 12, 12], name="letter_V"),
                obj(1, "red", "letter V", [60, k, 68, k + 8], name="letter_V")]
        boxes, scores = name_only("the small letter V", pair)
        assert (boxes, scores) == name_only("the small letter V", pair[::-1]) and len(boxes) == 2
        firsts.append(boxes[0] == pair[0]["bbox"])
    assert 10 <= sum(firsts) <= 30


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


# a detector that never saw a heart or a fruit, nor anything blue or striped
KNOWN = KnownWords(color=frozenset({"red", "yellow"}), texture=frozenset({"plain"}), shape=frozenset({"block"}),
                   category=frozenset({"shape"}))


@pytest.mark.parametrize(
    "text, expected",
    [
        ("the red block", [[0, 0, 10, 10]]),
        ("the heart", []),  # an unknown noun names nothing it knows
        ("the red heart", [[0, 0, 10, 10], [40, 0, 50, 10]]),  # the red objects: "heart" is no mention
        ("the blue block", [[0, 0, 10, 10], [20, 0, 30, 10]]),  # every block: "blue" is no mention
        ("the striped block", [[0, 0, 10, 10], [20, 0, 30, 10]]),
        ("the fruit", []),
        ("the yellow fruit", [[60, 0, 70, 10]]),  # by its colour alone
    ],
)
def test_name_only_with_known_words_names_only_those(text, expected):
    boxes, _ = name_only(text, OBJECTS, KNOWN)
    assert sorted(boxes) == sorted([list(map(float, b)) for b in expected])


def test_known_words_are_said_as_the_engine_says_them():
    """The vocabulary's key `L_block` is the data's shape "L-block": knowing every value of the data is
    knowing every word, so an L-block the scene lacks still counts as mentioned."""
    objects = [obj(0, "red", "heart", [0, 0, 10, 10]), obj(1, "green", "block", [20, 0, 30, 10])]
    everything = KnownWords(color={"red", "green"}, texture={"plain"}, shape={"heart", "block", "L-block"},
                            category={"shape"})
    assert hash(everything) == hash(KnownWords(**{k: frozenset(getattr(everything, k)) for k in
                                                  ("color", "texture", "shape", "category")}))
    for text in ("the red L-block", "all the L-blocks", "the green heart", "the red block",
                 "the thing with the same shape as the red one"):  # category "shape" is no word
        assert name_only(text, objects, everything) == name_only(text, objects), text


def test_training_vocabulary_and_the_cli(dataset_dir, tmp_path, capsys):
    """`gcmp-eval baseline --known-from DATA`: name-only knowing DATA's training objects' words;
    here all of the test split's, so the same predictions; a dataset of blocks only loses the
    cylinders. Bad use is a one-line error (exit 2)."""
    from gcmp.data_gen.synthetic import make_synthetic_dataset
    from gcmp.errors import run_cli
    from gcmp.eval.cli import main

    known = training_vocabulary(dataset_dir)
    assert known.shape == {"block", "cylinder"} and known.texture == {"plain"} and "red" in known.color
    every, trained = tmp_path / "every.jsonl", tmp_path / "trained.jsonl"
    common = ["baseline", "--kind", "name-only", "--data", str(dataset_dir), "--split", "test"]
    assert main([*common, "--out", str(every)]) == 0
    assert main([*common, "--out", str(trained), "--known-from", str(dataset_dir)]) == 0
    assert every.read_text() == trained.read_text()

    few = make_synthetic_dataset(tmp_path / "one_scene", num_scenes=1, seed=3, image_size=32, splits=("train",))
    small = training_vocabulary(few)
    assert small.color < known.color or small.shape < known.shape  # it lacks words the test split says
    rows = list(load_split(dataset_dir, "test", columns=ROW_COLUMNS))
    fewer = tmp_path / "fewer.jsonl"
    assert main([*common, "--out", str(fewer), "--known-from", str(few)]) == 0
    from gcmp.eval.predictions import read_predictions

    assert read_predictions(fewer) == list(run_baseline("name-only", rows, known=small)) != read_predictions(every)
    blocks = KnownWords(color=known.color, texture=known.texture, shape=frozenset({"block"}), category=known.category)
    changed = [(a, b) for a, b in zip(run_baseline("name-only", rows), run_baseline("name-only", rows, known=blocks))
               if a != b]
    assert changed  # some expression named a cylinder
    texts = {(r["scene_id"], k): e["text"] for r in rows for k, e in enumerate(r["expressions"])}
    assert all("cylinder" in texts[(a.scene_id, a.expression_index)] for a, _ in changed)

    capsys.readouterr()
    empty = make_synthetic_dataset(tmp_path / "val_only", num_scenes=2, seed=0, image_size=32, splits=("val",))
    for more, says in [(["--kind", "random", "--known-from", str(dataset_dir)], "--known-from"),
                       (["--kind", "name-only", "--known-from", str(tmp_path / "nothing")], "not found"),
                       (["--kind", "name-only", "--known-from", str(empty)], "train")]:
        out = tmp_path / "bad.jsonl"
        assert run_cli(main, ["baseline", *more, "--data", str(dataset_dir), "--split", "test", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert says in err and len(err.splitlines()) == 1, err
        assert not out.exists()


def test_unknown_baseline_kind():
    with pytest.raises(GcmpError, match="unknown baseline"):
        list(run_baseline("oracle", []))
