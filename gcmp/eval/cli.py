"""`gcmp-eval`: predict with a checkpoint, score prediction files, run baselines, write reports.

    gcmp-eval predict  --checkpoint CKPT --data DIR --split test --out preds.jsonl
    gcmp-eval baseline --kind name-only --data DIR --split test --out preds.jsonl [--known-from DATA]
    gcmp-eval score    --predictions preds.jsonl --data DIR --split test --out metrics.json
    gcmp-eval report   --metrics a.json b.json --names gcmp name-only --out report/
    gcmp-eval stages   --checkpoint CKPT --data DIR --split train --out stages.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from gcmp.errors import GcmpError, run_cli
from gcmp.io import atomic_write_json

# Subcommands import their modules when they run, so `score` and `baseline` start
# without loading torch and transformers.


def _score(args: argparse.Namespace) -> None:
    from gcmp.eval.metrics import score_predictions
    from gcmp.eval.predictions import read_predictions
    from gcmp.eval.references import load_truth

    if not 0 <= args.score_threshold <= 1:
        raise GcmpError(f"--score-threshold must be in [0, 1], got {args.score_threshold}")
    twice = sorted({s for s in args.split if args.split.count(s) > 1})
    if twice:
        raise GcmpError(f"--split names {', '.join(twice)} more than once (each expression would be scored twice)")
    predictions = read_predictions(args.predictions)
    if args.limit is not None and args.limit < 0:
        raise GcmpError(f"--limit must be non-negative, got {args.limit}")
    per_split = [load_truth(args.data, split) for split in args.split]
    # The first N expressions per split, in dataset order: the ones `predict --limit N` answers.
    truths = [t for split_truths in per_split for t in split_truths[: args.limit]]
    if args.limit is not None:
        # Predictions outside the view are left out; ones for unknown expressions still fail.
        view = {t.key for t in truths}
        known = {t.key for split_truths in per_split for t in split_truths}
        predictions = [p for p in predictions if p.key in view or p.key not in known]
    metrics = score_predictions(truths, predictions, score_threshold=args.score_threshold)
    metrics = {"predictions": str(args.predictions), "data": str(args.data), **metrics}
    atomic_write_json(args.out, metrics, indent=2)
    overall = metrics["overall"]
    shown = "  ".join(f"{k}={_fmt(overall[k])}" for k in ("mAP@0.3", "mAP@0.5", "mAP@0.75", "acc@0.5"))
    print(f"{overall['n_expressions']} expressions  {shown}  -> {args.out}")


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}"


def _baseline(args: argparse.Namespace) -> None:
    from gcmp.data_gen.reader import load_split
    from gcmp.eval.baselines import ROW_COLUMNS, run_baseline, training_vocabulary
    from gcmp.eval.predictions import write_predictions

    known = None
    if args.known_from is not None:
        if args.kind != "name-only":
            raise GcmpError(f"--known-from: only name-only has a vocabulary (got --kind {args.kind})")
        try:
            known = training_vocabulary(args.known_from)
        except GcmpError as exc:
            raise GcmpError(f"--known-from {args.known_from}: {exc}") from None
    rows = load_split(args.data, args.split, columns=ROW_COLUMNS)
    records = list(run_baseline(args.kind, rows, seed=args.seed, known=known))
    write_predictions(args.out, records)
    print(f"{args.kind}: {len(records)} predictions -> {args.out}")


def _predict(args: argparse.Namespace) -> None:
    from gcmp.eval.predict import predict_split
    from gcmp.eval.predictions import write_predictions

    records = predict_split(
        args.checkpoint, args.data, args.split, mode=args.mode, batch_size=args.batch_size,
        num_beams=args.num_beams, max_new_tokens=args.max_new_tokens, limit=args.limit, device=args.device,
    )
    write_predictions(args.out, records)
    print(f"{len(records)} predictions -> {args.out}")


def _report(args: argparse.Namespace) -> None:
    from gcmp.eval.report import write_report

    path = write_report(
        args.metrics, args.out, names=args.names, data_dir=args.data, split=args.split,
        predictions=args.predictions, examples_per_type=args.examples_per_type,
    )
    print(f"report -> {path}")


def _stages(args: argparse.Namespace) -> None:
    from gcmp.eval.predict import _device
    from gcmp.eval.stages import pointer_stages, stages_markdown
    from gcmp.io import atomic_write_text
    from gcmp.model import GCMP

    model = GCMP.from_pretrained(args.checkpoint).to(_device(args.device))
    report = pointer_stages(model, args.data, args.split, shapes=args.shapes, per_shape=args.per_shape,
                            batch_size=args.batch_size, held_only=args.held)
    report = {"checkpoint": str(args.checkpoint), "data": str(args.data), **report}
    atomic_write_json(args.out, report, indent=2)
    table = stages_markdown(report)
    atomic_write_text(Path(args.out).with_suffix(".md"), table)
    print(table + f"-> {args.out}")


def build_parser() -> argparse.ArgumentParser:
    """The `gcmp-eval` argument parser."""
    parser = argparse.ArgumentParser(prog="gcmp-eval", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("predict", help="run a GCMP checkpoint on a split and write predictions (JSONL)")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--out", required=True)
    p.add_argument("--mode", choices=["box", "point"], default="box")
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--num-beams", type=int, default=3)
    p.add_argument("--max-new-tokens", type=int, default=64)
    p.add_argument("--limit", type=int, default=None, help="predict only the first N expressions")
    p.add_argument("--device", default="auto", help="auto (CUDA when available), cpu or cuda[:N]")
    p.set_defaults(run=_predict)

    p = sub.add_parser("score", help="score a prediction file against a dataset split")
    p.add_argument("--predictions", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--split", nargs="+", default=["test"], help="one or more splits (adds by_split)")
    p.add_argument("--out", required=True)
    p.add_argument("--score-threshold", type=float, default=0.5)
    p.add_argument("--limit", type=int, default=None,
                   help="score only the first N expressions of each split (those `predict --limit N` answers)")
    p.set_defaults(run=_score)

    p = sub.add_parser("baseline", help="write predictions of an offline baseline perceptor")
    p.add_argument("--kind", required=True, choices=["name-only", "random-object", "random"])
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--known-from", default=None, metavar="DATA",
                   help="name-only knows only the colours, textures, shapes and categories of DATA's train split "
                        "(a detector trained on it; default: every word of the engine)")
    p.set_defaults(run=_baseline)

    p = sub.add_parser("report", help="write report.md and report.html from metrics files")
    p.add_argument("--metrics", nargs="+", required=True)
    p.add_argument("--names", nargs="+", default=None, help="one name per metrics file (default: file stems)")
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--data", default=None, help="dataset folder, for the example gallery")
    p.add_argument("--split", default="test")
    p.add_argument("--predictions", nargs="+", default=None, help="prediction files, one per metrics file")
    p.add_argument("--examples-per-type", type=int, default=3)
    p.set_defaults(run=_report)

    p = sub.add_parser("stages", help="where a pointer GCMP's single-target answers go wrong, per target shape")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="train")
    p.add_argument("--out", required=True, help="JSON file (a Markdown table is written beside it, .md)")
    p.add_argument("--shapes", nargs="+", default=None, help="only these target shapes (default: all)")
    p.add_argument("--per-shape", type=int, default=100, help="at most N expressions per shape, in dataset order")
    p.add_argument("--held", action="store_true",
                   help="only targets lying in or on another object (the heart on its pad, the block on the cube)")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--device", default="auto", help="auto (CUDA when available), cpu or cuda[:N]")
    p.set_defaults(run=_stages)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `gcmp-eval`; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.command in ("predict", "score", "baseline", "stages") and Path(args.out).is_dir():
        raise GcmpError(f"--out {args.out} is a folder; give the path of the file to write")
    args.run(args)
    return 0


def cli() -> None:
    """Console-script wrapper: one-line errors, exit code 2."""
    sys.exit(run_cli(main))


if __name__ == "__main__":
    cli()
