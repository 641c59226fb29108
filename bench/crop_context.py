"""Crop context (`model.pointer.crop_context`): how well crop pretraining alone names the shape and
colour of objects lying in or on another, and of the others, with crops of each context.

    gcmp-data generate --config configs/data/ramp_suite.yaml --out PROBE --num-scenes 300 --seed 777 \\
        ramp_suite.moved=1.0 ramp_suite.into=1.0          # suite scenes after the robot's moves (~1 min)
    python bench/crop_context.py --run runs/qs15 --probe PROBE [--contexts 2,1.25,1] [--set KEY=VALUE ...]

For each context: the model a run's training builds at step 0 (its `train/config.yaml` and
`train/tokenizer`, seeded with its seed) with `model.pointer.crop_context` at that value, crop
pretraining as the run's config says on the run's training split (the step-0 stage of `gcmp-train`,
`gcmp.train.crop_pretrain.pretrain_crops`), then the crop classes name every referable object of
every split of PROBE from its true box. Objects are counted apart as held (`gcmp.model.aux_head.held`:
the heart on its pad, the block in its bowl) and the others. Prints each context's shape and colour
accuracy and the ratio of its held shape accuracy to the first context's, then one JSON line. Quality,
not speed: each context costs one crop pretraining (about 2 minutes on 2 cores at the quick start's
2,000 steps).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _step_zero_model(run: Path, context: float, overrides: list[str]):
    """The run's model as its training builds it, before crop pretraining, with `crop_context`."""
    from accelerate.utils import set_seed

    from gcmp.config import load_config
    from gcmp.data_gen.reader import load_split
    from gcmp.model import GCMP
    from gcmp.model.tokenizer import load_tokenizer
    from gcmp.train.config import TrainConfig
    from gcmp.train.data import object_values

    cfg = load_config(TrainConfig, run / "train" / "config.yaml", [f"model.pointer.crop_context={context}", *overrides])
    train = load_split(cfg.data_dir, cfg.data.train_split)
    aux = cfg.model.aux
    aux.colors = aux.colors or object_values(train, "color")
    aux.shapes = aux.shapes or object_values(train, "shape")
    if aux.texture and not aux.textures:
        aux.textures = object_values(train, "texture")
    set_seed(cfg.seed)
    return GCMP.build(cfg.model, load_tokenizer(run / "train" / "tokenizer")), train, cfg


def _accuracy(model, probe: Path) -> dict[str, dict[str, float]]:
    """Shape and colour accuracy of the crop classes from true boxes, held objects and the others."""
    from gcmp.data_gen.reader import load_split
    from gcmp.model.aux_head import held, visible_largest_first

    aux, head = model.config.aux, model.pointer_head
    counts = {kind: [0, 0, 0] for kind in ("held", "other")}
    splits = sorted({Path(f).name.split("-")[0] for f in glob.glob(str(probe / "data" / "*.parquet"))})
    if not splits:
        raise SystemExit(f"--probe {probe}: no dataset splits under {probe / 'data'}")
    model.eval()
    for split in splits:
        for row in load_split(str(probe), split).select_columns(["image", "width", "height", "objects"]):
            objs = visible_largest_first(row["objects"])
            kept = [(o, h) for o, h in zip(objs, held(objs)) if o["shape"] in aux.shapes]
            if not kept:
                continue
            scale = torch.tensor([row["width"], row["height"]] * 2, dtype=torch.float32)
            boxes = torch.tensor([o["bbox"] for o, _ in kept], dtype=torch.float32) / scale
            with torch.no_grad():
                z = head.refiner.embed(model.preprocess([row["image"]]), torch.zeros(len(kept), dtype=torch.long), boxes)
                colour, shape = (h(z).argmax(-1).tolist() for h in head.crop_classes[:2])
            for (o, is_held), c, s in zip(kept, colour, shape):
                n = counts["held" if is_held else "other"]
                n[0] += 1
                n[1] += s == aux.shapes.index(o["shape"]) + 1
                n[2] += o["color"] in aux.colors and c == aux.colors.index(o["color"]) + 1
    return {kind: {"objects": n, "shape": shape / max(1, n), "colour": colour / max(1, n)}
            for kind, (n, shape, colour) in counts.items()}


def main(argv: list[str] | None = None) -> dict:
    from gcmp.train.crop_pretrain import pretrain_crops

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, required=True, help="a quick start's (or gcmp-train's parent) folder")
    parser.add_argument("--probe", type=Path, required=True, help="a dataset folder of scenes to name")
    parser.add_argument("--contexts", default="2,1.25,1", help="comma-separated crop contexts; the first is the baseline")
    parser.add_argument("--steps", type=int, default=None, help="crop pretraining steps (default: the run's)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a training config override for every context, e.g. crop_pretrain.background=0.5")
    args = parser.parse_args(argv)
    contexts = [float(c) for c in args.contexts.split(",")]
    rows = []
    for context in contexts:
        model, train, cfg = _step_zero_model(args.run, context, args.set)
        torch.set_num_threads(cfg.num_threads or torch.get_num_threads())
        pre = cfg.crop_pretrain
        if args.steps is not None:
            pre.steps = args.steps
        if not pre.steps:
            raise SystemExit(f"{args.run}: crop_pretrain.steps is 0 in its config; pass --steps")
        loss = pretrain_crops(model, train, pre, cfg.seed, torch.device("cpu"), progress=False)["crop_pretrain_loss"]
        rows.append({"context": context, "crop_pretrain_loss": loss, **_accuracy(model, args.probe)})
    base = rows[0]["held"]["shape"]
    for r in rows:
        ratio = r["held"]["shape"] / base if base else float("nan")
        print(f"context {r['context']:<5g} held ({r['held']['objects']}): shape {100 * r['held']['shape']:.1f}% "
              f"colour {100 * r['held']['colour']:.1f}% | others ({r['other']['objects']}): shape "
              f"{100 * r['other']['shape']:.1f}% colour {100 * r['other']['colour']:.1f}% | held shape x{ratio:.2f}")
    result = {"bench": "crop_context", "run": str(args.run), "probe": str(args.probe), "set": args.set, "rows": rows}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
