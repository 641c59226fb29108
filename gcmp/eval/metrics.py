"""Grounding metrics: COCO AP at IoU 0.3/0.5/0.75, top-1 accuracy, no-target accuracy,
gRefCOCO-style exact-set F1 and point accuracy, overall and per type, relation, group, split.

Definitions (all values are fractions in [0, 1], `None` where a subset has nothing to
measure, e.g. `acc@0.5` on a subset without single-target expressions):

- `mAP@T` (T = 0.3, 0.5, 0.75): COCO box AP computed by pycocotools. Each expression is
  its own COCO image with one category; its targets are the ground-truth boxes, so a
  no-target expression has none and every box predicted there is a false positive.
  Detections of all expressions of the subset are ranked together by score;
  `maxDets` is 100 per expression, area range "all", 101-point interpolated precision,
  read from `eval['precision']` at the literal thresholds (0.3, 0.5, 0.75).
- `acc@0.5`: over single-target expressions, the share whose highest-scoring box
  (regardless of the score threshold) has IoU >= 0.5 with the target.
- `no_target_acc`: over no-target expressions, the share with no box (or point, for
  point-only predictions) scored >= `score_threshold`.
- `f1_1@0.5`: over all expressions, the share whose boxes scored >= `score_threshold`
  match the targets one to one at IoU >= 0.5 with no false positive and no missed target
  (gRefCOCO's F1 = 1 criterion; a no-target expression succeeds with no such box).
  Boxes are matched greedily in score order to the unmatched target of highest IoU.
- `point_acc` (only when some prediction has `points`): over expressions with targets,
  the share whose top point (highest score, else the first) lies inside the visible
  mask of a target (inside its box when masks are not stored).

Predicted boxes are clipped to the image first. Duplicate boxes are kept: as in COCO,
the second copy of a correct box is a false positive. Expressions without a prediction
count as answered with nothing.
"""

from __future__ import annotations

import contextlib
import io
from collections import defaultdict
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from gcmp.errors import GcmpError
from gcmp.eval.predictions import PredictionRecord
from gcmp.eval.references import RefTruth

IOU_THRESHOLDS = (0.3, 0.5, 0.75)
MAP_KEYS = tuple(f"mAP@{t}" for t in IOU_THRESHOLDS)
MAX_DETS = [1, 10, 100]


def box_iou(boxes_a: Sequence[Sequence[float]], boxes_b: Sequence[Sequence[float]]) -> np.ndarray:
    """IoU matrix (len(a) x len(b)) of `[x1, y1, x2, y2]` boxes, computed by pycocotools.

    The single IoU used by every gcmp metric, so it agrees with COCOeval's matching.
    """
    if len(boxes_a) == 0 or len(boxes_b) == 0:
        return np.zeros((len(boxes_a), len(boxes_b)))
    a = _xywh(np.asarray(boxes_a, dtype=np.float64))
    b = _xywh(np.asarray(boxes_b, dtype=np.float64))
    return np.asarray(mask_utils.iou(a, b, [0] * len(b)), dtype=np.float64).reshape(len(a), len(b))


def _xywh(boxes: np.ndarray) -> np.ndarray:
    out = boxes.copy()
    out[:, 2:] = boxes[:, 2:] - boxes[:, :2]
    return out


def clip_boxes(boxes: Sequence[Sequence[float]], width: int, height: int) -> list[list[float]]:
    """Clip `[x1, y1, x2, y2]` boxes to an image of `width` x `height` pixels."""
    return [
        [min(max(x1, 0.0), width), min(max(y1, 0.0), height), min(max(x2, 0.0), width), min(max(y2, 0.0), height)]
        for x1, y1, x2, y2 in boxes
    ]


@dataclass(frozen=True)
class _Answer:
    """A prediction made ready for scoring: clipped boxes sorted by descending score."""

    boxes: list[list[float]]
    scores: list[float]
    points: list[list[float]] | None
    point_scores: list[float] | None


def _answer(truth: RefTruth, pred: PredictionRecord | None) -> _Answer:
    if pred is None:
        return _Answer([], [], None, None)
    order = sorted(range(len(pred.boxes)), key=lambda i: -pred.scores[i])
    boxes = clip_boxes([pred.boxes[i] for i in order], truth.width, truth.height)
    point_scores = pred.scores if pred.points is not None and not pred.boxes else None
    return _Answer(boxes, [pred.scores[i] for i in order], pred.points, point_scores)


