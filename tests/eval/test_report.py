"""Reports: Table 6 numbers come from the metrics, figures and gallery files exist and show boxes."""

from __future__ import annotations

import re

import numpy as np
from PIL import Image

from gcmp.data_gen.reader import load_split
from gcmp.eval.baselines import ROW_COLUMNS, run_baseline
from gcmp.eval.metrics import score_predictions
from gcmp.eval.predictions import write_predictions
from gcmp.eval.references import load_truth
from gcmp.eval.report import GT_COLOR, PRED_COLOR, write_report
from gcmp.io import atomic_write_json


def make_inputs(dataset_dir, tmp_path):
    truths = load_truth(dataset_dir, "test")
    rows = load_split(dataset_dir, "test", columns=ROW_COLUMNS)
    paths = []
    for kind in ("name-only", "random-object"):
        records = list(run_baseline(kind, rows, seed=0))
        write_predictions(tmp_path / f"{kind}.jsonl", records)
        atomic_write_json(tmp_path / f"{kind}.json", score_predictions(truths, records))
        paths.append((tmp_path / f"{kind}.json", tmp_path / f"{kind}.jsonl"))
    return paths


def test_report_tables_plot_and_gallery(dataset_dir, tmp_path):
    paths = make_inputs(dataset_dir, tmp_path)
    out = tmp_path / "report"
    html_path = write_report([m for m, _ in paths], out, names=["NO", "RO"], data_dir=dataset_dir, split="test",
                             predictions=[p for _, p in paths], examples_per_type=2)
    md = (out / "report.md").read_text()
    # Table 6 row of the name-only baseline: simple perception is perfect on this data.
    row = next(line for line in md.splitlines() if line.startswith("| NO |"))
    cells = [c.strip().strip("*") for c in row.strip("|").split("|")]
    assert cells[1:4] == ["100.0", "100.0", "100.0"]
    assert "Simple perception mAP@0.3" in md and "## By reference type" in md and "## By split" in md
    page = html_path.read_text()
    images = re.findall(r"src='([^']+)'", page)
    assert "bars.png" in images and len(images) > 3
    for rel in images:
        assert (out / rel).is_file(), rel
    gallery = [rel for rel in images if rel.startswith("gallery/")]
    pixels = np.concatenate([np.asarray(Image.open(out / rel).convert("RGB")).reshape(-1, 3) for rel in gallery])
    assert (pixels == GT_COLOR).all(axis=1).any()
    assert (pixels == PRED_COLOR).all(axis=1).any()
    assert "✓ exact" in page


def test_report_without_dataset_has_no_gallery(dataset_dir, tmp_path):
    paths = make_inputs(dataset_dir, tmp_path)
    write_report([m for m, _ in paths], tmp_path / "r")
    page = (tmp_path / "r" / "report.html").read_text()
    assert "Examples" not in page and "name-only" in page  # names default to the file stems
    assert not (tmp_path / "r" / "gallery").exists()


def test_gallery_draws_boxes_under_a_pixel():
    """A predicted box thinner than a gallery pixel (a flat box at an image edge) is drawn, not an error."""
    from gcmp.eval.report import _draw

    image = Image.new("RGB", (128, 128), (0, 0, 0))
    canvas = np.asarray(_draw(image, gt=[[10, 10, 40, 40]], pred=[[60, 20.0, 70, 20.3], [90, 90, 90, 95]]))
    assert (canvas == PRED_COLOR).all(axis=-1).any() and (canvas == GT_COLOR).all(axis=-1).any()


def test_report_reads_in_a_narrow_window_and_every_image_loads(dataset_dir, tmp_path, browser):
    """Headless Chromium at 800 and 1300 px: the page never scrolls sideways, every image loads."""
    paths = make_inputs(dataset_dir, tmp_path)
    page = write_report([m for m, _ in paths], tmp_path / "r", names=["name-only-baseline", "random-object-baseline"],
                        data_dir=dataset_dir, split="test", predictions=[p for _, p in paths], examples_per_type=2)
    for width in (800, 1300):
        layout = browser(page, width)
        assert layout["scroll_width"] <= layout["window_width"], (width, layout)
        assert layout["images"] > 3 and layout["broken"] == [], (width, layout)
        assert layout["tables"] >= 5
    assert layout["scrolled_tables"] == []  # at 1300 px every table fits without its scroll box


def test_by_relation_shows_the_largest_relations_and_folds_the_rest(dataset_dir, tmp_path, monkeypatch):
    from gcmp.eval import report
    from gcmp.eval.report import breakdown_table, load_metrics

    paths = make_inputs(dataset_dir, tmp_path)
    entries = load_metrics([m for m, _ in paths], ["NO", "RO"])
    relations = entries[0][1]["by_relation"]
    assert len(relations) == 4  # the synthetic data's; the report shows 2 of them here
    monkeypatch.setattr(report, "LARGEST_SUBSETS", 2)
    table = breakdown_table(entries, "by_relation", "By relation", largest=2)
    shown = list(dict.fromkeys(r[0] for r in table.rows[:table.fold_after]))
    sizes = sorted((s["n_expressions"] for s in relations.values()), reverse=True)
    assert [relations[k]["n_expressions"] for k in shown] == sizes[:2]
    assert len(table.rows) == 2 * len(relations)  # nothing is dropped, only folded
    write_report([m for m, _ in paths], tmp_path / "r")
    for text in ((tmp_path / "r" / "report.html").read_text(), (tmp_path / "r" / "report.md").read_text()):
        folded = text.split("By relation")[1]
        assert folded.count("<details>") == 1 and "2 more relations" in folded
