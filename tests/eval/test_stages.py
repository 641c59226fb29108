"""`gcmp-eval stages`: a pointer GCMP's steps read apart per target shape, through the real CLI."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import yaml

from gcmp.config import from_dict
from gcmp.data_gen.reader import load_split
from gcmp.errors import run_cli
from gcmp.eval.cli import main
from gcmp.eval.metrics import box_iou
from gcmp.eval.stages import target_cell
from gcmp.model import GCMP, GCMPConfig
from gcmp.model.tokenizer import build_tokenizer

TINY_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "train" / "tiny_cpu.yaml"


def _obj(i, shape, bbox):
    return {"id": i, "shape": shape, "bbox": bbox, "referable": True}


def test_a_zone_whose_centre_cell_holds_a_line_is_taken_unless_it_points_at_a_cell_it_owns():
    zone, line = _obj(0, "three-sided rectangle", [20, 20, 100, 80]), _obj(1, "line", [30, 46, 90, 54])
    objects = [zone, line]
    cell, taken = target_cell(objects, zone, 128, 128, (8, 8))
    assert (cell, taken) == (3 * 8 + 3, True)  # the smaller line wins the shared centre cell
    assert target_cell(objects, line, 128, 128, (8, 8)) == (cell, False)
    owned_cell, owned_taken = target_cell(objects, zone, 128, 128, (8, 8), owned=True)
    assert owned_cell != cell and not owned_taken


@pytest.mark.slow
def test_stages_reads_the_answer_the_pointer_and_the_box_at_the_targets_cell(checkpoint, dataset_dir, tmp_path):
    out = tmp_path / "stages.json"
    assert main(["stages", "--checkpoint", str(checkpoint), "--data", str(dataset_dir), "--split", "test",
                 "--per-shape", "3", "--batch-size", "4", "--device", "cpu", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    rows = load_split(dataset_dir, "test", columns=["scene_id", "objects", "expressions"])
    wanted = Counter()
    for row in rows:
        shapes = {o["id"]: o["shape"] for o in row["objects"]}
        wanted.update(shapes[e["target_ids"][0]] for e in row["expressions"] if len(e["target_ids"]) == 1)
    assert {s: r["n"] for s, r in report["shapes"].items()} == {s: min(n, 3) for s, n in wanted.items()}
    records = report["expressions"]
    assert report["all"]["n"] == len(records) == sum(min(n, 3) for n in wanted.values())
    assert report["all"]["pointed"] == sum(r["pointed_cells"][:1] == [r["cell"]] for r in records) / len(records)

    # The answer is `predict`'s, and the box at the cell is read at the cell asked for.
    model = GCMP.from_pretrained(checkpoint)
    by_scene = {row["scene_id"]: i for i, row in enumerate(rows)}
    images = load_split(dataset_dir, "test", columns=["scene_id", "image"])
    sample = [r for r in records if r["pointed_cells"]][:4] + [r for r in records if not r["pointed_cells"]][:2]
    pics = [images[by_scene[r["scene_id"]]]["image"] for r in sample]
    preds = model.predict(pics, [r["text"] for r in sample], mode="box", num_beams=1)
    # approx: `predict` runs these in one batch, `stages` in batches of 4 (matmul bits, not pixels)
    for r, pred in zip(sample, preds):
        assert (r["box"] is None) == (not pred.boxes)
        if pred.boxes:
            assert r["box"] == pytest.approx(pred.boxes[0], abs=1e-3)
    pointed = [(r, pic) for r, pic in zip(sample, pics) if r["pointed_cells"]]
    assert pointed, "the untrained model (seed 0) points at something for some expressions"
    readout = model.pointer_readout([p for _, p in pointed], [r["text"] for r, _ in pointed],
                                    [r["pointed_cells"][0] for r, _ in pointed])
    for (r, _), got in zip(pointed, readout):
        assert got["box_at_cell"] == pytest.approx(got["boxes"][0], abs=1e-3) == r["box"]
    elsewhere = model.pointer_readout([p for _, p in pointed], [r["text"] for r, _ in pointed],
                                      [(r["pointed_cells"][0] + 9) % 64 for r, _ in pointed])
    assert all(a["box_at_cell"] != b["box_at_cell"] for a, b in zip(readout, elsewhere))
    at_target = model.pointer_readout(pics, [r["text"] for r in sample], [r["cell"] for r in sample])
    assert [r["box_at_cell"] for r in sample] == [
        float(box_iou([got["box_at_cell"]], [r["truth"]]).max()) >= 0.5 for r, got in zip(sample, at_target)]
    table = out.with_suffix(".md").read_text()
    assert "| **all** | %d |" % len(records) in table and "its cell taken %" in table

    # The aux head's shape class at the target's cell, read as the head reads the image tokens;
    # tiny_cpu has no crops, so that column is left out ("-"), not counted as misses.
    assert all(isinstance(r["aux_shape"], bool) and r["crop_shape"] is None for r in records)
    assert report["all"]["crop_shape"] is None and table.rstrip().endswith("| - |")
    assert report["all"]["aux_shape"] == sum(r["aux_shape"] for r in records) / len(records)
    import torch

    from gcmp.eval.stages import shape_class

    assert model.config.aux.shapes and all(shape_class(model, r["shape"]) > 0 for r in sample)
    with torch.no_grad():
        prompts = model.tokenize_prompts([r["text"] for r in sample], "box")
        embeds, _ = model.encoder_inputs(prompts["input_ids"], prompts["attention_mask"], model.preprocess(pics), None)
        tokens = embeds[torch.arange(len(sample)), torch.tensor([r["cell"] for r in sample])]
        named = model.aux_head.shape(tokens.float()).argmax(-1).tolist()
    assert [r["aux_shape"] for r in sample] == [c == shape_class(model, r["shape"]) for c, r in zip(named, sample)]


@pytest.mark.slow
def test_stages_refuses_a_model_without_a_pointer_and_an_absent_shape(checkpoint, dataset_dir, tmp_path,
                                                                      capsys):
    config = from_dict(GCMPConfig, {**yaml.safe_load(TINY_CONFIG.read_text())["model"], "pointer": {}, "aux": {}})
    plain = tmp_path / "plain"
    GCMP.build(config, build_tokenizer(["the red block"])).save_pretrained(plain)
    args = ["stages", "--data", str(dataset_dir), "--split", "test", "--out", str(tmp_path / "s.json")]
    assert run_cli(main, args + ["--checkpoint", str(plain)]) == 2
    assert "no pointer head" in capsys.readouterr().err
    assert run_cli(main, args + ["--checkpoint", str(checkpoint), "--shapes", "zeppelin"]) == 2
    assert "no single-target expression about zeppelin" in capsys.readouterr().err
    assert not (tmp_path / "s.json").exists()


@pytest.mark.slow
def test_stages_read_targets_lying_on_another_apart(checkpoint, dataset_dir, tmp_path, capsys, monkeypatch):
    """The `held` rows: targets lying in or on another object (`gcmp.model.aux_head.held`; here the
    largest object of each scene is said to be, the fixture's scenes hold none) against the others;
    `--held` reads the first kind alone, the same records; a split without any is an error (exit 2)."""
    import gcmp.eval.stages as stages

    args = ["stages", "--checkpoint", str(checkpoint), "--data", str(dataset_dir), "--split", "test",
            "--per-shape", "1000", "--batch-size", "8", "--device", "cpu"]
    assert run_cli(main, args + ["--held", "--out", str(tmp_path / "none.json")]) == 2
    assert "no single-target expression about lying in or on another object" in capsys.readouterr().err
    assert not (tmp_path / "none.json").exists()
    from gcmp.model.aux_head import visible_largest_first

    first = set()  # `held` is asked about the objects training weighs, largest first
    for row in load_split(dataset_dir, "test", columns=["scene_id", "objects"]):
        first.add((row["scene_id"], visible_largest_first(row["objects"])[0]["id"]))
    monkeypatch.setattr(stages, "held", lambda objects: [k == 0 for k in range(len(objects))])
    assert main(args + ["--out", str(tmp_path / "all.json")]) == 0
    assert main(args + ["--held", "--out", str(tmp_path / "held.json")]) == 0
    every = json.loads((tmp_path / "all.json").read_text())
    only = json.loads((tmp_path / "held.json").read_text())
    rows = {row["scene_id"]: row for row in load_split(dataset_dir, "test", columns=["scene_id", "expressions"])}
    lying = [r for r in every["expressions"]
             if (r["scene_id"], rows[r["scene_id"]]["expressions"][r["expression_index"]]["target_ids"][0]) in first]
    assert 0 < len(lying) < len(every["expressions"]) and all(r["held"] for r in lying)
    assert every["held"]["held"]["n"] == len(lying) and every["held"]["not held"]["n"] == len(every["expressions"]) - len(lying)
    assert every["held"]["held"]["hit"] == sum(r["hit"] for r in lying) / len(lying)
    assert only["expressions"] == lying and only["held_only"] and only["held"]["not held"] == {"n": 0}
    assert "| held | %d |" % len(lying) in (tmp_path / "all.md").read_text()
    capsys.readouterr()
