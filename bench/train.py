"""Training benchmarks on CPU, plus the paper model's shape checked on the meta device.

    python bench/train.py [--scenes 120] [--steps 30] [--repeats 2]

1. samples/s of `configs/train/tiny_cpu.yaml` (trainable encoder) on a synthetic dataset, and
   the same with `data.pairs_per_image=1` (each pair encodes its own image) as the baseline of
   the shared-image batches;
2. the vision feature cache: samples/s in the second epoch with a frozen encoder, cached vs
   uncached (both with one image per pair), in this process, best of alternating repeats
   (target: a speed-up of at least 1.5x), for two frozen encoders in front of the tiny LM:
   tiny_cpu's own 4-layer ViT, and a pretrained-size ViT-S/16 (timm's vit_small_patch16_224
   shape, random weights) as a user would freeze it; up to the second-to-last block, the
   layer read, 0.30M and 19.8M parameters run.
   The cache saves the encoder's forward pass and the image decoding and batching, so its
   gain is bounded by their share of a step;
3. the paper-shaped GCMP (EVA-CLIP/g + flan-t5-xl shapes + LoRA q,k,v,o) built with random
   weights on the meta device: total and trainable parameter counts.

Prints figures and ratios, then one JSON line with everything. Throughput is given per
wall-clock second and per CPU-second of the process; on a machine shared with other jobs
the second is the stable one. Each figure is the best logging window / repeat.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

import torch
import yaml

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "train" / "tiny_cpu.yaml"
PAPER = REPO / "configs" / "train" / "paper_flant5xl.yaml"
SHAPES = Path(__file__).with_name("paper_shapes.yaml")


def _metrics(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines() if '"loss"' in line]


def _train(data_dir: Path, out: Path, *overrides: str) -> list[dict]:
    from gcmp.config import load_config
    from gcmp.train.config import TrainConfig
    from gcmp.train.loop import train

    cfg = load_config(TrainConfig, TINY, [f"data_dir={data_dir}", f"output_dir={out}", "eval.val_samples=0",
                                          "checkpoint_every=0", *overrides])
    train(cfg)
    return _metrics(out)


def bench_tiny(data_dir: Path, work: Path, steps: int) -> dict:
    """samples/s of the tiny config after the first logging window (warm-up), shared images vs not."""
    out = {}
    for name, extra in (("tiny", ()), ("tiny_unshared", ("data.pairs_per_image=1",))):
        rows = _train(data_dir, work / name, f"max_steps={steps}", "tracking.log_every=10", *extra)
        later = rows[1:] or rows
        out[f"{name}_samples_per_s"] = max(r["samples_per_s"] for r in later)
        out[f"{name}_samples_per_cpu_s"] = max(r["samples_per_cpu_s"] for r in later)
    out["shared_images_speedup_cpu"] = out["tiny_samples_per_cpu_s"] / out["tiny_unshared_samples_per_cpu_s"]
    return out


# frozen encoders for the cache figure: tiny_cpu's own, and one the size of a pretrained ViT-S/16
CACHE_ENCODERS = {
    "tiny": (),
    "vit_small": ("model.vision.name=vit_small_patch16_224", "model.vision.model_kwargs.depth=12",
                  "model.vision.model_kwargs.embed_dim=384", "model.vision.model_kwargs.num_heads=6",
                  "model.vision.model_kwargs.mlp_ratio=4.0"),
}


def bench_cache(data_dir: Path, work: Path, num_pairs: int, repeats: int, name: str,
                max_steps_per_epoch: int | None = None) -> dict:
    """Second-epoch samples/s with a frozen encoder (`CACHE_ENCODERS[name]`), uncached vs cached.

    The two runs alternate `repeats` times and the best of each counts, so a burst of
    load from other processes on a shared machine does not decide the ratio.
    """
    steps_per_epoch = min(num_pairs // 16, max_steps_per_epoch or num_pairs)
    common = ("model.vision.freeze=true", "model.pointer.refine=false",  # the refiner reads pixels: no cache
              "epochs=2", f"tracking.log_every={steps_per_epoch}",
              f"data.max_train_pairs={steps_per_epoch * 16}", "data.pairs_per_image=1", "max_steps=null",
              *CACHE_ENCODERS[name])
    uncached, cached = [], []
    for r in range(repeats):
        uncached.append(_train(data_dir, work / f"{name}_plain{r}", *common)[1])
        cached.append(_train(data_dir, work / f"{name}_cached{r}", *common, "cache_vision_features=true")[1])
    best = lambda rows, key: max(row[key] for row in rows)
    return {
        f"{name}_epoch2_uncached_samples_per_s": best(uncached, "samples_per_s"),
        f"{name}_epoch2_cached_samples_per_s": best(cached, "samples_per_s"),
        f"{name}_epoch2_uncached_samples_per_cpu_s": best(uncached, "samples_per_cpu_s"),
        f"{name}_epoch2_cached_samples_per_cpu_s": best(cached, "samples_per_cpu_s"),
        f"{name}_cache_speedup_wall": best(cached, "samples_per_s") / best(uncached, "samples_per_s"),
        f"{name}_cache_speedup_cpu": best(cached, "samples_per_cpu_s") / best(uncached, "samples_per_cpu_s"),
    }


def bench_paper_shape() -> dict:
    """Parameter counts of the paper-shaped model, built on the meta device (no weights)."""
    from transformers import T5Config, T5ForConditionalGeneration

    from gcmp.config import load_config
    from gcmp.model.gcmp import GCMP
    from gcmp.model.tokenizer import build_tokenizer
    from gcmp.model.vision import VisionEncoder
    from gcmp.train.config import TrainConfig

    cfg = load_config(TrainConfig, PAPER, ["data_dir=unused", "model.vision.pretrained=false"]).model
    shape = yaml.safe_load(SHAPES.read_text())["flan_t5_xl"]
    with torch.device("meta"):
        vision = VisionEncoder(cfg.vision)
        base = T5ForConditionalGeneration(T5Config(**shape))
        model = GCMP.from_parts(cfg, vision, base, build_tokenizer([]))
    count = lambda params: sum(p.numel() for p in params)
    groups = model.parameter_groups()
    return {
        "paper_params_total": count(model.parameters()),
        "paper_params_trainable": count(p for ps in groups.values() for p in ps),
        "paper_params_vision": count(model.vision.parameters()),
        "paper_params_lm": count(model.lm.parameters()),
        "paper_params_projector": count(model.projector.parameters()),
        "paper_params_lora": count(groups.get("lora", [])),
        "paper_vision_tokens": vision.num_tokens,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=120, help="synthetic scenes in the benchmark dataset")
    parser.add_argument("--steps", type=int, default=30, help="optimizer steps for the tiny samples/s figure")
    parser.add_argument("--repeats", type=int, default=2, help="alternating cached/uncached runs (best counts)")
    args = parser.parse_args(argv)

    from gcmp.data_gen.reader import iter_refs
    from gcmp.data_gen.synthetic import make_synthetic_dataset

    results: dict = {"device": "cpu", "torch_threads": torch.get_num_threads()}
    with tempfile.TemporaryDirectory(prefix="gcmp-bench-") as tmp:
        work = Path(tmp)
        data_dir = make_synthetic_dataset(work / "data", num_scenes=args.scenes, seed=0, splits=("train",))
        num_pairs = sum(1 for _ in iter_refs(data_dir, "train"))
        results["train_pairs"] = num_pairs
        results.update(bench_tiny(data_dir, work, args.steps))
        results.update(bench_cache(data_dir, work, num_pairs, args.repeats, "tiny"))
        results.update(bench_cache(data_dir, work, num_pairs, args.repeats, "vit_small", max_steps_per_epoch=16))
    results.update(bench_paper_shape())

    print(f"tiny_cpu: {results['tiny_samples_per_s']:.1f} samples/s wall, "
          f"{results['tiny_samples_per_cpu_s']:.1f} samples per CPU-second ({results['torch_threads']} threads); "
          f"one image per pair: {results['tiny_unshared_samples_per_cpu_s']:.1f} per CPU-second -> shared images "
          f"{results['shared_images_speedup_cpu']:.2f}x")
    for name, label in (("tiny", "tiny_cpu's own encoder"), ("vit_small", "ViT-S/16-size encoder")):
        print(f"feature cache, epoch 2, frozen {label}: {results[f'{name}_epoch2_uncached_samples_per_s']:.1f} -> "
              f"{results[f'{name}_epoch2_cached_samples_per_s']:.1f} samples/s = "
              f"{results[f'{name}_cache_speedup_wall']:.2f}x wall; {results[f'{name}_cache_speedup_cpu']:.2f}x per "
              f"CPU-second (target >= 1.5x)")
    total, trainable = results["paper_params_total"], results["paper_params_trainable"]
    print(f"paper shape: {total / 1e9:.3f}B params, {trainable / 1e6:.1f}M trainable "
          f"({trainable / total:.2%}); vision {results['paper_params_vision'] / 1e9:.3f}B, "
          f"LM {results['paper_params_lm'] / 1e9:.3f}B, projector {results['paper_params_projector'] / 1e6:.1f}M, "
          f"LoRA {results['paper_params_lora'] / 1e6:.1f}M, {results['paper_vision_tokens']} image tokens")
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
