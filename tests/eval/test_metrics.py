"""Metrics on hand-built expressions: definitions, edge cases, a hand-computed AP."""

from __future__ import annotations

import numpy as np
import pytest
from pycocotools import mask as mask_utils

from gcmp.errors import GcmpError
from gcmp.eval.metrics import box_iou, clip_boxes, score_predictions
from gcmp.eval.predictions import PredictionRecord
from gcmp.eval.references import RefTruth


def truth(scene, index, boxes, type_="simple", relation="name", split="test", masks=()):
    return RefTruth(scene, index, f"expr {scene}#{index}", type_, relation, split, 100, 80,
                    tuple(tuple(map(float, b)) for b in boxes), tuple(masks))


def pred(scene, index, boxes, scores, points=None):
    return PredictionRecord(scene, index, [list(map(float, b)) for b in boxes], list(scores), "", points)


A = (10, 10, 30, 30)
B = (50, 20, 70, 60)


def test_box_iou_matches_hand_values():
    iou = box_iou([[0, 0, 10, 10], [5, 0, 15, 10]], [[0, 0, 10, 10]])
    assert iou.shape == (2, 1)
    assert iou[0, 0] == pytest.approx(1.0)
    assert iou[1, 0] == pytest.approx(50 / 150)
    assert box_iou([], [[0, 0, 1, 1]]).shape == (0, 1)


def test_clip_boxes_to_image():
    assert clip_boxes([[-5, -1, 120, 90]], 100, 80) == [[0.0, 0.0, 100.0, 80.0]]


def test_hand_computed_ap():
    # Two expressions, one target each. Ranked detections: hit (0.9), miss (0.8), hit (0.7).
    # Precision envelope: 1.0 up to recall 0.5, then 2/3 up to recall 1.0.
    truths = [truth("s0", 0, [A]), truth("s1", 0, [A])]
    preds = [pred("s0", 0, [A], [0.9]), pred("s1", 0, [B, A], [0.8, 0.7])]
    m = score_predictions(truths, preds)["overall"]
    expected = (51 * 1.0 + 50 * (2 / 3)) / 101
    for key in ("mAP@0.3", "mAP@0.5", "mAP@0.75"):
        assert m[key] == pytest.approx(expected, abs=1e-9)
    assert m["acc@0.5"] == 0.5  # s1's top box is the miss
    assert m["f1_1@0.5"] == 0.5  # s1 has a false positive above threshold


def test_iou_thresholds_are_distinct():
    # IoU with A is 0.64: a hit at 0.3 and 0.5, a miss at 0.75.
    shifted = (12, 12, 32, 32)
    assert box_iou([shifted], [A])[0, 0] == pytest.approx(324 / 476)
    m = score_predictions([truth("s0", 0, [A])], [pred("s0", 0, [shifted], [1.0])])["overall"]
    assert m["mAP@0.3"] == pytest.approx(1.0)
    assert m["mAP@0.5"] == pytest.approx(1.0)
    assert m["mAP@0.75"] == pytest.approx(0.0)


def test_no_predictions_at_all_scores_zero():
    truths = [truth("s0", 0, [A]), truth("s1", 0, [])]
    m = score_predictions(truths, [])
    overall = m["overall"]
    assert overall["mAP@0.5"] == 0.0
    assert overall["acc@0.5"] == 0.0
    assert overall["no_target_acc"] == 1.0
    assert overall["f1_1@0.5"] == 0.5
    assert overall["n_predicted"] == 0
    assert "point_acc" not in overall


def test_missing_expressions_count_as_misses():
    truths = [truth("s0", 0, [A]), truth("s1", 0, [A])]
    m = score_predictions(truths, [pred("s0", 0, [A], [0.9])])["overall"]
    assert m["acc@0.5"] == 0.5
    assert m["mAP@0.5"] == pytest.approx(51 / 101)
    assert m["n_predicted"] == 1


def test_unknown_expressions_are_named():
    with pytest.raises(GcmpError, match=r"s9#3"):
        score_predictions([truth("s0", 0, [A])], [pred("s9", 3, [A], [0.5])])


def test_duplicate_boxes_are_false_positives():
    truths = [truth("s0", 0, [A])]
    m = score_predictions(truths, [pred("s0", 0, [A, A], [0.9, 0.8])])["overall"]
    assert m["acc@0.5"] == 1.0
    assert m["mAP@0.5"] == pytest.approx(1.0)  # the FP ranks below the only TP
    assert m["f1_1@0.5"] == 0.0
    # The duplicate above another expression's TP lowers AP.
    truths2 = truths + [truth("s1", 0, [B])]
    m2 = score_predictions(truths2, [pred("s0", 0, [A, A], [0.9, 0.8]), pred("s1", 0, [B], [0.7])])["overall"]
    assert m2["mAP@0.5"] == pytest.approx((51 + 50 * 2 / 3) / 101)


