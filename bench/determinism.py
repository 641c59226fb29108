"""Measure: are CPU training runs bit-reproducible, and what changes their bits?

Trains `configs/train/tiny_cpu.yaml` with `gcmp-train` (each run its own process) on DATA:

- A and B: the same config and seed, torch's default thread count;
- C: the same, with another number of threads (1, or 2 where the default is 1);
- D: the same as A, SIGKILLed once its checkpoint at half the steps exists, then `--resume`d;

and prints the largest weight difference of B, C and D against A (0 = bit-identical), then
the same comparison for single ops on fixed inputs, run with 1 and 2 threads (which of them
split their sums by thread), and how many distinct answers 2-thread ops give in 20 calls on
the same input (an op that adds in the order its threads arrive gives several). Ends with
one JSON line. 20 steps hid a race that showed from step 21 on the quick start's data
(docs/model.md): take 60 or more.

    python bench/determinism.py --data DATA [--steps 60] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "train" / "tiny_cpu.yaml"


def _train(data: Path, out: Path, steps: int, *extra: str, kill_at: int | None = None) -> None:
    cmd = [sys.executable, "-m", "gcmp.train", "--config", str(TINY), f"data_dir={data}", f"output_dir={out}",
           f"max_steps={steps}", f"checkpoint_every={steps // 2}", "eval.val_samples=0", *extra]
    fresh = cmd + ["--overwrite"]  # a measurement is a fresh run, also in an --out used before
    if kill_at is None:
        subprocess.run(fresh, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return
    proc = subprocess.Popen(fresh, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not (out / "checkpoints" / f"step-{kill_at}").exists() and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    subprocess.run(cmd + ["--resume"], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _max_diff(a: Path, b: Path) -> float:
    from safetensors.torch import load_file

    worst = 0.0
    for f in sorted(a.glob("*.safetensors")):
        x, y = load_file(f), load_file(b / f.name)
        for key in x:
            worst = max(worst, (x[key].double() - y[key].double()).abs().max().item())
    return worst


def _ops(threads: int) -> dict:
    import torch
    import torch.nn.functional as F

    torch.set_num_threads(threads)
    torch.manual_seed(0)  # the modules' initial weights
    g = torch.Generator().manual_seed(0)
    out = {"matmul 64x20000 @ 20000x64": torch.randn(64, 20000, generator=g) @ torch.randn(20000, 64, generator=g)}
    x = torch.randn(8192, 96, generator=g)
    w = torch.randn(128, 96, generator=g, requires_grad=True)
    F.linear(x, w).sum().backward()
    out["linear weight grad"] = w.grad
    norm, xl = torch.nn.LayerNorm(96), torch.randn(4096, 96, generator=g)
    norm(xl).pow(2).sum().backward()
    out["LayerNorm weight grad"] = norm.weight.grad
    conv = torch.nn.Conv2d(3, 96, 16, 16)
    conv(torch.randn(32, 3, 128, 128, generator=g)).pow(2).sum().backward()
    out["conv weight grad"] = conv.weight.grad
    out["sum over 100000 rows"] = torch.randn(100000, 96, generator=g).sum(0)
    emb = torch.nn.Embedding(500, 64)
    emb(torch.randint(0, 500, (4096,), generator=g)).pow(2).sum().backward()
    out["embedding grad"] = emb.weight.grad
    logits = torch.randn(2048, 700, generator=g, requires_grad=True)
    F.cross_entropy(logits, torch.randint(0, 700, (2048,), generator=g)).backward()
    out["cross-entropy grad"] = logits.grad
    return {k: v.detach().clone() for k, v in out.items()}


def _repeats(calls: int = 20) -> dict:
    """Distinct answers of 2-thread ops over `calls` calls on one input (1 = reproducible)."""
    import torch

    torch.set_num_threads(2)
    g = torch.Generator().manual_seed(0)
    features, upstream = torch.randn(1, 64, 96, generator=g), torch.randn(16, 64, 96, generator=g)
    index = torch.zeros(16, dtype=torch.long)  # 16 prompts about one image, as in a batch

    def grad(pick) -> bytes:
        leaf = features.clone().requires_grad_()
        pick(leaf).backward(upstream)
        return leaf.grad.numpy().tobytes()

    ops = {"features[index] backward": lambda x: x[index],  # accumulating index_put_: atomic adds
           "index_select backward": lambda x: x.index_select(0, index)}  # what GCMP uses
    return {name: len({grad(pick) for _ in range(calls)}) for name, pick in ops.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (gcmp-data generate)")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--out", type=Path, default=None, help="where the runs go (default: a temporary folder)")
    args = parser.parse_args()

    import torch

    default = torch.get_num_threads()
    other = 1 if default > 1 else 2
    with tempfile.TemporaryDirectory(prefix="gcmp-determinism-") as tmp:
        work = args.out or Path(tmp)
        runs = {name: work / name for name in ("A", "B", "C", "D")}
        _train(args.data, runs["A"], args.steps)
        _train(args.data, runs["B"], args.steps)
        _train(args.data, runs["C"], args.steps, f"num_threads={other}")
        _train(args.data, runs["D"], args.steps, kill_at=args.steps // 2)
        diffs = {
            "same_seed": _max_diff(runs["A"] / "final", runs["B"] / "final"),
            f"threads_{default}_vs_{other}": _max_diff(runs["A"] / "final", runs["C"] / "final"),
            "killed_and_resumed": _max_diff(runs["A"] / "final", runs["D"] / "final"),
        }
    one, two = _ops(1), _ops(2)
    ops = {k: (one[k].double() - two[k].double()).abs().max().item() for k in one}
    repeats = _repeats()
    print(f"tiny_cpu, {args.steps} steps, default {default} threads: largest weight difference vs run A")
    for name, value in diffs.items():
        print(f"  {name:28s} {value:.3g}")
    print("single ops, 1 vs 2 threads: largest difference")
    for name, value in ops.items():
        print(f"  {name:28s} {value:.3g}")
    print("2-thread ops, distinct answers in 20 calls on one input")
    for name, value in repeats.items():
        print(f"  {name:28s} {value}")
    print(json.dumps({"bench": "determinism", "steps": args.steps, "default_threads": default,
                      "weights_max_diff": diffs, "ops_1_vs_2_threads_max_diff": ops,
                      "ops_2_threads_distinct_answers": repeats}))


if __name__ == "__main__":
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    main()
