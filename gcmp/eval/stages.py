"""Where a pointer GCMP's answers go wrong, per target shape (`gcmp-eval stages`).

A pointer model answers in three steps (docs/model.md): the decoder points at a cell, the dense
head reads a box there, the refiner corrects it from the pixels. Top-1 accuracy mixes them. For
each single-target expression of a split this reads them apart, against the cell training
points the target at (its centre cell, or with `model.pointer.owned_cells` the cell it owns):

- `hit`: the answer's first box has IoU >= 0.5 with the target (what `predict` is scored on);
- `pointed`: the first target pointer is at that cell;
- `box_at_cell`: the box read and refined at that cell hits, wherever the pointer went;
- `cell_taken`: the dense box target of that cell is another object's (the smaller object wins
  a shared cell, `gcmp.model.pointer_head.dense_targets`), so training teaches another box there;
- `aux_shape` / `crop_shape`: the aux head's shape class at that cell / the crops' shape class for
  the target's true box (`model.pointer.crops`) names the target's shape (None when the model has
  no such head), what the pointer's word match can find it by.

A shape whose `box_at_cell` is low is not read right even where it is pointed at; one whose
`pointed` is low is not found; `cell_taken` says how much of that the targets themselves cause.
The same shares are given apart for targets lying in or on another object (`held`: the heart on its
pad, the block on the cube) and the others; `held_only` reads the first kind alone.
"""

from __future__ import annotations

import os
from collections import defaultdict
from typing import Any, Sequence

import torch
from tqdm.auto import tqdm

from gcmp.data_gen.reader import load_split
from gcmp.errors import GcmpError
from gcmp.eval.metrics import box_iou
from gcmp.model.aux_head import held, visible_largest_first
from gcmp.model.pointer_head import cell_boxes, dense_targets, pointer_cells

HIT_IOU = 0.5
STAGES = ("hit", "pointed", "box_at_cell", "cell_taken", "aux_shape", "crop_shape")
COLUMNS = ["scene_id", "image", "width", "height", "objects", "expressions"]


def target_cell(objects: Sequence[dict[str, Any]], target: dict[str, Any], width: float, height: float,
                grid: tuple[int, int], owned: bool = False, dense: torch.Tensor | None = None) -> tuple[int, bool]:
    """The cell training points `target` at among a scene's `objects`, and whether that cell's
    dense box target is another object's (IoU < 0.99 with the target's own box). `dense`: the
    scene's `dense_targets` when already computed (the same `owned`)."""
    if dense is None:
        dense = dense_targets(objects, width, height, grid, owned=owned)
    cell = pointer_cells([target["bbox"]], width, height, grid, dense if owned else None)[0]
    box = cell_boxes(dense[[cell], 2:8], torch.tensor([cell]), width, height, grid)[0, :4]
    return cell, float(box_iou([box.tolist()], [target["bbox"]]).max()) < 0.99


def _hits(box, target_box) -> bool:
    return box is not None and float(box_iou([box], [target_box]).max()) >= HIT_IOU


