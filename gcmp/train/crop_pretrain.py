"""Crop pretraining (`crop_pretrain`): the refiner's CNN learns to name colours and shapes first.

With `model.pointer.crops` the pointer finds a target by the colour and shape its crop is named
(the crops' word-tied classes, `gcmp.model.pointer_head.PointerConfig.crops`). Inside the main
loop those classes learn shape slowly: their loss is one term of one clipped gradient over the
whole model, and after the quick start's 2,400 steps they name 58% of the suite's held-out
shapes (docs/tiny_recipe.md). The same CNN and classes trained alone on the same crops name 82-88%
after 2,000 steps of 128 crops. So, with `crop_pretrain.steps`, training starts with that:

    training scenes in a seeded order, `chunk` at a time -> the model's pixel values -> every
    referable object's true box jittered `copies` times (an object lying in or on another
    `held_copies` times more, `held`), each on its own -> RoI crops (with `background`, some
    repainted outside the object's mask, `Repaint`; a pool,
    kept as crops, not images) -> `epochs` shuffled passes of `batch` crops over the pool ->
    refiner.embed_crops -> crop classes -> cross-entropy against [colour, shape (, texture)]; next chunk
    (after the last, a new order and new jitter)

with AdamW over the refiner's CNN, its embedding and the crop classes only (the LM's word
embeddings, which the classes are tied to, stay as they are), at `lr` with a warmup over the
first 5% of the steps and a cosine to 0, no clipping. Memory holds one pool: about `chunk` x 4.5
objects x `copies` crops of 3 x 32 x 32 float16s (6 KB each). The main loop then starts
from these weights (its own optimizer, the crop loss still on). It runs once, at step 0: a
resumed run loads the pretrained weights with its checkpoint, and a run killed during it starts
it again (nothing is saved before step 1).
"""

from __future__ import annotations

import time
from typing import Iterator

import numpy as np
import torch
from tqdm.auto import tqdm

from gcmp.model.aux_head import IGNORE, held, visible_largest_first
from gcmp.model.refine import jitter_boxes


def crop_parameters(model) -> list[torch.nn.Parameter]:
    """The parameters crop pretraining trains: the refiner's CNN and embedding, the crop classes."""
    head = model.pointer_head
    params = [*head.refiner.cnn.parameters(), *head.refiner.embedding.parameters(), *head.crop_classes.parameters()]
    return [p for p in params if p.requires_grad]


def crop_pools(model, train_ds, cfg, seed: int) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """Endless pools of (crops (K, 3, size, size) in float16, [colour, shape (, texture)] labels (K, 2 or 3)) of `cfg.chunk`
    training scenes each (see the module docstring); labels are 1 + vocabulary index, -100 for a
    value the model's aux vocabulary lacks."""
    aux, refiner = model.config.aux, model.pointer_head.refiner
    kinds = [("color", aux.colors), ("shape", aux.shapes), ("texture", aux.textures)]
    kinds = kinds[:len(model.pointer_head.crop_classes)]  # texture with `model.aux.texture`
    tables = [(key, {v: i + 1 for i, v in enumerate(values)}) for key, values in kinds]
    usable = [i for i, objs in enumerate(train_ds.select_columns(["objects"])["objects"])
              if visible_largest_first(objs)]
    if not usable:
        raise ValueError("crop_pretrain: the training split has no referable object to crop")
    rows = train_ds.select_columns(["image", "width", "height", "objects"])
    rng, generator = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    paint = Repaint(model, cfg.background, seed) if cfg.background else None
    while True:
        order = rng.permutation(usable).tolist()
        for start in range(0, len(order), cfg.chunk):
            crops, labels = [], []
            for row in rows.select(order[start:start + cfg.chunk]):
                objs = visible_largest_first(row["objects"])
                # every object `copies` times, then each held one `held_copies` times (jittered after,
                # so that without held objects the pool is what it was without the key)
                extra = [o for o, h in zip(objs, held(objs)) if h] * cfg.held_copies if cfg.held_copies else []
                parts = [part for part in (objs * cfg.copies, extra) if part]
                scale = torch.tensor([row["width"], row["height"]] * 2, dtype=torch.float32)
                boxes = torch.cat([jitter_boxes(torch.tensor([o["bbox"] for o in part], dtype=torch.float32) / scale,
                                                generator=generator) for part in parts]).clamp(0.0, 1.0)
                picks = [o for part in parts for o in part]
                pixels = model.preprocess([row["image"]])
                region = refiner.embed_regions(boxes)
                cut = refiner.crops(pixels, torch.zeros(len(boxes), dtype=torch.long), region)
                if paint is not None:
                    cut = paint(cut, region, picks, row["height"], row["width"])
                crops.append(cut.half())
                labels.append(torch.tensor([[table.get(o.get(key), IGNORE) for key, table in tables] for o in picks]))
            yield torch.cat(crops), torch.cat(labels)


