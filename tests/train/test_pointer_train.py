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


def test_owned_cells_move_the_pointer_labels_only_where_a_cell_was_taken(tiny_args, data_dir, tmp_path):
    """`model.pointer.owned_cells`: each pair's pointer (and anchor) cells are cells whose dense box
    target is the target's own; they differ from the centre cells exactly where another object
    holds the centre cell. The run trains and saves the option."""
    import functools

    from gcmp.model.pointer_head import centre_cell, dense_targets, owned_cell, pointer_cells
    from gcmp.train.data import PairDataset, SceneTargets, load_pairs

    ds, pairs = load_pairs(str(data_dir), "train", anchors=True)
    grid = (8, 8)
    dense = SceneTargets(ds, functools.partial(dense_targets, grid=grid, owned=True))
    plain = PairDataset(ds, pairs, lambda images: None, 0, 0.0, pointer_grid=grid, dense=dense)
    owned = PairDataset(ds, pairs, lambda images: None, 0, 0.0, pointer_grid=grid, dense=dense, owned_cells=True)
    plain._pixels = owned._pixels = lambda row, flip: None  # labels only
    moved = 0
    for i, pair in enumerate(pairs):
        a, b = plain[i], owned[i]
        assert a["pointer_cells"] == pointer_cells(pair.boxes, pair.width, pair.height, grid)
        expected = sorted({owned_cell(dense[pair.row], box, pair.width, pair.height, grid) for box in pair.boxes})
        assert b["pointer_cells"] == expected
        moved += a["pointer_cells"] != b["pointer_cells"]
        for box in pair.boxes:
            if owned_cell(dense[pair.row], box, pair.width, pair.height, grid) != centre_cell(box, pair.width,
                                                                                             pair.height, grid):
                assert b["pointer_cells"] != a["pointer_cells"]
    assert 0 < moved < len(pairs)  # the test data has taken centre cells (11 of 51 pairs); most are their own
    out = tmp_path / "run"
    assert main(tiny_args(out, "model.pointer.enabled=true", "model.pointer.anchors=true",
                          "model.pointer.owned_cells=true")) == 0
    assert GCMP.from_pretrained(out / "final").config.pointer.owned_cells is True


def test_lr_refiner_trains_the_refiner_and_crop_classes_in_their_own_group(tiny_args, tmp_path, capsys):
    """`optim.lr_refiner`: the refiner's CNN and the crops' classes get a `refiner` group at that
    learning rate (same schedule), and only they are in it; null keeps them in the projector's."""
    import pytest

    from gcmp.errors import run_cli
    from gcmp.train.loop import split_refiner

    out = tmp_path / "run"
    crops = ("model.pointer.enabled=true", "model.pointer.refine=true", "model.pointer.word_match=true",
             "model.pointer.crops=true", "model.aux.enabled=true", "model.aux.tie_words=true",
             "model.aux.centre_cells=true")
    assert main(tiny_args(out, *crops, "max_steps=2", "eval.val_samples=0", "optim.warmup_steps=0",
                          "optim.lr_projector=1.0e-3", "optim.lr_refiner=4.0e-3")) == 0
    row = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()][0]
    assert row["lr_refiner"] == pytest.approx(4 * row["lr_projector"])
    model = GCMP.from_pretrained(out / "final")
    head = model.pointer_head
    parts = split_refiner(model.parameter_groups(), model)
    mine = {id(p) for p in head.refiner.parameters()} | {id(p) for p in head.crop_classes.parameters()}
    assert {id(p) for p in parts["refiner"]} == mine
    assert not mine & {id(p) for name, ps in parts.items() if name != "refiner" for p in ps}
    assert sum(len(ps) for ps in parts.values()) == sum(len(ps) for ps in model.parameter_groups().values())
    assert any(p is head.key.weight for p in parts["projector"])
    assert run_cli(main, tiny_args(tmp_path / "bad", *crops, "optim.lr_refiner=-1.0")) == 2
    assert "optim.lr_refiner" in capsys.readouterr().err
    assert not (tmp_path / "bad" / "final").exists()


def test_held_weight_reaches_the_training_losses(tiny_args, tmp_path, capsys, monkeypatch):
    """`model.pointer.held_weight` through the CLI: the dense targets the training reads carry the
    weight on the held objects' cells (here the largest object of each scene is said to be held:
    the fixture's scenes hold none), so the logged dense and refiner losses change, and the key is
    saved with the model."""
    import gcmp.model.pointer_head as pointer_head

    asked = []

    def first_held(objects):
        asked.append(len(objects))
        return [k == 0 for k in range(len(objects))]

    monkeypatch.setattr(pointer_head, "held", first_held)
    losses = {}
    for weight in ("1", "4"):
        out = tmp_path / f"run{weight}"
        assert main(tiny_args(out, "model.pointer.enabled=true", "model.pointer.refine=true",
                              f"model.pointer.held_weight={weight}")) == 0
        lines = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
        losses[weight] = [(m["pointer_loss"], m["refine_loss"]) for m in lines if "pointer_loss" in m]
        if weight == "1":
            assert asked == []  # at 1 nothing is weighed: the targets are the plain ones
    assert asked and all(a != b for a, b in zip(losses["1"][0], losses["4"][0]))  # the dense and refiner losses
    assert GCMP.from_pretrained(tmp_path / "run4" / "final").config.pointer.held_weight == 4.0
    capsys.readouterr()
