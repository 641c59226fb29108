"""Cross-check: our pycocotools mAP equals faster-coco-eval's on random predictions."""

from __future__ import annotations

import numpy as np
import pytest
from faster_coco_eval import COCO as FastCOCO
from faster_coco_eval import COCOeval_faster

from gcmp.data_gen.reader import load_split
from gcmp.eval.baselines import ROW_COLUMNS, run_baseline
from gcmp.eval.metrics import score_predictions
from gcmp.eval.predictions import PredictionRecord
from gcmp.eval.references import load_truth


def faster_map(truths, predictions, thresholds):
    """AP from faster-coco-eval on the same one-image-per-expression COCO layout."""
    by_key = {p.key: p for p in predictions}
    images, gts, dts = [], [], []
    for image_id, t in enumerate(truths, start=1):
        images.append({"id": image_id, "width": t.width, "height": t.height})
        for x1, y1, x2, y2 in t.target_boxes:
            gts.append({"id": len(gts) + 1, "image_id": image_id, "category_id": 1, "iscrowd": 0,
                        "bbox": [x1, y1, x2 - x1, y2 - y1], "area": (x2 - x1) * (y2 - y1)})
        p = by_key.get(t.key)
        for (x1, y1, x2, y2), s in zip(p.boxes if p else [], p.scores if p else []):
            dts.append({"image_id": image_id, "category_id": 1, "score": s, "bbox": [x1, y1, x2 - x1, y2 - y1]})
    gt = FastCOCO({"images": images, "annotations": gts, "categories": [{"id": 1, "name": "target"}]})
    dt = gt.loadRes(dts)
    ev = COCOeval_faster(gt, dt, iouType="bbox", print_function=lambda *a: None)
    ev.params.iouThrs = np.array(thresholds)
    ev.params.maxDets = [1, 10, 100]
    ev.params.areaRng = [[0.0, 1e10]]
    ev.params.areaRngLbl = ["all"]
    ev.evaluate()
    ev.accumulate()
    return [float(np.mean(ev.eval["precision"][t, :, 0, 0, -1])) for t in range(len(thresholds))]


def jitter(records, rng, width, height):
    """Random boxes near the baseline's boxes, so AP is neither 0 nor 1 (kept inside the image)."""
    out = []
    for r in records:
        boxes = []
        for x1, y1, x2, y2 in r.boxes:
            dx, dy = rng.normal(0, 3, 2)
            boxes.append([float(np.clip(x1 + dx, 0, width)), float(np.clip(y1 + dy, 0, height)),
                          float(np.clip(x2 + dx, 0, width)), float(np.clip(y2 + dy, 0, height))])
        scores = [float(s) for s in rng.uniform(0, 1, len(boxes))]
        out.append(PredictionRecord(r.scene_id, r.expression_index, boxes, scores))
    return out


def with_random_boxes(records, others):
    """Each expression's boxes plus the random baseline's (extra false positives)."""
    return [PredictionRecord(r.scene_id, r.expression_index, r.boxes + o.boxes, r.scores + o.scores)
            for r, o in zip(records, others)]


@pytest.mark.parametrize("kind", ["random-object", "name-only", "name-only+random"])
def test_map_equals_faster_coco_eval(dataset_dir, kind):
    rng = np.random.default_rng(1)
    truths = [t for split in ("test", "val", "train") for t in load_truth(dataset_dir, split)]
    rows = [r for split in ("test", "val", "train") for r in load_split(dataset_dir, split, columns=ROW_COLUMNS)]
    preds = jitter(list(run_baseline(kind.split("+")[0], rows, seed=3)), rng, truths[0].width, truths[0].height)
    if kind.endswith("+random"):
        preds = with_random_boxes(preds, list(run_baseline("random", rows, seed=4)))
    ours = score_predictions(truths, preds)["overall"]
    theirs = faster_map(truths, preds, [0.5, 0.75])
    # Non-trivial inputs: neither all hits nor all misses.
    assert 0.005 < ours["mAP@0.75"] < ours["mAP@0.5"] < 0.95
    assert ours["mAP@0.5"] == pytest.approx(theirs[0], abs=1e-6)
    assert ours["mAP@0.75"] == pytest.approx(theirs[1], abs=1e-6)
