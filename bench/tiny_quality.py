"""The tiny recipe's headline figure in one command, through the public CLIs.

    python bench/tiny_quality.py --out DIR [--num-scenes 10000] [--minutes M | --steps N]
        [--data EXISTING_DATASET] [--config configs/train/tiny_cpu.yaml] [--set key=value ...] [--limit 1000]

1. `gcmp-data generate` with configs/data/default.yaml at the image size the training
   config's encoder reads (`model.vision.model_kwargs.img_size`) into DIR/data (skipped with
   `--data`, which reuses a dataset, e.g. for several experiments on the same data);
2. `gcmp-train` for the config's own `max_steps` (the shipped recipe's budget), or `--steps`,
   or, with `--minutes`, the steps a 30-step calibration run says fit in that wall time;
3. `gcmp-eval predict` on `test` and on the held-out test splits (`--limit` expressions each),
   `gcmp-eval score` of each: DIR/metrics.json (`test`) and DIR/metrics_<split>.json;
4. the name-only baseline on the same splits: DIR/baseline_metrics.json (`test`) and
   DIR/baseline_metrics_<split>.json.

Prints one JSON line: acc@0.5 per type (single-target), mAP@0.3/0.5/0.75 simple/complex on
`test`, the same per held-out split, samples/s, steps and wall times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
DATA_CONFIG = REPO / "configs" / "data" / "default.yaml"
TRAIN_CONFIG = REPO / "configs" / "train" / "tiny_cpu.yaml"
TEST_SPLITS = ("test", "test_l2_combos", "test_l3_objects", "test_l4_templates")
CALIBRATION_STEPS = 30
TYPES = ("simple", "attribute", "spatial", "knowledge")


def _run(args: list[str], log: Path) -> float:
    """Run `python -m ...args`, appending its output to `log`; returns its wall time."""
    start = time.perf_counter()
    with open(log, "a", encoding="utf-8") as fh:
        fh.write(f"$ {' '.join(args)}\n")
        fh.flush()
        proc = subprocess.run([sys.executable, "-m", *args], stdout=fh, stderr=subprocess.STDOUT, cwd=REPO)
    if proc.returncode:
        sys.exit(f"error: `{' '.join(args[:2])}` failed (exit {proc.returncode}); see {log}")
    return time.perf_counter() - start


def _image_size(config: Path, overrides: list[str]) -> int:
    for item in overrides:
        if item.startswith("model.vision.model_kwargs"):
            sys.exit("error: set the image size in the config file, not with --set")
    kwargs = yaml.safe_load(config.read_text())["model"]["vision"].get("model_kwargs") or {}
    return int(kwargs.get("img_size", 224))


def _train_metrics(run: Path) -> list[dict]:
    lines = (run / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def _headline(metrics: dict) -> dict:
    """The figures of one scored split: acc@0.5 per type, mAP per group."""
    out = {f"acc50_{t}": metrics["by_type"].get(t, {}).get("acc@0.5") for t in TYPES}
    for group in ("simple", "complex"):
        for thr in ("0.3", "0.5", "0.75"):
            out[f"mAP{thr}_{group}"] = metrics["by_group"].get(group, {}).get(f"mAP@{thr}")
    return out


def _rounded(d: dict) -> dict:
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--minutes", type=float,
                        help="training wall budget: steps = minutes x samples/s of a 30-step calibration run "
                             "(default: the config's own max_steps)")
    parser.add_argument("--steps", type=int, help="train this many steps instead of --minutes x calibrated rate")
    parser.add_argument("--num-scenes", type=int, default=10000)
    parser.add_argument("--data", type=Path, help="reuse this dataset instead of generating DIR/data")
    parser.add_argument("--config", type=Path, default=TRAIN_CONFIG)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="training config override (repeatable)")
    parser.add_argument("--limit", type=int, default=1000, help="expressions predicted per test split")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    log = out / "log.txt"
    walls: dict[str, float] = {}

    data = args.data.resolve() if args.data else out / "data"
    if not args.data:
        size = _image_size(args.config, args.overrides)
        walls["generate_s"] = _run(
            ["gcmp.data_gen.cli", "generate", "--config", str(DATA_CONFIG), "--out", str(data),
             "--num-scenes", str(args.num_scenes), "--workers", str(args.workers), "--no-progress",
             f"render.width={size}", f"render.height={size}"]
            + (["--resume"] if (data / "config.yaml").exists() else []),
            log,
        )

    # a measurement is a fresh run: replace the one a former call left in OUT
    train = ["gcmp.train", "--config", str(args.config), f"data_dir={data}", "--overwrite", *args.overrides]
    samples_per_s = None
    if args.steps:
        steps = args.steps
    elif args.minutes:
        calib = out / "calibration"
        _run(train + [f"output_dir={calib}", f"max_steps={CALIBRATION_STEPS}", "checkpoint_every=0",
                      "eval.val_samples=0", "tracking.log_every=10"], log)
        windows = [m for m in _train_metrics(calib) if "samples_per_s" in m][1:]  # first window: warm-up
        samples_per_s = max(m["samples_per_s"] for m in windows)
        cfg = yaml.safe_load((calib / "config.yaml").read_text())
        steps = max(1, int(args.minutes * 60 * samples_per_s / cfg["effective_batch_size"]))
    else:
        steps = None  # the config's max_steps

    run = out / "run"
    budget = [f"max_steps={steps}"] if steps else []
    walls["train_s"] = _run(train + [f"output_dir={run}", *budget, "checkpoint_every=0"], log)
    history = _train_metrics(run)
    losses = [m["loss"] for m in history if "loss" in m]
    speeds = [m["samples_per_s"] for m in history if "samples_per_s" in m]
    val = [m for m in history if "val_acc50" in m]

    preds, base = out / "predictions", out / "baseline"
    preds.mkdir(exist_ok=True)
    base.mkdir(exist_ok=True)
    start = time.perf_counter()
    for split in TEST_SPLITS:
        _run(["gcmp.eval.cli", "predict", "--checkpoint", str(run / "final"), "--data", str(data),
              "--split", split, "--out", str(preds / f"{split}.jsonl"), "--limit", str(args.limit),
              "--num-beams", "1", "--device", "cpu"], log)
        _run(["gcmp.eval.cli", "baseline", "--kind", "name-only", "--data", str(data), "--split", split,
              "--out", str(base / f"{split}.jsonl")], log)
    walls["predict_s"] = time.perf_counter() - start
    for folder, prefix in ((preds, "metrics"), (base, "baseline_metrics")):
        for split in TEST_SPLITS:
            name = f"{prefix}.json" if split == "test" else f"{prefix}_{split}.json"
            _run(["gcmp.eval.cli", "score", "--predictions", str(folder / f"{split}.jsonl"), "--data", str(data),
                  "--split", split, "--out", str(out / name), "--limit", str(args.limit)], log)

    def scored(prefix: str, split: str) -> dict:
        name = f"{prefix}.json" if split == "test" else f"{prefix}_{split}.json"
        return _rounded(_headline(json.loads((out / name).read_text())))

    line = {
        "config": str(args.config.relative_to(REPO) if args.config.is_relative_to(REPO) else args.config),
        "overrides": args.overrides, "steps": history[-1].get("step") if history else steps,
        "minutes": args.minutes,
        "calibration_samples_per_s": round(samples_per_s, 1) if samples_per_s else None,
        "train_samples_per_s": round(sum(speeds[1:]) / max(1, len(speeds) - 1), 1) if speeds else None,
        "loss_first": losses[0] if losses else None, "loss_last": losses[-1] if losses else None,
        "val_acc50": val[-1]["val_acc50"] if val else None,
        "test": scored("metrics", "test"),
        "heldout": {s: scored("metrics", s) for s in TEST_SPLITS[1:]},
        "name_only_test": scored("baseline_metrics", "test"),
        **{k: round(v, 1) for k, v in walls.items()},
    }
    (out / "summary.json").write_text(json.dumps(line, indent=2))
    print(json.dumps(line))


if __name__ == "__main__":
    main()
