"""Does the paper's path learn at CPU size? configs/train/paper_shape_cpu.yaml on the first N training pairs.

    python bench/paper_shape.py [--pairs 8] [--seeds 0 1 2 3 4] [--set key=value ...]

For each seed: `gcmp-train` with the config (plus `--set` overrides) on the first `--pairs` pairs of a
synthetic dataset (the training tests' fixture: 12 scenes at 48 px), then `gcmp-eval predict --split
train --limit N` (beam search, 3 beams) and `score --limit N`, as tests/train/test_paper_shape.py
does for seed 0. Prints acc@0.5 on those pairs and the last training loss per seed, the number of
seeds reaching acc@0.5 >= 0.75, then one JSON line.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "train" / "paper_shape_cpu.yaml"


def run_seed(data_dir: Path, out: Path, pairs: int, seed: int, overrides: list[str]) -> dict:
    """Train, predict and score one seed; acc@0.5 on the pairs, last loss, training seconds."""
    from gcmp.eval.cli import main as eval_main
    from gcmp.train.cli import main as train_main

    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        train_main(["--config", str(CONFIG), f"data_dir={data_dir}", f"output_dir={out}", f"seed={seed}",
                    f"data.max_train_pairs={pairs}", *overrides])
        seconds = time.perf_counter() - start
        common = ["--data", str(data_dir), "--split", "train", "--limit", str(pairs)]
        eval_main(["predict", "--checkpoint", str(out / "final"), *common, "--out", str(out / "pred.jsonl"),
                   "--device", "cpu"])
        eval_main(["score", "--predictions", str(out / "pred.jsonl"), *common, "--out", str(out / "metrics.json")])
    losses = [json.loads(line)["loss"] for line in (out / "metrics.jsonl").read_text().splitlines() if '"loss"' in line]
    acc = json.loads((out / "metrics.json").read_text())["overall"]["acc@0.5"]
    return {"seed": seed, "acc50": acc, "last_loss": losses[-1], "train_s": seconds}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=8)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--set", nargs="*", default=[], metavar="key=value", help="config overrides")
    args = parser.parse_args(argv)
    from gcmp.data_gen.synthetic import make_synthetic_dataset

    with tempfile.TemporaryDirectory(prefix="gcmp-paper-shape-") as tmp:
        data_dir = make_synthetic_dataset(Path(tmp) / "data", num_scenes=12, seed=0, image_size=48,
                                          splits=("train", "train", "val"))
        runs = [run_seed(data_dir, Path(tmp) / f"seed{s}", args.pairs, s, args.set) for s in args.seeds]
    for r in runs:
        print(f"seed {r['seed']}: acc@0.5 {r['acc50']:.3f}, last loss {r['last_loss']:.3f}, "
              f"training {r['train_s']:.1f} s")
    passed = sum(r["acc50"] >= 0.75 for r in runs)
    print(f"{passed} of {len(runs)} seeds reach acc@0.5 >= 0.75 on the first {args.pairs} pairs "
          f"(overrides: {' '.join(args.set) or 'none'})")
    print(json.dumps({"pairs": args.pairs, "overrides": args.set, "runs": runs, "seeds_passing": passed}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