def pair_predictions(
    truths: Sequence[RefTruth], predictions: Sequence[PredictionRecord]
) -> list[PredictionRecord | None]:
    """The prediction of each expression in `truths` (None where there is none).

    Raises `GcmpError` naming predictions for expressions that are not in `truths`
    and expressions predicted twice.
    """
    by_key: dict[tuple[str, int], PredictionRecord] = {}
    for pred in predictions:
        if pred.key in by_key:
            raise GcmpError(f"two predictions for scene {pred.scene_id!r} expression {pred.expression_index}")
        by_key[pred.key] = pred
    known = {t.key for t in truths}
    unknown = [k for k in by_key if k not in known]
    if unknown:
        shown = ", ".join(f"{s}#{i}" for s, i in unknown[:5])
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        splits = sorted({t.split for t in truths})
        raise GcmpError(
            f"{len(unknown)} predictions name expressions not in split(s) {splits}: {shown}{more} "
            "(scene_id#expression_index)"
        )
    return [by_key.get(t.key) for t in truths]


def _f1_exact(truth: RefTruth, answer: _Answer, score_threshold: float) -> bool:
    kept = [b for b, s in zip(answer.boxes, answer.scores) if s >= score_threshold]
    if len(kept) != len(truth.target_boxes):
        return False
    iou = box_iou(kept, truth.target_boxes)
    free = np.ones(len(truth.target_boxes), dtype=bool)
    for row in iou:  # kept boxes are in descending score order
        candidates = np.where(free & (row >= 0.5))[0]
        if len(candidates) == 0:
            return False
        free[candidates[np.argmax(row[candidates])]] = False
    return True


def _point_inside(truth: RefTruth, point: Sequence[float]) -> bool:
    x, y = point
    col, row = int(np.floor(x)), int(np.floor(y))
    for box, rle in zip(truth.target_boxes, truth.target_masks or (None,) * len(truth.target_boxes)):
        if rle is not None:
            mask = mask_utils.decode({"size": list(rle["size"]), "counts": rle["counts"]})
            if 0 <= row < mask.shape[0] and 0 <= col < mask.shape[1] and mask[row, col]:
                return True
        elif box[0] <= x < box[2] and box[1] <= y < box[3]:
            return True
    return False


def _top_point(answer: _Answer) -> list[float] | None:
    if not answer.points:
        return None
    if answer.point_scores is not None:
        return answer.points[int(np.argmax(answer.point_scores))]
    return answer.points[0]


@dataclass(frozen=True)
class _Outcome:
    """Per-expression results; None where a metric does not apply to the expression."""

    acc: bool | None
    no_target: bool | None
    f1_exact: bool
    point: bool | None


def _outcome(truth: RefTruth, answer: _Answer, score_threshold: float) -> _Outcome:
    n_targets = len(truth.target_boxes)
    acc = None
    if n_targets == 1:
        acc = bool(answer.boxes) and box_iou(answer.boxes[:1], truth.target_boxes)[0, 0] >= 0.5
    no_target = None
    if n_targets == 0:
        scores = answer.scores if answer.boxes or answer.point_scores is None else answer.point_scores
        no_target = not any(s >= score_threshold for s in scores)
    point = None
    if n_targets > 0:
        top = _top_point(answer)
        point = top is not None and _point_inside(truth, top)
    return _Outcome(bool(acc) if acc is not None else None, no_target, _f1_exact(truth, answer, score_threshold), point)


def _quiet_coco(dataset: dict) -> COCO:
    coco = COCO()
    coco.dataset = dataset
    with contextlib.redirect_stdout(io.StringIO()):
        coco.createIndex()
    return coco


