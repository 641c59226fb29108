"""Crop pretraining speed (`crop_pretrain`, `gcmp.train.crop_pretrain`): steps/s from pools of cut crops
against cutting each step's crops from freshly read scenes.

    python bench/crop_pretrain.py [--data DIR] [--steps 300] [--chunk 512] [--repeats 2] [--image-size 224]

Both train the same tiny pointer model's crop CNN and classes on batches of 128 crops (4 jittered
copies per object): `pools` is what `pretrain_crops` does (`--chunk` scenes read, decoded,
preprocessed and cut once, then 4 shuffled passes over the crops: about 270 steps a pool of 512
quick-start scenes, so `--steps` should cover at least one); the baseline reads 7
scenes per step (about 128 crops at 4.5 objects a scene), decodes and preprocesses them and cuts
their crops before the step, as a loader over scenes would. Default data: 300 synthetic scenes (200 of them train)
rendered at 128 px by `gcmp.data_gen.synthetic` (no MuJoCo needed); `--data` uses a dataset folder's
train split. Prints steps/s of each (best of `--repeats`, alternating), the ratio, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _model(data_dir: Path, image_size: int):
    from gcmp.config import load_config
    from gcmp.data_gen.reader import load_split
    from gcmp.model import GCMP
    from gcmp.model.tokenizer import build_tokenizer
    from gcmp.train.config import TrainConfig
    from gcmp.train.data import object_values

    cfg = load_config(TrainConfig, REPO / "configs" / "train" / "tiny_cpu.yaml",
                      [f"data_dir={data_dir}", "model.pointer.crops=true", "model.aux.centre_cells=true",
                       f"model.pointer.crop_image_size={image_size}"])
    train = load_split(str(data_dir), "train")
    cfg.model.aux.colors, cfg.model.aux.shapes = object_values(train, "color"), object_values(train, "shape")
    texts = [e["text"] for row in train.select_columns(["expressions"]).select(range(min(200, len(train))))
             for e in row["expressions"]]
    return GCMP.build(cfg.model, build_tokenizer(texts)), train


def _pools(model, train, steps: int, chunk: int) -> float:
    from gcmp.train.config import CropPretrainConfig
    from gcmp.train.crop_pretrain import pretrain_crops

    cfg = CropPretrainConfig(steps=steps, batch=128, copies=4, chunk=chunk)
    return steps / pretrain_crops(model, train, cfg, seed=0, device=torch.device("cpu"), progress=False)["crop_pretrain_s"]


def _per_step(model, train, steps: int, scenes: int = 7) -> float:
    """The baseline: each step reads `scenes` scenes and cuts their crops, then trains on them."""
    import numpy as np

    from gcmp.train.config import CropPretrainConfig
    from gcmp.train.crop_pretrain import crop_parameters, crop_pools

    head = model.pointer_head
    optimizer = torch.optim.AdamW(crop_parameters(model), lr=3e-3)
    order = np.random.default_rng(0).permutation(len(train)).tolist()
    one = CropPretrainConfig(chunk=scenes, copies=4)
    started = time.perf_counter()
    for step in range(steps):
        rows = [order[(step * scenes + k) % len(order)] for k in range(scenes)]
        with torch.no_grad():
            crops, labels = next(crop_pools(model, train.select(rows), one, seed=step))
        loss = head.crop_loss(head.refiner.embed_crops(crops.float()), labels)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return steps / (time.perf_counter() - started)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--chunk", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--image-size", type=int, default=224)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            from gcmp.data_gen.synthetic import make_synthetic_dataset

            data = make_synthetic_dataset(Path(tmp) / "data", num_scenes=300, seed=0, image_size=128,
                                              splits=("train", "train", "val"))
        model, train = _model(data, args.image_size)
        best = {"pools": 0.0, "per_step": 0.0}
        for _ in range(args.repeats):
            best["pools"] = max(best["pools"], _pools(model, train, args.steps, args.chunk))
            best["per_step"] = max(best["per_step"], _per_step(model, train, args.steps))
    ratio = best["pools"] / best["per_step"]
    print(f"crop pretraining, {args.steps} steps of 128 crops, {torch.get_num_threads()} threads, "
          f"{len(train)} training scenes at {args.image_size} px, pools of {args.chunk} scenes")
    print(f"  pools of cut crops (pretrain_crops): {best['pools']:.1f} steps/s")
    print(f"  crops cut from each step's scenes (baseline): {best['per_step']:.1f} steps/s")
    print(f"  ratio: {ratio:.2f}x")
    print(json.dumps({"bench": "crop_pretrain", "steps": args.steps, "threads": torch.get_num_threads(),
                      "scenes": len(train), "chunk": args.chunk, "image_size": args.image_size, "pools_steps_per_s": best["pools"],
                      "per_step_steps_per_s": best["per_step"], "ratio": ratio}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
