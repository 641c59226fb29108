"""The paper-shaped GCMP on one GPU: training samples/s and peak memory, with and without the feature cache.

    python bench/gpu_paper.py [--steps 20] [--work DIR]      # on a GPU: about 5 minutes on one H100 (not yet run)
    python bench/gpu_paper.py --tiny                         # the same code on a CPU at toy size (the suite runs it)

Nothing is downloaded. The script writes random weights in the paper's shapes where a user would keep
the downloaded ones: EVA-CLIP/g (`eva_giant_patch14_clip_224`, timm) as a local checkpoint file and a
T5 with flan-t5-xl's shapes (bench/paper_shapes.yaml) as a local model folder, with the offline tokenizer
of a synthetic 224 px dataset (its vocabulary is a few hundred tokens instead of 32,128: the LM head is
under 1% of the model's compute). Then it trains `configs/train/paper_flant5xl.yaml` as it is, with only
those paths, the data and the length changed: both parts frozen and loaded by reference, mlp2x_gelu, LoRA
r=16 on q,k,v,o, bf16 autocast, 16 pairs per micro-batch and 8 micro-batches per optimizer step (the
paper's batch of 128), `--steps` optimizer steps, twice: with the encoder run at every step, and with
its features computed once first (`cache_vision_features`, the paper config's default). Prints
samples/s after the first logging window and the peak memory of each run (GPU memory on a GPU, the
process's peak RSS on a CPU), then one JSON line. The paper's own run implies about 29 samples/s per A100.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

import torch
import yaml

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "configs" / "train" / "paper_flant5xl.yaml"
SHAPES = Path(__file__).with_name("paper_shapes.yaml")


def _flow(value) -> str:
    """A value as a one-line YAML override."""
    return yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()


def write_random_weights(work: Path, vision: dict, t5_shape: dict, texts: list[str], device: str) -> tuple[Path, Path]:
    """A timm checkpoint file and a T5 model folder (with the offline tokenizer) of random weights."""
    import timm
    from safetensors.torch import save_file
    from transformers import T5ForConditionalGeneration

    from gcmp.model.language import LMConfig, scratch_t5_config
    from gcmp.model.tokenizer import build_tokenizer

    vision_file = work / "vision.safetensors"
    with torch.device(device):  # random init of a billion parameters is much faster on the GPU
        encoder = timm.create_model(vision["name"], pretrained=False, **vision.get("model_kwargs", {}))
    save_file({k: v.contiguous().cpu() for k, v in encoder.state_dict().items()}, str(vision_file))
    del encoder
    tokenizer = build_tokenizer(texts)
    config = scratch_t5_config(LMConfig(t5_config=t5_shape), len(tokenizer), tokenizer.pad_token_id,
                               tokenizer.eos_token_id)
    lm_dir = work / "t5"
    with torch.device(device):
        lm = T5ForConditionalGeneration(config)
    lm.save_pretrained(str(lm_dir))
    tokenizer.save_pretrained(str(lm_dir))
    del lm
    return vision_file, lm_dir


def train_once(data_dir: Path, out: Path, overrides: list[str]) -> dict:
    """One training run of the paper config with `overrides`: samples/s, peak memory, set-up time."""
    from gcmp.config import load_config
    from gcmp.train.config import TrainConfig
    from gcmp.train.loop import train

    cfg = load_config(TrainConfig, PAPER, [f"data_dir={data_dir}", f"output_dir={out}", *overrides])
    if torch.cuda.is_available():
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()
    start = time.perf_counter()
    summary = train(cfg)
    wall = time.perf_counter() - start
    windows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines() if '"loss"' in line]
    steady = windows[1:] or windows  # the first window pays for warm-up (allocator, kernels)
    seconds_per_sample = sum(1 / w["samples_per_s"] for w in steady)  # windows hold equally many samples
    result = {"samples_per_s": len(steady) / seconds_per_sample, "setup_s": summary["setup_s"], "wall_s": wall,
              "steps": summary["steps"], "final_loss": summary["loss"]}
    if torch.cuda.is_available():
        result["peak_gpu_mib"] = torch.cuda.max_memory_allocated() / 2**20
    else:
        result["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def run(work: Path, steps: int, tiny: bool) -> dict:
    """Build the random-weight parts and the data in `work`, then train without and with the feature cache."""
    from gcmp.data_gen.reader import iter_refs
    from gcmp.data_gen.synthetic import make_synthetic_dataset

    shapes = yaml.safe_load(SHAPES.read_text())
    device = "cuda" if torch.cuda.is_available() else "cpu"
    if tiny:
        vision, t5_shape, image_size = shapes["tiny"]["vision"], shapes["tiny"]["t5"], 32
        batch, accumulation, workers = 4, 2, 0
    else:
        vision, t5_shape, image_size = {"name": "eva_giant_patch14_clip_224"}, shapes["flan_t5_xl"], 224
        batch, accumulation, workers = 16, 8, 4
    pairs_needed = steps * batch * accumulation
    data_dir = make_synthetic_dataset(work / "data", num_scenes=max(8, pairs_needed // 5), seed=0,
                                      image_size=image_size, splits=("train",))
    texts = [r.text for r in iter_refs(data_dir, "train")]
    vision_file, lm_dir = write_random_weights(work, vision, t5_shape, texts, device)
    log_every = max(1, steps // 4)
    common = [f"model.vision.name={vision['name']}", "model.vision.pretrained=false",
              f"model.vision.checkpoint_path={vision_file}", f"model.vision.model_kwargs={_flow(vision.get('model_kwargs', {}))}",
              f"model.lm.name={lm_dir}", f"max_steps={steps}", f"batch_size={batch}",
              f"effective_batch_size={batch * accumulation}", f"data.num_workers={workers}",
              f"data.max_train_pairs={max(pairs_needed, batch * accumulation)}", "eval.val_samples=0",
              "checkpoint_every=0", "tracking.log_with=[]", f"tracking.log_every={log_every}"]
    results = {"device": torch.cuda.get_device_name() if device == "cuda" else "cpu", "tiny": tiny,
               "steps": steps, "batch_size": batch, "effective_batch_size": batch * accumulation,
               "train_pairs": len(texts)}
    for name, cached in (("uncached", "false"), ("cached", "true")):
        run_result = train_once(data_dir, work / name, [*common, f"cache_vision_features={cached}",
                                                        f"cache_dir={work / 'feature_cache'}"])
        results.update({f"{name}_{k}": v for k, v in run_result.items()})
    results["cache_speedup"] = results["cached_samples_per_s"] / results["uncached_samples_per_s"]
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20, help="optimizer steps per run")
    parser.add_argument("--tiny", action="store_true", help="toy shapes on the CPU (a dry run of the same code)")
    parser.add_argument("--work", type=Path, default=None, help="folder for weights, data and runs (default: temporary)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gcmp-gpu-paper-") as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        results = run(work, args.steps, args.tiny)
    memory = "peak_gpu_mib" if "uncached_peak_gpu_mib" in results else "peak_rss_mib"
    for name in ("uncached", "cached"):
        print(f"{'tiny' if args.tiny else 'paper'} shape on {results['device']}, {name}: "
              f"{results[f'{name}_samples_per_s']:.2f} samples/s, {memory} {results[f'{name}_{memory}']:.0f}, "
              f"set-up {results[f'{name}_setup_s']:.1f} s, run {results[f'{name}_wall_s']:.1f} s")
    print(f"feature cache: {results['cache_speedup']:.2f}x samples/s (the paper implies about 29 samples/s per A100)")
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
