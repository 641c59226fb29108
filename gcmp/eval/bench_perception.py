"""`gcmp-bench perception`: predict, score and report several perceptors in one go.

    gcmp-bench perception --data DIR --split test \\
        --perceptors gcmp:runs/tiny/checkpoints/last,name-only,random --out reports/perception

writes `OUT/predictions/<name>.jsonl`, `OUT/metrics/<name>.json` and the report
(`OUT/report.md`, `OUT/report.html`, plot and gallery).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from gcmp.data_gen.reader import load_split
from gcmp.errors import GcmpError, run_cli
from gcmp.eval.baselines import BASELINES, ROW_COLUMNS, run_baseline
from gcmp.eval.metrics import score_predictions
from gcmp.eval.predictions import read_predictions, write_predictions
from gcmp.eval.references import load_truth
from gcmp.eval.report import write_report
from gcmp.io import atomic_write_json


@dataclass(frozen=True)
class Perceptor:
    """A perceptor of the benchmark: a baseline kind, or `gcmp` with its checkpoint."""

    name: str
    kind: str
    checkpoint: str | None = None


def parse_perceptors(spec: str) -> list[Perceptor]:
    """Parse `gcmp:CKPT,name-only,random` into perceptors with unique names."""
    perceptors = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        if item.startswith("gcmp:"):
            checkpoint = item[len("gcmp:"):]
            if not checkpoint:
                raise GcmpError("--perceptors: 'gcmp:' needs a checkpoint folder, e.g. gcmp:runs/tiny/checkpoints/last")
            perceptors.append(Perceptor("gcmp", "gcmp", checkpoint))
        elif item in BASELINES:
            perceptors.append(Perceptor(item, item))
        else:
            raise GcmpError(
                f"--perceptors: unknown perceptor '{item}' (use gcmp:CKPT or one of {', '.join(BASELINES)})"
            )
    if not perceptors:
        raise GcmpError("--perceptors is empty")
    names = [p.name for p in perceptors]
    if len(set(names)) < len(names):
        # Several checkpoints: name each after its folder.
        perceptors = [
            Perceptor(f"gcmp-{Path(p.checkpoint).name}", p.kind, p.checkpoint) if p.kind == "gcmp" else p
            for p in perceptors
        ]
        names = [p.name for p in perceptors]
        if len(set(names)) < len(names):
            raise GcmpError(f"--perceptors names a perceptor twice: {spec}")
    return perceptors


def run_benchmark(
    data_dir: str, split: str, perceptors: Sequence[Perceptor], out_dir: str | Path, *, batch_size: int = 16,
    num_beams: int = 3, max_new_tokens: int = 64, limit: int | None = None, seed: int = 0,
    score_threshold: float = 0.5, examples_per_type: int = 3,
) -> Path:
    """Predict, score and report every perceptor; returns the path of `report.html`.

    With `limit`, every perceptor answers (and is scored on) the same first N expressions.
    """
    out_dir = Path(out_dir)
    truths = load_truth(data_dir, split)[:limit]
    keys = {t.key for t in truths}
    metrics_paths, pred_paths = [], []
    for p in perceptors:
        if p.kind == "gcmp":
            # Imported here so that baseline-only runs never load torch and transformers.
            from gcmp.eval.predict import predict_split

            records = predict_split(p.checkpoint, data_dir, split, batch_size=batch_size, num_beams=num_beams,
                                    max_new_tokens=max_new_tokens, limit=limit)
        else:
            rows = load_split(data_dir, split, columns=ROW_COLUMNS)
            records = [r for r in run_baseline(p.kind, rows, seed=seed) if r.key in keys]
        pred_path = out_dir / "predictions" / f"{p.name}.jsonl"
        write_predictions(pred_path, records)
        # Score what was written, so the report reflects the files a reader gets.
        metrics = score_predictions(truths, read_predictions(pred_path), score_threshold=score_threshold)
        metrics_path = out_dir / "metrics" / f"{p.name}.json"
        atomic_write_json(metrics_path, {"perceptor": p.name, "predictions": str(pred_path), "data": str(data_dir),
                                         **metrics}, indent=2)
        o = metrics["overall"]
        print(f"{p.name}: mAP@0.5={_pct(o['mAP@0.5'])} acc@0.5={_pct(o['acc@0.5'])} ({o['n_expressions']} expressions)")
        metrics_paths.append(metrics_path)
        pred_paths.append(pred_path)
    return write_report(metrics_paths, out_dir, names=[p.name for p in perceptors], data_dir=data_dir, split=split,
                        predictions=pred_paths, examples_per_type=examples_per_type)


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}"


def build_parser() -> argparse.ArgumentParser:
    """The `gcmp-bench` argument parser."""
    parser = argparse.ArgumentParser(prog="gcmp-bench", description="gcmp benchmarks")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("perception", help="predict + score + report several perceptors")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--perceptors", required=True, help="comma list: gcmp:CKPT, name-only, random-object, random")
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--num-beams", type=int, default=3)
    p.add_argument("--max-new-tokens", type=int, default=64)
    p.add_argument("--limit", type=int, default=None, help="only the first N expressions (quick runs)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random baselines")
    p.add_argument("--score-threshold", type=float, default=0.5)
    p.add_argument("--examples-per-type", type=int, default=3)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `gcmp-bench`; returns the exit code."""
    args = build_parser().parse_args(argv)
    path = run_benchmark(
        args.data, args.split, parse_perceptors(args.perceptors), args.out, batch_size=args.batch_size,
        num_beams=args.num_beams, max_new_tokens=args.max_new_tokens, limit=args.limit, seed=args.seed,
        score_threshold=args.score_threshold,
        examples_per_type=args.examples_per_type,
    )
    print(f"report -> {path}")
    return 0


def cli() -> None:
    """Console-script wrapper: one-line errors, exit code 2."""
    sys.exit(run_cli(main))