def pointer_stages(model, data_dir: str | os.PathLike, split: str = "train", shapes: Sequence[str] | None = None,
                   per_shape: int | None = 100, batch_size: int = 32, progress: bool = True,
                   held_only: bool = False) -> dict[str, Any]:
    """Per target shape and in all, the share of single-target expressions of `split` at each
    stage (`STAGES`), in dataset order, at most `per_shape` per shape (None: all); with
    `shapes`, those shapes only; with `held_only`, only targets lying in or on another object.
    Returns {"split", "per_shape", "held_only", "shapes": {shape: {"n", stage: share}}, "all": {...},
    "held": {"held": {...}, "not held": {...}}, "expressions": [per-expression records]}."""
    if not hasattr(model, "pointer_readout"):
        raise GcmpError("gcmp-eval stages reads a pointer GCMP's steps: this checkpoint has no pointer "
                        "head (model.pointer.enabled is false)")
    if per_shape is not None and per_shape < 1:
        raise GcmpError(f"--per-shape must be >= 1, got {per_shape}")
    grid, owned = model.vision.grid, bool(model.config.pointer.owned_cells)
    wanted = set(shapes) if shapes else None
    counts: dict[str, int] = defaultdict(int)
    todo = []  # (row index, scene id, expression index, text, target, cell, taken)
    ds = load_split(data_dir, split, columns=COLUMNS)
    for row_index, row in enumerate(ds.select_columns(["scene_id", "width", "height", "objects", "expressions"])):
        objects = {o["id"]: o for o in row["objects"]}
        visible = visible_largest_first(row["objects"])  # the objects training weighs (`dense_targets`)
        lying = {o["id"] for o, h in zip(visible, held(visible)) if h}
        dense = None  # the scene's dense targets, once, for its first expression asked about
        for k, expr in enumerate(row["expressions"]):
            if len(expr["target_ids"]) != 1:
                continue
            target = objects[expr["target_ids"][0]]
            shape = target["shape"]
            if (wanted is not None and shape not in wanted) or (per_shape is not None and counts[shape] >= per_shape) \
                    or (held_only and target["id"] not in lying):
                continue
            counts[shape] += 1
            if dense is None:
                dense = dense_targets(row["objects"], row["width"], row["height"], grid, owned=owned)
            cell, taken = target_cell(row["objects"], target, row["width"], row["height"], grid, owned, dense)
            todo.append((row_index, row["scene_id"], k, expr["text"], target, cell, taken, target["id"] in lying))
    if (wanted is not None or held_only) and not todo:
        about = (f"{', '.join(sorted(wanted))} " if wanted else "") + ("lying in or on another object" if held_only else "")
        raise GcmpError(f"split {split} has no single-target expression about {about.strip()}")
    records = []
    for start in tqdm(range(0, len(todo), batch_size), desc="stages", unit="batch", disable=not progress):
        batch = todo[start:start + batch_size]
        rows = sorted({r for r, *_ in batch})
        decoded = dict(zip(rows, ds.select_columns(["image"]).select(rows)["image"]))  # each scene once
        pictures, texts, cells = [decoded[r] for r, *_ in batch], [item[3] for item in batch], [item[5] for item in batch]
        readout = model.pointer_readout(pictures, texts, cells, [item[4]["bbox"] for item in batch])
        for (_, scene_id, k, text, target, cell, taken, lies), got in zip(batch, readout):
            shape = shape_class(model, target["shape"])
            pointed, box = got["pointed"], (got["boxes"][0] if got["boxes"] else None)
            records.append({"scene_id": scene_id, "expression_index": k, "text": text,
                            "shape": target["shape"], "cell": cell, "pointed_cells": pointed,
                            "box": box, "truth": list(target["bbox"]), "hit": _hits(box, target["bbox"]),
                            "pointed": bool(pointed) and pointed[0] == cell,
                            "box_at_cell": _hits(got["box_at_cell"], target["bbox"]), "cell_taken": taken,
                            "held": lies,
                            **{f"{head}_shape": None if got[head] is None else got[head][1] == shape
                               for head in ("aux", "crop")}})
    return {**summarise(records, split, per_shape), "held_only": held_only}


def shape_class(model, shape: str) -> int:
    """The aux vocabulary's class of `shape` (1 + its index; -1 when the model has no such class)."""
    shapes = list(model.config.aux.shapes)
    return shapes.index(shape) + 1 if shape in shapes else -1


def summarise(records: list[dict[str, Any]], split: str, per_shape: int | None) -> dict[str, Any]:
    """Shares of each stage per shape and in all, from per-expression records (a stage a record
    has as None, a head the model lacks, is left out of its share; None when no record has it)."""
    def share(rows, stage):
        known = [r[stage] for r in rows if r.get(stage) is not None]
        return sum(known) / len(known) if known else None

    def shares(rows):
        return {"n": len(rows), **{s: share(rows, s) for s in STAGES}}

    by_shape: dict[str, list] = defaultdict(list)
    for r in records:
        by_shape[r["shape"]].append(r)
    return {"split": split, "per_shape": per_shape,
            "shapes": {shape: shares(rows) for shape, rows in sorted(by_shape.items())},
            "all": shares(records) if records else {"n": 0},
            "held": {kind: shares(rows) if rows else {"n": 0} for kind, rows in (
                ("held", [r for r in records if r.get("held")]), ("not held", [r for r in records if not r.get("held")]))},
            "expressions": records}


def stages_markdown(report: dict[str, Any]) -> str:
    """The per-shape table of `pointer_stages`, worst `hit` first."""
    lines = [f"Pointer stages on `{report['split']}` (single-target expressions, at most "
             f"{report['per_shape'] or 'all'} per shape; hit: IoU >= {HIT_IOU})", "",
             "| shape | n | hit % | pointed at its cell % | box read at its cell hits % | its cell taken % "
             "| aux head names its shape % | crops name its shape % |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]

    def line(name, row):
        return f"| {name} | {row['n']} | " + " | ".join("-" if row[s] is None else f"{100 * row[s]:.1f}"
                                                      for s in STAGES) + " |"

    rows = sorted(report["shapes"].items(), key=lambda kv: (kv[1]["hit"], kv[0]))
    lines += [line(shape, row) for shape, row in rows + [("**all**", report["all"])] if row["n"]]
    if "held" in report:
        lines += ["", "The same for targets lying in or on another object (`held`) and the others:", "",
                  lines[2].replace("| shape |", "| target |"), lines[3]]
        lines += [line(kind, row) for kind, row in report["held"].items() if row["n"]]
    return "\n".join(lines) + "\n"
