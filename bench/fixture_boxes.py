"""How a trained pointer GCMP reads the boxes of some kinds of object, by default the sweep tasks'
fixtures: the three-sided rectangle (zone) and the line.

For the scenes of a quick start's dataset split that hold the first of `--kinds`, asks the model
for every object that its colour and shape name alone ("the blue three-sided rectangle", "the
red block"; not one of two red blocks) and reports, per kind (each of `--kinds`, then the other
objects): where the pointer pointed (a cell whose box in the dense targets the checkpoint was
trained on, `gcmp.model.pointer_head.dense_targets` with its `owned_cells`, is the object's own;
another object's cell; the background), the mean true and coarse box sizes, and the mean IoU
and the hits at IoU >= 0.5 of the dense head's coarse box at the pointed cell and of the answer
after 0..N refiner passes (`model.pointer.refine_passes`; with `model.pointer.crops` the
proposals' crops are cut around boxes refined that many times too, so the pointer may choose
another cell; 0 passes: coarse boxes throughout; where it points and the coarse box are read
with the checkpoint's own pass count). The ratios are each pass count's mean IoU against the
checkpoint's own setting, measured in the same run.

    python bench/fixture_boxes.py runs/quickstart [--split train] [--scenes 20] [--passes 0,1,2,3,4,6]
                                  [--kinds "three-sided rectangle,line"]

docs/tiny_recipe.md ("Objects that hold others get a cell of their own") quotes its output.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def iou(a, b) -> float:
    """IoU of two [x1, y1, x2, y2] boxes, by the metric every gcmp figure uses."""
    from gcmp.eval.metrics import box_iou

    return float(box_iou([a], [b])[0, 0])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("quickstart", type=Path, help="a finished quick start's folder (data/ and train/final)")
    p.add_argument("--split", default="train")
    p.add_argument("--scenes", type=int, default=20, help="the first N scenes of the split holding the first kind")
    p.add_argument("--kinds", default="three-sided rectangle,line",
                   help="object shapes to report apart, comma-separated")
    p.add_argument("--passes", default="0,1,2,3,4,6", help="refiner pass counts to compare")
    args = p.parse_args(argv)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    try:
        pass_counts = [int(v) for v in args.passes.split(",")]
    except ValueError:
        pass_counts = [-1]
    if not kinds or any(k < 0 for k in pass_counts):
        print(f"error: --passes / --kinds: want pass counts >= 0 and a kind, got {args.passes!r} / {args.kinds!r}",
              file=sys.stderr)
        return 2
    if not (args.quickstart / "train" / "final").is_dir() or not (args.quickstart / "data").is_dir():
        print(f"error: {args.quickstart}: not a finished quick start folder (needs data/ and train/final/)",
              file=sys.stderr)
        return 2

    import torch

    from gcmp.data_gen.reader import load_split
    from gcmp.model.gcmp import GCMP
    from gcmp.model.pointer_head import MASK, dense_targets, own_cells, read_boxes

    model = GCMP.from_pretrained(args.quickstart / "train" / "final")
    model.eval()
    grid, shipped = model.vision.grid, model.config.pointer.refine_passes
    split = load_split(args.quickstart / "data", args.split)

    def askable(o, objects) -> bool:
        """An object its colour and shape name alone (another of the same look makes the ask ambiguous)."""
        return (o.get("referable", True) and o["bbox"][2] > o["bbox"][0]
                and sum((p["color"], p["shape"]) == (o["color"], o["shape"]) for p in objects) == 1)

    holding = [i for i, objects in enumerate(split["objects"])
               if any(o["shape"] == kinds[0] and askable(o, objects) for o in objects)]
    rows = list(split.select(holding[:args.scenes]))
    if not rows:
        print(f"error: --kinds: no scene of split {args.split} holds a {kinds[0]}", file=sys.stderr)
        return 2
    asks = [(r, o) for r in rows for o in r["objects"] if askable(o, r["objects"])]
    kind = [o["shape"] if o["shape"] in kinds else "other" for _, o in asks]
    owned = model.config.pointer.owned_cells  # the dense targets the checkpoint was trained on
    where, coarse, sizes = [], [], []
    for r, o in asks:
        pil, w = r["image"].convert("RGB"), r["width"]
        dense_truth = dense_targets(r["objects"], w, r["height"], grid, owned=owned)
        with torch.no_grad():
            _, dense, cells, _, _, _, _ = model._pointer_pass([pil], [f"the {o['color']} {o['shape']}"], "box", 16)
        pointed = [c for c, _ in cells[0]][:1]
        mine = own_cells(dense_truth, o["bbox"], w, r["height"], grid)
        where.append("none" if not pointed else "own" if pointed[0] in mine
                     else "object" if dense_truth[pointed[0], MASK] > 0 else "background")
        box = read_boxes(dense[0], pointed, w, r["height"], grid)[0] if pointed else []
        coarse.append(iou(box[0], o["bbox"]) if box else 0.0)
        x1, y1, x2, y2 = o["bbox"]
        sizes.append((x2 - x1, y2 - y1, *((box[0][2] - box[0][0], box[0][3] - box[0][1]) if box else (0.0, 0.0))))
    answers = {}
    for passes in pass_counts:
        model.config.pointer.refine_passes = passes
        scores = []
        for r, o in asks:
            pred = model.predict([r["image"].convert("RGB")], [f"the {o['color']} {o['shape']}"])[0]
            scores.append(iou(pred.boxes[0], o["bbox"]) if pred.boxes else 0.0)
        answers[passes] = scores
    model.config.pointer.refine_passes = shipped
    base = answers.get(shipped)
    figures = {}
    print(f"`python bench/fixture_boxes.py {args.quickstart}` ({len(rows)} {args.split} scenes with a {kinds[0]}; "
          f"the checkpoint refines {shipped} times)\n")
    print("| object | n | pointed at one of its cells / another object's / background / none | true w x h px | "
          "coarse box w x h px | coarse IoU (hits) | "
          + " | ".join(f"{k} passes IoU (hits)" if k else "0 passes (coarse boxes, crops too) IoU (hits)"
                       for k in answers) + " |")
    print("|---|---:|---|---:|---:|---:|" + "---:|" * len(answers))
    for name in (*kinds, "other"):
        idx = [i for i, k in enumerate(kind) if k == name]
        if not idx:
            continue
        counts = {w: sum(where[i] == w for i in idx) for w in ("own", "object", "background", "none")}
        mean = {k: sum(v[i] for i in idx) / len(idx) for k, v in answers.items()}
        hits = {k: sum(v[i] >= 0.5 for i in idx) for k, v in answers.items()}
        c = sum(coarse[i] for i in idx) / len(idx)
        pointed = " / ".join(str(counts[w]) for w in ("own", "object", "background", "none"))
        size = [sum(sizes[i][j] for i in idx) / len(idx) for j in range(4)]
        print(f"| {name} | {len(idx)} | {pointed} | {size[0]:.0f} x {size[1]:.0f} | {size[2]:.0f} x {size[3]:.0f} | "
              f"{c:.2f} ({sum(coarse[i] >= 0.5 for i in idx)}) | "
              + " | ".join(f"{mean[k]:.2f} ({hits[k]})" for k in answers) + " |")
        figures[name] = {"n": len(idx), "pointed": counts, "coarse_iou": round(c, 4),
                         "true_size": [round(v, 1) for v in size[:2]], "coarse_size": [round(v, 1) for v in size[2:]],
                         "iou": {k: round(m, 4) for k, m in mean.items()}, "hits": hits,
                         "iou_over_shipped": {k: round(m / (sum(base[i] for i in idx) / len(idx)), 3)
                                              for k, m in mean.items()} if base and sum(base[i] for i in idx) else None}
    print(json.dumps({"quickstart": str(args.quickstart), "split": args.split, "scenes": len(rows),
                      "refine_passes": shipped, "figures": figures}, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