def test_boxes_outside_the_image_are_clipped():
    # The target touches the image corner; the prediction overshoots it.
    corner = (80, 60, 100, 80)
    m = score_predictions([truth("s0", 0, [corner])], [pred("s0", 0, [(80, 60, 500, 400)], [0.9])])["overall"]
    assert m["acc@0.5"] == 1.0
    assert m["mAP@0.75"] == pytest.approx(1.0)


def test_no_target_expressions():
    truths = [truth("s0", 0, []), truth("s1", 0, []), truth("s2", 0, [A])]
    preds = [pred("s0", 0, [A], [0.2]), pred("s1", 0, [A], [0.9]), pred("s2", 0, [A], [0.95])]
    m = score_predictions(truths, preds, score_threshold=0.5)["overall"]
    assert m["no_target_acc"] == 0.5  # s0's box is below threshold
    assert m["f1_1@0.5"] == pytest.approx(2 / 3)
    # mAP: boxes on no-target expressions are false positives; the TP ranks first here.
    assert m["mAP@0.5"] == pytest.approx(1.0)
    preds[2] = pred("s2", 0, [A], [0.5])
    m = score_predictions(truths, preds)["overall"]
    assert m["mAP@0.5"] == pytest.approx(0.5)  # one FP above the only TP: precision 1/2 at every recall


def test_subset_without_targets_has_undefined_map():
    truths = [truth("s0", 0, [], type_="knowledge", relation="affordance"), truth("s1", 0, [A])]
    m = score_predictions(truths, [pred("s0", 0, [A], [0.9])])
    assert m["by_type"]["knowledge"]["mAP@0.5"] is None
    assert m["by_type"]["knowledge"]["acc@0.5"] is None
    assert m["by_type"]["simple"]["no_target_acc"] is None


def test_multi_target_f1_requires_the_exact_set():
    truths = [truth("s0", 0, [A, B]), truth("s1", 0, [A, B])]
    preds = [pred("s0", 0, [B, A], [0.9, 0.8]), pred("s1", 0, [A], [0.9])]
    m = score_predictions(truths, preds)["overall"]
    assert m["f1_1@0.5"] == 0.5
    assert m["acc@0.5"] is None
    assert m["n_multi_target"] == 2


def test_breakdowns_by_type_relation_group_split():
    truths = [
        truth("s0", 0, [A], "simple", "name", "test"),
        truth("s0", 1, [B], "spatial", "left_of", "test"),
        truth("s1", 0, [A], "knowledge", "affordance", "test_l2_combos"),
    ]
    preds = [pred("s0", 0, [A], [0.9]), pred("s0", 1, [A], [0.9]), pred("s1", 0, [A], [0.9])]
    m = score_predictions(truths, preds)
    assert set(m["by_type"]) == {"simple", "spatial", "knowledge"}
    assert set(m["by_relation"]) == {"name", "left_of", "affordance"}
    assert m["by_group"]["simple"]["acc@0.5"] == 1.0
    assert m["by_group"]["complex"]["acc@0.5"] == 0.5
    assert m["by_group"]["complex"]["n_expressions"] == 2
    assert m["by_split"]["test"]["acc@0.5"] == 0.5
    assert m["by_split"]["test_l2_combos"]["mAP@0.5"] == pytest.approx(1.0)
    assert set(m["by_type"]["spatial"]) == set(m["overall"])
    single_split = score_predictions(truths[:2], preds[:2])
    assert "by_split" not in single_split


def test_point_accuracy_uses_masks_then_boxes():
    mask = np.zeros((80, 100), dtype=np.uint8, order="F")
    mask[10:30, 10:20] = 1  # left half of box A only
    rle = mask_utils.encode(mask)
    rle = {"size": rle["size"], "counts": rle["counts"].decode()}
    truths = [truth("s0", 0, [A], masks=[rle]), truth("s1", 0, [A], masks=[rle]), truth("s2", 0, [A])]
    preds = [
        pred("s0", 0, [], [0.9], points=[[15.5, 20.5]]),  # inside the mask
        pred("s1", 0, [], [0.2, 0.9], points=[[15.5, 20.5], [25.5, 20.5]]),  # top point in box, not mask
        pred("s2", 0, [], [0.9], points=[[25.5, 20.5]]),  # no mask stored: box decides
    ]
    m = score_predictions(truths, preds)["overall"]
    assert m["point_acc"] == pytest.approx(2 / 3)
