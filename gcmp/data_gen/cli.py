"""`gcmp-data`: generate, merge, preview, inspect and audit referring-expression datasets."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Sequence

from gcmp.config import parse_args_with_overrides
from gcmp.errors import GcmpError, run_cli

def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcmp-data", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    gen = sub.add_parser("generate", help="render scenes and write a dataset folder")
    gen.add_argument("--config", default=None, help="data config YAML (default: the built-in defaults)")
    gen.add_argument("--out", required=True, help="output dataset folder")
    gen.add_argument("--num-scenes", type=int, default=None, help="override num_scenes")
    gen.add_argument("--seed", type=int, default=None, help="override seed")
    gen.add_argument("--workers", type=int, default=1, help="worker processes (each with its own renderer)")
    gen.add_argument("--render-threads", type=int, default=None,
                     help="llvmpipe render threads per worker (LP_NUM_THREADS); default: cores / workers")
    gen.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    gen.add_argument("--num-shards", type=int, default=1, help="split the work into K parts (one per machine)")
    gen.add_argument("--shard-index", type=int, default=0, help="which part this run generates")
    gen.add_argument("--no-progress", action="store_true", help="no progress bar")
    gen.add_argument("overrides", nargs="*", help="config overrides key=value, e.g. scene.max_objects=6")

    merge = sub.add_parser("merge", help="join shard folders into one dataset")
    merge.add_argument("parts", nargs="+", help="shard folders made with --num-shards/--shard-index")
    merge.add_argument("--out", required=True, help="output dataset folder")

    prev = sub.add_parser("preview", help="(re)draw the preview grid of a dataset")
    prev.add_argument("data_dir")
    prev.add_argument("--out", default=None, help="PNG path (default: DATA_DIR/preview.png)")
    prev.add_argument("--num-scenes", type=int, default=12)

    stats = sub.add_parser("stats", help="print counts per split, type and relation")
    stats.add_argument("data_dir")
    stats.add_argument("--json", action="store_true", help="print JSON")

    audit = sub.add_parser("audit", help="check a dataset's files, labels, programs and language (exit 1 on a problem)")
    audit.add_argument("data_dir")
    audit.add_argument("--json", action="store_true", help="print JSON")
    return parser


def _load_config(args):
    from gcmp.config import load_config
    from gcmp.data_gen.config import DataConfig

    overrides = list(args.overrides)
    if args.num_scenes is not None:
        overrides.append(f"num_scenes={args.num_scenes}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    return load_config(DataConfig, args.config, overrides)


def _stats(data_dir: str) -> dict:
    from collections import Counter

    from gcmp.data_gen.reader import available_splits, load_coco
    from gcmp.data_gen.writer import drop_counts, iter_rows

    result = {}
    for split in available_splits(data_dir):
        coco = load_coco(data_dir, split)
        refs = coco["refs"]
        result[split] = {
            "scenes": len(coco["images"]),
            "objects": len(coco["annotations"]),
            "expressions": len(refs),
            "no_target": sum(1 for r in refs if not r["ann_ids"]),
            "multi_target": sum(1 for r in refs if len(r["ann_ids"]) > 1),
            "types": dict(sorted(Counter(r["type"] for r in refs).items())),
            "relations": dict(sorted(Counter(r["relation"] for r in refs).items())),
            **drop_counts(r["meta"] for r in iter_rows(data_dir, split, columns=["meta"])),
        }
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `gcmp-data`."""
    args = parse_args_with_overrides(_parser(), argv)
    if args.command == "generate":
        from gcmp.data_gen.generate import generate

        cfg = _load_config(args)
        if args.render_threads is not None and args.render_threads < 1:
            raise GcmpError(f"--render-threads must be >= 1, got {args.render_threads}")
        threads = args.render_threads or max(1, (os.cpu_count() or 1) // max(1, args.workers))
        stats = generate(cfg, args.out, workers=args.workers, resume=args.resume, num_shards=args.num_shards,
                         shard_index=args.shard_index, render_threads=threads, progress=not args.no_progress)
        if stats is None:
            print(f"shard {args.shard_index} of {args.num_shards} done in {args.out}; join the shards with gcmp-data merge")
        elif stats.get("already_complete"):
            print(f"{args.out} is already complete")
        else:
            total = sum(s["expressions"] for s in stats["splits"].values())
            scenes = sum(s["scenes"] for s in stats["splits"].values())
            print(f"wrote {scenes} scenes, {total} expressions to {args.out}")
    elif args.command == "merge":
        from gcmp.data_gen.generate import merge

        stats = merge(args.parts, args.out)
        scenes = sum(s["scenes"] for s in stats["splits"].values())
        print(f"merged {len(args.parts)} shard(s): {scenes} scenes in {args.out}")
    elif args.command == "preview":
        from gcmp.data_gen.preview import write_preview
        from gcmp.data_gen.reader import available_splits

        if not available_splits(args.data_dir):
            raise GcmpError(f"{args.data_dir} has no splits to preview")
        out = write_preview(args.data_dir, args.out or Path(args.data_dir) / "preview.png", args.num_scenes)
        print(f"wrote {out}")
    elif args.command == "stats":
        stats = _stats(args.data_dir)
        if args.json:
            print(json.dumps(stats, indent=2))
        else:
            for split, s in stats.items():
                types = ", ".join(f"{k} {v}" for k, v in s["types"].items())
                print(f"{split:18s} scenes {s['scenes']:6d}  expressions {s['expressions']:7d}  "
                      f"no-target {s['no_target']:5d}  multi-target {s['multi_target']:5d}  [{types}]  "
                      f"dropped: read-back {s['readback_dropped']}, wording {s['wording_dropped']}")
    elif args.command == "audit":
        from gcmp.data_gen.audit import audit

        report = audit(args.data_dir)
        print(json.dumps(report.to_dict(), indent=2) if args.json else report.table())
        return 0 if report.ok else 1
    return 0


def cli() -> None:
    """Console-script wrapper."""
    sys.exit(run_cli(main))


if __name__ == "__main__":
    cli()
