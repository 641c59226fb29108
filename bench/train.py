"""Training benchmarks on CPU, plus the paper model's shape checked on the meta device.

    python bench/train.py [--scenes 120] [--steps 30] [--repeats 2]
    python bench/train.py --memory-only [--memory-data SMALL LARGE]

0. memory: peak RSS and set-up time of `gcmp-train` (tiny_cpu, a fresh process each) for 5 steps
   on a small and a large dataset rendered at 224 px (default: 500 and 6,000 scenes of
   configs/data/default.yaml with 4 expressions each, generated into a temporary folder, a few
   minutes with up to 4 processes; `--memory-data` reuses two datasets). Each dataset runs twice, first with an
   empty Arrow cache (the shards are copied once, `gcmp.data_gen.reader`), then with it warm;
   the large/small ratio of the peak RSS is the figure (target <= 1.25);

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
import subprocess
import sys
import tempfile
import time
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


def _train_process(data_dir: Path, out: Path, arrow_cache: Path, steps: int) -> dict:
    """One `gcmp-train` process on tiny_cpu: its peak RSS (MiB), wall time and reported set-up time."""
    cmd = [sys.executable, "-m", "gcmp.train", "--config", str(TINY), f"data_dir={data_dir}", f"output_dir={out}",
           f"max_steps={steps}", "eval.val_samples=0", "checkpoint_every=0", "tracking.log_every=1"]
    env = {**os.environ, "GCMP_ARROW_CACHE": str(arrow_cache), "PYTHONPATH": str(REPO)}
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, text=True)
    stdout = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"gcmp-train failed on {data_dir}")
    summary = json.loads(stdout.strip().splitlines()[-1])
    return {"peak_rss_mib": usage.ru_maxrss / 1024, "wall_s": time.perf_counter() - start,
            "setup_s": summary["setup_s"]}


def _memory_datasets(work: Path) -> tuple[Path, Path]:
    """500 and 6,000 scenes of the default data config at 224 px, 4 expressions each."""
    config = REPO / "configs" / "data" / "default.yaml"
    out = []
    for scenes in (500, 6000):
        folder = work / f"data{scenes}"
        subprocess.run([sys.executable, "-m", "gcmp.data_gen.cli", "generate", "--config", str(config), "--out",
                        str(folder), "--num-scenes", str(scenes), "--workers", str(min(4, os.cpu_count() or 1)),
                        "--no-progress",
                        "expressions.per_scene=4"], check=True, env={**os.environ, "PYTHONPATH": str(REPO)})
        out.append(folder)
    return out[0], out[1]


def bench_memory(small: Path, large: Path, work: Path, steps: int = 5) -> dict:
    """Peak RSS and set-up time of gcmp-train on `small` and `large`, cold and warm Arrow cache.

    Runs alternate small/large, so load from other processes falls on both.
    """
    from gcmp.train.data import load_pairs

    out: dict = {}
    for name, data in (("small", small), ("large", large)):
        ds, pairs = load_pairs(str(data), "train")
        out[f"memory_{name}_train_scenes"], out[f"memory_{name}_train_pairs"] = len(ds), len(pairs)
    for phase in ("cold", "warm"):
        for name, data in (("small", small), ("large", large)):
            run = _train_process(data, work / f"mem_{phase}_{name}", work / f"arrow_{name}", steps)
            out.update({f"memory_{name}_{phase}_{k}": v for k, v in run.items()})
        out[f"memory_rss_ratio_{phase}"] = out[f"memory_large_{phase}_peak_rss_mib"] / \
            out[f"memory_small_{phase}_peak_rss_mib"]
    return out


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


def _print_memory(r: dict) -> None:
    for phase, label in (("cold", "empty Arrow cache"), ("warm", "warm Arrow cache")):
        print(f"gcmp-train, 5 steps, {label}: peak RSS {r[f'memory_small_{phase}_peak_rss_mib']:.0f} MiB on "
              f"{r['memory_small_train_scenes']} train scenes, {r[f'memory_large_{phase}_peak_rss_mib']:.0f} MiB on "
              f"{r['memory_large_train_scenes']} -> ratio {r[f'memory_rss_ratio_{phase}']:.3f} (target <= 1.25); "
              f"set-up {r[f'memory_small_{phase}_setup_s']:.1f} s / {r[f'memory_large_{phase}_setup_s']:.1f} s, "
              f"process {r[f'memory_small_{phase}_wall_s']:.1f} s / {r[f'memory_large_{phase}_wall_s']:.1f} s")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=120, help="synthetic scenes in the benchmark dataset")
    parser.add_argument("--steps", type=int, default=30, help="optimizer steps for the tiny samples/s figure")
    parser.add_argument("--repeats", type=int, default=2, help="alternating cached/uncached runs (best counts)")
    parser.add_argument("--memory-data", nargs=2, type=Path, metavar=("SMALL", "LARGE"), default=None,
                        help="datasets for the memory figure (default: generate 500 and 6,000 scenes)")
    parser.add_argument("--memory-only", action="store_true", help="only the memory figure")
    args = parser.parse_args(argv)

    from gcmp.data_gen.reader import iter_refs
    from gcmp.data_gen.synthetic import make_synthetic_dataset

    results: dict = {"device": "cpu", "torch_threads": torch.get_num_threads()}
    with tempfile.TemporaryDirectory(prefix="gcmp-bench-") as tmp:
        work = Path(tmp)
        small, large = args.memory_data or _memory_datasets(work)
        results.update(bench_memory(small, large, work))
        _print_memory(results)
        if args.memory_only:
            print(json.dumps(results))
            return 0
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