def _coco_map(truths: Sequence[RefTruth], answers: Sequence[_Answer]) -> dict[str, float | None]:
    """COCO AP at IoU 0.3/0.5/0.75 of `answers` against `truths` (one image per expression)."""
    images, gts, dts = [], [], []
    for image_id, (truth, answer) in enumerate(zip(truths, answers), start=1):
        images.append({"id": image_id, "width": truth.width, "height": truth.height})
        for x1, y1, x2, y2 in truth.target_boxes:
            gts.append({"id": len(gts) + 1, "image_id": image_id, "category_id": 1, "iscrowd": 0,
                        "bbox": [x1, y1, x2 - x1, y2 - y1], "area": (x2 - x1) * (y2 - y1)})
        for (x1, y1, x2, y2), score in zip(answer.boxes, answer.scores):
            dts.append({"id": len(dts) + 1, "image_id": image_id, "category_id": 1, "iscrowd": 0, "score": score,
                        "bbox": [x1, y1, x2 - x1, y2 - y1], "area": (x2 - x1) * (y2 - y1)})
    categories = [{"id": 1, "name": "target"}]
    gt = _quiet_coco({"images": images, "annotations": gts, "categories": categories})
    dt = _quiet_coco({"images": images, "annotations": dts, "categories": categories})
    evaluator = COCOeval(gt, dt, iouType="bbox")
    params = evaluator.params
    params.imgIds = [img["id"] for img in images]
    params.catIds = [1]
    params.iouThrs = np.array([0.3, 0.5, 0.75])
    params.maxDets = MAX_DETS
    params.areaRng = [[0.0, 1e10]]
    params.areaRngLbl = ["all"]
    with contextlib.redirect_stdout(io.StringIO()):
        evaluator.evaluate()
        evaluator.accumulate()
    precision = evaluator.eval["precision"]  # [T, R, K, A, M]
    result: dict[str, float | None] = {}
    for t, key in enumerate(MAP_KEYS):
        curve = precision[t, :, 0, 0, -1]
        # -1 marks "no ground truth in this subset": AP is undefined there, not zero.
        result[key] = float(np.mean(curve)) if np.all(curve > -1) else None
    return result


def _share(values: list[bool | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return sum(kept) / len(kept) if kept else None


def _summary(truths, answers, outcomes, predicted, with_points: bool) -> dict:
    n_targets = [len(t.target_boxes) for t in truths]
    out = {
        "n_expressions": len(truths),
        "n_single_target": sum(n == 1 for n in n_targets),
        "n_multi_target": sum(n > 1 for n in n_targets),
        "n_no_target": sum(n == 0 for n in n_targets),
        "n_predicted": sum(predicted),
    }
    out.update(_coco_map(truths, answers))
    out["acc@0.5"] = _share([o.acc for o in outcomes])
    out["no_target_acc"] = _share([o.no_target for o in outcomes])
    out["f1_1@0.5"] = _share([o.f1_exact for o in outcomes])
    if with_points:
        out["point_acc"] = _share([o.point for o in outcomes])
    return out


def per_expression(
    truths: Sequence[RefTruth], predictions: Sequence[PredictionRecord], score_threshold: float = 0.5
) -> list[dict]:
    """Per-expression results (`acc`, `no_target`, `f1_exact`, `point`; None where not
    applicable) in the order of `truths`, e.g. to caption report examples."""
    paired = pair_predictions(truths, predictions)
    outcomes = [_outcome(t, _answer(t, p), score_threshold) for t, p in zip(truths, paired)]
    return [
        {"acc": o.acc, "no_target": o.no_target, "f1_exact": o.f1_exact, "point": o.point} for o in outcomes
    ]


def score_predictions(
    truths: Sequence[RefTruth], predictions: Sequence[PredictionRecord], score_threshold: float = 0.5
) -> dict:
    """All metrics of `predictions` against `truths`, overall and broken down.

    Returns a JSON-ready dict: `overall`, `by_type`, `by_relation`, `by_group`
    (`simple` / `complex`), and `by_split` when `truths` span several splits; each entry
    holds the counts and metrics described in this module's docstring.
    """
    if not truths:
        raise GcmpError("no expressions to score (the reference split is empty)")
    paired = pair_predictions(truths, predictions)
    answers = [_answer(t, p) for t, p in zip(truths, paired)]
    outcomes = [_outcome(t, a, score_threshold) for t, a in zip(truths, answers)]
    predicted = [p is not None for p in paired]
    with_points = any(p is not None and p.points is not None for p in paired)

    def summary(indices: list[int]) -> dict:
        parts = ([seq[i] for i in indices] for seq in (truths, answers, outcomes, predicted))
        return _summary(*parts, with_points)

    def breakdown(label) -> dict:
        groups: dict[str, list[int]] = defaultdict(list)
        for i, truth in enumerate(truths):
            groups[label(truth)].append(i)
        return {name: summary(groups[name]) for name in sorted(groups)}

    splits = sorted({t.split for t in truths})
    result = {
        "splits": splits,
        "score_threshold": score_threshold,
        "iou_thresholds": list(IOU_THRESHOLDS),
        "n_predictions": len(predictions),
        "overall": summary(list(range(len(truths)))),
        "by_type": breakdown(lambda t: t.type),
        "by_relation": breakdown(lambda t: t.relation),
        "by_group": breakdown(lambda t: t.group),
    }
    if len(splits) > 1:
        result["by_split"] = breakdown(lambda t: t.split)
    return result
