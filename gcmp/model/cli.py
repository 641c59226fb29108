"""`gcmp-model`: model tools.

    gcmp-model audit-tokenizer --tokenizer PATH_OR_NAME --data DATA_DIR [--split train] [--limit 2000]

prints tokens per box/point, the `<unk>` rate and round-trip errors of a tokenizer
on a dataset's expressions and their box/point target texts, as one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from gcmp.errors import run_cli


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcmp-model", description="GCMP model tools.")
    sub = parser.add_subparsers(dest="command", required=True)
    audit = sub.add_parser("audit-tokenizer", help="tokens per box, <unk> rate and round-trip errors")
    audit.add_argument("--tokenizer", required=True, help="tokenizer folder or hub name")
    audit.add_argument("--data", required=True, help="dataset folder")
    audit.add_argument("--split", default="train")
    audit.add_argument("--limit", type=int, default=2000, help="at most this many expressions")
    return parser


def audit_command(tokenizer_path: str, data_dir: str, split: str, limit: int) -> dict:
    """The audit report of `tokenizer_path` on `split` of `data_dir`."""
    from gcmp.data_gen.reader import iter_refs
    from gcmp.model.box_codec import BoxCodec
    from gcmp.model.tokenizer import audit_tokenizer, load_tokenizer

    tokenizer = load_tokenizer(tokenizer_path)
    texts, targets = [], []
    for ref in iter_refs(data_dir, split):
        if len(texts) >= limit:
            break
        texts.append(ref.text)
        targets.append(("box", BoxCodec.encode(ref.target_boxes, ref.width, ref.height, "box")))
        targets.append(("point", BoxCodec.encode(ref.target_points, ref.width, ref.height, "point")))
    report = audit_tokenizer(tokenizer, texts, targets)
    return {"tokenizer": str(tokenizer_path), "data": str(data_dir), "split": split, **report}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "audit-tokenizer":
        print(json.dumps(audit_command(args.tokenizer, args.data, args.split, args.limit)))
    return 0


def cli() -> None:
    """Console-script entry point."""
    sys.exit(run_cli(main))
