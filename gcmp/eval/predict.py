"""Run a GCMP checkpoint over every expression of a dataset split, in batches.

Expressions are taken in dataset order (scene by scene) and sent to
`GCMP.predict` in batches of `batch_size`; each scene's image is decoded once.
The model parses its own output with the `BoxCodec`, so any generated text gives a
(possibly empty) prediction rather than a crash.
"""

from __future__ import annotations

import os
from typing import Iterator

import torch
from tqdm.auto import tqdm

from gcmp.data_gen.reader import load_split
from gcmp.errors import GcmpError
from gcmp.eval.predictions import PredictionRecord
from gcmp.model import GCMP


def _expressions(ds, limit: int | None) -> Iterator[tuple[int, str, int, str]]:
    """(row index, scene_id, expression index, text) in dataset order, at most `limit`."""
    count = 0
    for row_index, row in enumerate(ds.select_columns(["scene_id", "expressions"])):  # rows streamed from disk
        scene_id = row["scene_id"]
        for k, expr in enumerate(row["expressions"]):
            if limit is not None and count >= limit:
                return
            yield row_index, scene_id, k, expr["text"]
            count += 1


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise GcmpError(f"--device: unknown device '{name}' (use auto, cpu or cuda)") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise GcmpError("--device cuda: no CUDA device is available")
    return device


def predict_split(
    checkpoint: str | os.PathLike | GCMP,
    data_dir: str | os.PathLike,
    split: str,
    mode: str = "box",
    batch_size: int = 16,
    num_beams: int = 3,
    max_new_tokens: int = 64,
    limit: int | None = None,
    device: str = "auto",
    progress: bool = True,
) -> list[PredictionRecord]:
    """Predictions of a GCMP (a checkpoint folder or a loaded model) for a split.

    `limit` keeps only the first N expressions (e.g. for a quick look or a benchmark);
    `device` is `auto` (CUDA when available), `cpu` or a torch device string. A loaded
    model given as `checkpoint` stays on its own device.
    """
    if batch_size < 1:
        raise GcmpError(f"--batch-size must be at least 1, got {batch_size}")
    if num_beams < 1:
        raise GcmpError(f"--num-beams must be at least 1, got {num_beams}")
    if max_new_tokens < 1:
        raise GcmpError(f"--max-new-tokens must be at least 1, got {max_new_tokens}")
    if limit is not None and limit < 0:
        raise GcmpError(f"--limit must be non-negative, got {limit}")
    if isinstance(checkpoint, GCMP):
        model = checkpoint
    else:
        model = GCMP.from_pretrained(checkpoint).to(_device(device))
    ds = load_split(data_dir, split)
    items = list(_expressions(ds, limit))
    records: list[PredictionRecord] = []
    cached_row, cached_image = -1, None
    with tqdm(total=len(items), desc=f"predict {split}", unit="expr", disable=not progress) as bar:
        for start in range(0, len(items), batch_size):
            batch = items[start : start + batch_size]
            images = []
            for row_index, _, _, _ in batch:
                if row_index != cached_row:  # expressions of a scene are consecutive
                    cached_row, cached_image = row_index, ds[row_index]["image"].convert("RGB")
                images.append(cached_image)
            preds = model.predict(images, [text for *_, text in batch], mode=mode, num_beams=num_beams,
                                  max_new_tokens=max_new_tokens, batch_size=batch_size)
            for (_, scene_id, k, _), pred in zip(batch, preds):
                records.append(PredictionRecord(
                    scene_id=scene_id, expression_index=k, boxes=[list(b) for b in pred.boxes],
                    scores=list(pred.scores), raw_text=pred.raw_text,
                    points=[list(p) for p in pred.points] if mode == "point" else None,
                ))
            bar.update(len(batch))
    return records
