"""Prediction files: one JSON line per expression, written by any perceptor.

A line looks like::

    {"scene_id": "0-000042", "expression_index": 3,
     "boxes": [[x1, y1, x2, y2], ...], "scores": [0.93, ...],
     "raw_text": "<model output>", "points": [[x, y], ...]}

Boxes and points are in pixels of the dataset image (see docs/dataset_format.md).
`scores` holds one value per box; a point-only prediction (no boxes) has one score
per point. `points` is optional. Scores must be finite and non-negative; anything
else is an error that names the file and line, because a silently skipped line
would change the metrics.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from gcmp.errors import GcmpError
from gcmp.io import atomic_write_text


@dataclass
class PredictionRecord:
    """A perceptor's answer to one referring expression."""

    scene_id: str
    expression_index: int
    boxes: list[list[float]] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    raw_text: str = ""
    points: list[list[float]] | None = None

    @property
    def key(self) -> tuple[str, int]:
        """`(scene_id, expression_index)`, the expression this prediction answers."""
        return (self.scene_id, self.expression_index)

    def to_json(self) -> dict:
        """The JSON object of one prediction line."""
        obj = {
            "scene_id": self.scene_id,
            "expression_index": self.expression_index,
            "boxes": [[float(v) for v in b] for b in self.boxes],
            "scores": [float(s) for s in self.scores],
            "raw_text": self.raw_text,
        }
        if self.points is not None:
            obj["points"] = [[float(v) for v in p] for p in self.points]
        return obj


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GcmpError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise GcmpError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _coords(value, size: int, what: str, where: str) -> list[list[float]]:
    if not isinstance(value, list):
        raise GcmpError(f"{where}: '{what}' must be a list, got {type(value).__name__}")
    out = []
    for i, item in enumerate(value):
        if not isinstance(item, list) or len(item) != size:
            raise GcmpError(f"{where}: {what}[{i}] must be a list of {size} numbers, got {item!r}")
        out.append([_number(v, f"{where}: {what}[{i}]") for v in item])
    return out


def parse_prediction(obj, where: str) -> PredictionRecord:
    """Validate one decoded JSON object and return it as a `PredictionRecord`.

    `where` names the source (e.g. ``"preds.jsonl line 7"``) in error messages.
    """
    if not isinstance(obj, dict):
        raise GcmpError(f"{where}: expected a JSON object, got {type(obj).__name__}")
    for key in ("scene_id", "expression_index", "boxes", "scores"):
        if key not in obj:
            raise GcmpError(f"{where}: missing key '{key}'")
    unknown = sorted(set(obj) - {"scene_id", "expression_index", "boxes", "scores", "raw_text", "points"})
    if unknown:
        raise GcmpError(f"{where}: unknown keys {unknown}")
    scene_id, index = obj["scene_id"], obj["expression_index"]
    if not isinstance(scene_id, str):
        raise GcmpError(f"{where}: 'scene_id' must be a string, got {scene_id!r}")
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise GcmpError(f"{where}: 'expression_index' must be a non-negative integer, got {index!r}")
    boxes = _coords(obj["boxes"], 4, "boxes", where)
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        if x2 < x1 or y2 < y1:
            raise GcmpError(f"{where}: boxes[{i}] = {boxes[i]} has x2 < x1 or y2 < y1 (expected [x1, y1, x2, y2])")
    points = None if obj.get("points") is None else _coords(obj["points"], 2, "points", where)
    if not isinstance(obj["scores"], list):
        raise GcmpError(f"{where}: 'scores' must be a list")
    scores = [_number(s, f"{where}: scores[{i}]") for i, s in enumerate(obj["scores"])]
    if any(s < 0 for s in scores):
        raise GcmpError(f"{where}: scores must be non-negative, got {scores}")
    scored = boxes if boxes or points is None else points
    if len(scores) != len(scored):
        what = "boxes" if scored is boxes else "points"
        raise GcmpError(f"{where}: {len(scores)} scores for {len(scored)} {what} (expected one score per {what[:-1]})")
    raw_text = obj.get("raw_text", "")
    if not isinstance(raw_text, str):
        raise GcmpError(f"{where}: 'raw_text' must be a string")
    return PredictionRecord(scene_id, index, boxes, scores, raw_text, points)


def read_predictions(path: str | os.PathLike) -> list[PredictionRecord]:
    """Read and validate a prediction JSONL file; blank lines are skipped.

    Raises `GcmpError` naming the file and line for malformed JSON, bad values
    (NaN or negative scores, wrong box shapes) or a second line for the same expression.
    """
    path = Path(path)
    if not path.is_file():
        raise GcmpError(f"prediction file not found: {path}")
    records: list[PredictionRecord] = []
    first_line: dict[tuple[str, int], int] = {}
    with open(path, "rb") as fh:
        for number, raw in enumerate(fh, start=1):
            where = f"{path} line {number}"
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise GcmpError(f"{where}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise GcmpError(f"{where}: malformed JSON ({exc.msg} at column {exc.colno})") from None
            record = parse_prediction(obj, where)
            if record.key in first_line:
                raise GcmpError(
                    f"{where}: second prediction for scene {record.scene_id!r} expression "
                    f"{record.expression_index} (first on line {first_line[record.key]})"
                )
            first_line[record.key] = number
            records.append(record)
    return records


def write_predictions(path: str | os.PathLike, records: Iterable[PredictionRecord]) -> None:
    """Write predictions as JSONL, atomically."""
    lines = [json.dumps(r.to_json(), allow_nan=False, ensure_ascii=False) for r in records]
    atomic_write_text(path, "".join(line + "\n" for line in lines))
