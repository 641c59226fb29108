"""Benchmark: `predict` throughput of the tiny GCMP (batched vs batch size 1) and scoring time.

Prediction runs an untrained model of the `configs/train/tiny_cpu.yaml` shape, saved
and loaded through `save_pretrained` / `from_pretrained`; an untrained decoder never
stops early, so every expression costs the full `--max-new-tokens` (the worst case).
Scoring times `gcmp-eval score`'s work on `--score-n` predictions of a synthetic
dataset: reading the JSONL, loading the COCO truth, all metrics and breakdowns.

    python bench/eval.py [--predict-n 48] [--batch-size 16] [--num-beams 3] [--score-n 10000]

Prints a small table, then one JSON line.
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
ROOT = Path(__file__).resolve().parents[1]


def bench_scoring(work: Path, n: int) -> dict:
    """Seconds to score `n` predictions (file to metrics) on a synthetic test split."""
    import numpy as np

    from gcmp.data_gen.reader import load_split
    from gcmp.data_gen.synthetic import make_synthetic_dataset
    from gcmp.eval.baselines import ROW_COLUMNS, run_baseline
    from gcmp.eval.metrics import score_predictions
    from gcmp.eval.predictions import PredictionRecord, read_predictions, write_predictions
    from gcmp.eval.references import load_truth

    data = make_synthetic_dataset(work / "data", num_scenes=max(1, n // 5), seed=0, splits=("test",))
    rows = load_split(data, "test", columns=ROW_COLUMNS)
    rng = np.random.default_rng(0)
    records = []
    # name-only boxes jittered, plus random boxes: realistic numbers of hits and false positives
    for a, b in zip(run_baseline("name-only", rows), run_baseline("random", rows, seed=1)):
        boxes = [[v + rng.normal(0, 2) for v in box] for box in a.boxes] + b.boxes
        boxes = [[min(x1, x2), min(y1, y2), max(x1, x2), max(y1, y2)] for x1, y1, x2, y2 in boxes]
        records.append(PredictionRecord(a.scene_id, a.expression_index, boxes, list(rng.uniform(0, 1, len(boxes)))))
    records = records[:n]
    path = work / "preds.jsonl"
    write_predictions(path, records)
    t0 = time.perf_counter()
    preds = read_predictions(path)
    keys = {p.key for p in preds}
    truths = [t for t in load_truth(data, "test") if t.key in keys]
    t1 = time.perf_counter()
    metrics = score_predictions(truths, preds)
    t2 = time.perf_counter()
    return {
        "score_n": len(preds),
        "score_boxes": sum(len(p.boxes) for p in preds),
        "score_s": round(t2 - t0, 3),
        "score_metrics_only_s": round(t2 - t1, 3),
        "score_breakdowns": len(metrics["by_type"]) + len(metrics["by_relation"]) + len(metrics["by_group"]),
    }


def bench_predict(work: Path, n: int, batch_size: int, num_beams: int, max_new_tokens: int) -> dict:
    """Expressions/s of `predict_split` at `batch_size` and at batch size 1."""
    import torch
    import yaml

    from gcmp.config import from_dict
    from gcmp.data_gen.reader import iter_refs
    from gcmp.data_gen.synthetic import make_synthetic_dataset
    from gcmp.eval.predict import predict_split
    from gcmp.model import GCMP, GCMPConfig
    from gcmp.model.tokenizer import build_tokenizer

    torch.manual_seed(0)
    data = make_synthetic_dataset(work / "pdata", num_scenes=max(4, n // 3), seed=1, splits=("test",), image_size=128)
    config = from_dict(GCMPConfig, yaml.safe_load((ROOT / "configs/train/tiny_cpu.yaml").read_text())["model"])
    ckpt = work / "tiny"
    GCMP.build(config, build_tokenizer(r.text for r in iter_refs(data, "test"))).save_pretrained(ckpt)
    model = GCMP.from_pretrained(ckpt)
    result = {"predict_n": n, "num_beams": num_beams, "max_new_tokens": max_new_tokens,
              "torch_threads": torch.get_num_threads()}
    predict_split(model, data, "test", batch_size=batch_size, num_beams=num_beams, max_new_tokens=max_new_tokens,
                  limit=min(n, batch_size), progress=False)  # warm-up
    for label, bs in (("batched", batch_size), ("batch1", 1)):
        t0 = time.perf_counter()
        records = predict_split(model, data, "test", batch_size=bs, num_beams=num_beams,
                                max_new_tokens=max_new_tokens, limit=n, progress=False)
        elapsed = time.perf_counter() - t0
        result[f"{label}_batch_size"] = bs
        result[f"{label}_expr_per_s"] = round(len(records) / elapsed, 2)
    result["batched_over_batch1"] = round(result["batched_expr_per_s"] / result["batch1_expr_per_s"], 2)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--predict-n", type=int, default=48, help="expressions to predict (0 skips prediction)")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--num-beams", type=int, default=3)
    parser.add_argument("--max-new-tokens", type=int, default=32)
    parser.add_argument("--score-n", type=int, default=10000)
    args = parser.parse_args(argv)
    result: dict = {"bench": "eval"}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        result.update(bench_scoring(work, args.score_n))
        print(f"score {result['score_n']} predictions ({result['score_boxes']} boxes): {result['score_s']:.2f} s "
              f"(metrics only {result['score_metrics_only_s']:.2f} s, {result['score_breakdowns']} breakdown subsets)")
        if args.predict_n > 0:
            result.update(bench_predict(work, args.predict_n, args.batch_size, args.num_beams, args.max_new_tokens))
            print(f"predict, {args.num_beams} beams, {args.max_new_tokens} new tokens, "
                  f"{result['torch_threads']} torch threads:")
            print(f"  batch {args.batch_size:>3}: {result['batched_expr_per_s']:.2f} expr/s")
            print(f"  batch   1: {result['batch1_expr_per_s']:.2f} expr/s")
            print(f"  ratio    : {result['batched_over_batch1']:.2f}x")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
