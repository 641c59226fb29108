"""`gcmp-train` / `python -m gcmp.train` / `accelerate launch -m gcmp.train`.

    gcmp-train --config configs/train/tiny_cpu.yaml data_dir=DATA output_dir=runs/tiny max_steps=200
    gcmp-train --config ... output_dir=runs/tiny --resume      # continue from the latest checkpoint
    gcmp-train --config ... output_dir=runs/tiny --overwrite   # delete the run there and start again

A fresh run refuses a non-empty output_dir; a resume refuses a config that differs from the
run's config.yaml except in the keys of `gcmp.train.config.SAFE_ON_RESUME`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Sequence

from gcmp.config import load_config, parse_args_with_overrides
from gcmp.errors import run_cli
from gcmp.train.config import TrainConfig


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcmp-train", description="Train a GCMP perceptor.")
    parser.add_argument("--config", help="training config YAML (configs/train/*.yaml); defaults otherwise")
    parser.add_argument("--resume", action="store_true", help="continue from OUTPUT_DIR/checkpoints/step-N (latest)")
    parser.add_argument("--overwrite", action="store_true", help="delete a run already in OUTPUT_DIR and start again")
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides, e.g. max_steps=100")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse arguments, load the config and train; prints a JSON summary line."""
    args = parse_args_with_overrides(build_parser(), argv)
    cfg = load_config(TrainConfig, args.config, args.overrides)
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    from gcmp.train.loop import train  # heavy imports after the config is known to be valid

    summary = train(cfg, resume=args.resume, overwrite=args.overwrite)
    if int(os.environ.get("RANK", "0")) == 0:
        print(json.dumps(summary))
    return 0


def cli() -> None:
    """Console-script entry point."""
    sys.exit(run_cli(main))
