"""Evaluation: prediction files, grounding metrics, offline baselines, reports and the perception benchmark.

`gcmp-eval score` needs only a prediction file and a dataset's COCO annotations, so
any perceptor can be scored; `gcmp-bench perception` runs predict + score + report for
several perceptors in one go.
"""

from gcmp.eval.metrics import box_iou, score_predictions
from gcmp.eval.predictions import PredictionRecord, read_predictions, write_predictions
from gcmp.eval.references import RefTruth, load_truth

__all__ = ["PredictionRecord", "RefTruth", "box_iou", "load_truth", "read_predictions", "score_predictions",
           "write_predictions"]