class Repaint:
    """`crop_pretrain.background`: repaints, with chance `chance`, the background of each crop of an
    object whose mask the row stores with one random colour (uniform RGB, in the model's normalised
    pixel values), blended by the mask cropped as the crop is (soft at the edges). Draws come
    from a generator of its own, so the pools' other draws are what they are without it."""

    def __init__(self, model, chance: float, seed: int):
        from PIL import Image

        self.chance, self.refiner = chance, model.pointer_head.refiner
        black, white = (model.preprocess([Image.new("RGB", (8, 8), c)])[0, :, 0, 0] for c in ("black", "white"))
        self.black, self.span = black, white - black  # preprocess is affine in the pixel values
        self.generator = torch.Generator().manual_seed(seed + 2)

    def __call__(self, crops: torch.Tensor, region: torch.Tensor, objects: list[dict], height: int,
                 width: int) -> torch.Tensor:
        from pycocotools import mask as mask_utils

        pick = torch.rand(len(objects), generator=self.generator) < self.chance
        colour = self.black + torch.rand(len(objects), 3, generator=self.generator) * self.span  # (K, 3)
        todo = [k for k in range(len(objects)) if pick[k] and objects[k].get("mask")]
        if not todo:
            return crops
        masks = {}
        for k in todo:
            counts = objects[k]["mask"]
            if counts not in masks:
                masks[counts] = torch.from_numpy(mask_utils.decode(
                    {"size": [height, width], "counts": counts.encode("ascii")}).astype(np.float32))
        index = torch.tensor(todo)
        stack = torch.stack([masks[objects[k]["mask"]] for k in todo])[:, None]  # (T, 1, H, W)
        inside = self.refiner.crops(stack, torch.arange(len(todo)), region[index]).clamp(0.0, 1.0)  # (T, 1, s, s)
        out = crops.clone()
        out[index] = inside * crops[index] + (1 - inside) * colour[index][:, :, None, None]
        return out


def pretrain_crops(model, train_ds, cfg, seed: int, device: torch.device, progress: bool = True) -> dict[str, float]:
    """Train the crops' CNN and classes of pointer GCMP `model` alone for `cfg.steps` steps (see the
    module docstring; `cfg`: `gcmp.train.config.CropPretrainConfig`). Returns the mean loss of the
    last 50 steps and the seconds it took."""
    from gcmp.train.loop import cosine_with_warmup  # the main loop's schedule (loop imports this module)

    started = time.perf_counter()
    head = model.pointer_head
    optimizer = torch.optim.AdamW(crop_parameters(model), lr=cfg.lr, weight_decay=cfg.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, cosine_with_warmup(max(1, cfg.steps // 20), cfg.steps, 0.0))
    shuffle = torch.Generator().manual_seed(seed + 1)
    pools = crop_pools(model, train_ds, cfg, seed)
    was_training = model.training
    model.train()
    recent: list[float] = []
    bar = tqdm(total=cfg.steps, desc="crop pretraining", unit="step", disable=not progress)
    step = 0
    while step < cfg.steps:
        with torch.no_grad():
            crops, labels = next(pools)
        for _ in range(cfg.epochs):
            order = torch.randperm(len(crops), generator=shuffle)
            for start in range(0, len(order), cfg.batch):
                if step >= cfg.steps:
                    break
                pick = order[start:start + cfg.batch]
                loss = head.crop_loss(head.refiner.embed_crops(crops[pick].to(device).float()), labels[pick].to(device))
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                scheduler.step()
                recent = (recent + [float(loss.detach())])[-50:]
                step += 1
                bar.update(1)
    bar.close()
    optimizer.zero_grad(set_to_none=True)
    model.train(was_training)
    return {"crop_pretrain_loss": sum(recent) / max(1, len(recent)),
            "crop_pretrain_s": time.perf_counter() - started}
