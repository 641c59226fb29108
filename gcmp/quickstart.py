"""`gcmp quickstart`: dataset -> tiny GCMP -> evaluation -> ramp_lite -> one report.

Each stage runs the public CLI a user would run (`gcmp-data`, `gcmp-train`,
`gcmp-eval`, `ramp-lite`) in a subprocess, and marks itself done in
`OUT/.stages/<stage>.json` when it finishes, so a second run reuses finished stages
and an interrupted stage resumes (`--resume` for data and training). The last stage
writes `OUT/report.md` and `OUT/report.html`.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from gcmp import __version__
from gcmp.config import load_config, parse_args_with_overrides, save_config, to_dict
from gcmp.errors import GcmpError, run_cli
from gcmp.io import atomic_write_json, atomic_write_text

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs" / "quickstart"
TEST_SPLITS = ("test", "test_l2_combos", "test_l3_objects", "test_l4_templates")
STAGES = ("data", "train", "eval", "ramp", "report")


@dataclass
class QuickstartConfig:
    """Sizes of the quick start (configs/quickstart/*.yaml).

    Args:
        seed: seed of the dataset and the training run.
        data_config: data config YAML (relative paths are from the repository root).
        num_scenes: scenes to generate over all splits.
        data_overrides: `key=value` overrides of the data config (e.g. render.width=128).
        workers: generator worker processes.
        train_config: training config YAML.
        train_overrides: `key=value` overrides of the training config (e.g. max_steps=...).
        eval_limit: expressions per test split the trained model predicts (null = all).
        eval_batch_size: prediction batch size.
        eval_num_beams: beam width of the predictions.
        ramp_episodes: episodes per task, level and instruction variant for each perceptor.
        ablate_episodes: episodes per task and variant for each ablation row.
        ramp_tasks: task names to play (null = the whole suite).
    """

    seed: int = 0
    data_config: str = "configs/data/default.yaml"
    num_scenes: int = 1500
    data_overrides: list[str] = field(default_factory=list)
    workers: int = 2
    train_config: str = "configs/train/tiny_cpu.yaml"
    train_overrides: list[str] = field(default_factory=list)
    eval_limit: int | None = 300
    eval_batch_size: int = 32
    eval_num_beams: int = 1
    ramp_episodes: int = 2
    ablate_episodes: int = 2
    ramp_tasks: list[str] | None = None


def _path(p: str) -> Path:
    path = Path(p)
    return path if path.is_absolute() else REPO / path


class Quickstart:
    """The stages of the quick start over one output folder."""

    def __init__(self, cfg: QuickstartConfig, out: Path, log: Callable[[str], None] = print):
        self.cfg, self.out, self.log = cfg, out, log
        self.data, self.train, self.eval, self.ramp = out / "data", out / "train", out / "eval", out / "ramp"
        self.checkpoint = self.train / "final"

    # -- plumbing --------------------------------------------------------------------

    def _marker(self, stage: str) -> Path:
        return self.out / ".stages" / f"{stage}.json"

    def _run(self, module: str, *args: str) -> None:
        cmd = [sys.executable, "-m", module, *args]
        self.log("$ " + " ".join(["python -m " + module, *args]))
        proc = subprocess.run(cmd)
        if proc.returncode != 0:
            raise GcmpError(f"stage command failed (exit {proc.returncode}): python -m {module} {' '.join(args)}")

    def stage(self, name: str, fn: Callable[[], str]) -> None:
        """Run stage `name` unless its marker says it is done; log its one-line summary."""
        marker = self._marker(name)
        if marker.is_file():
            self.log(f"[{name}] done before: {json.loads(marker.read_text())['summary']}")
            return
        start = time.monotonic()
        summary = fn()
        seconds = time.monotonic() - start
        atomic_write_json(marker, {"summary": summary, "seconds": round(seconds, 1)})
        self.log(f"[{name}] {summary} ({seconds:.0f} s)")

    # -- stages ------------------------------------------------------------------------

    def run_data(self) -> str:
        args = ["generate", "--config", str(_path(self.cfg.data_config)), "--out", str(self.data),
                "--num-scenes", str(self.cfg.num_scenes), "--seed", str(self.cfg.seed),
                "--workers", str(self.cfg.workers), *self.cfg.data_overrides]
        if self.data.exists():
            args.append("--resume")
        self._run("gcmp.data_gen.cli", *args)
        from gcmp.data_gen.reader import available_splits, load_coco

        counts = {s: len(load_coco(self.data, s)["refs"]) for s in available_splits(self.data)}
        return f"{self.cfg.num_scenes} scenes, {sum(counts.values())} expressions in {len(counts)} splits"

    def run_train(self) -> str:
        args = ["--config", str(_path(self.cfg.train_config)), f"data_dir={self.data}",
                f"output_dir={self.train}", f"seed={self.cfg.seed}", *self.cfg.train_overrides]
        if self.train.exists():  # an interrupted stage: continue that run (from step 0 without a checkpoint)
            args.append("--resume")
        self._run("gcmp.train", *args)
        last = _last_metrics(self.train / "metrics.jsonl")
        return f"{last.get('step', '?')} steps, final loss {last.get('loss', float('nan')):.3f}"

    def run_eval(self) -> str:
        self.eval.mkdir(parents=True, exist_ok=True)
        splits = [s for s in TEST_SPLITS if (self.data / "annotations" / f"{s}.json").is_file()]
        perceptors = {"gcmp": [], "name-only": [], "random-object": []}
        for split in splits:
            path = self.eval / f"gcmp-{split}.jsonl"
            args = ["predict", "--checkpoint", str(self.checkpoint), "--data", str(self.data), "--split", split,
                    "--out", str(path), "--batch-size", str(self.cfg.eval_batch_size),
                    "--num-beams", str(self.cfg.eval_num_beams), "--device", "cpu"]
            if self.cfg.eval_limit:
                args += ["--limit", str(self.cfg.eval_limit)]
            self._run("gcmp.eval.cli", *args)
            perceptors["gcmp"].append(path)
            for kind in ("name-only", "random-object"):
                path = self.eval / f"{kind}-{split}.jsonl"
                self._run("gcmp.eval.cli", "baseline", "--kind", kind, "--data", str(self.data), "--split", split,
                          "--out", str(path), "--seed", str(self.cfg.seed))
                perceptors[kind].append(path)
        metrics = []
        for name, paths in perceptors.items():
            merged = self.eval / f"{name}.jsonl"
            atomic_write_text(merged, "".join(p.read_text() for p in paths))
            out = self.eval / f"{name}-metrics.json"
            # Every perceptor is scored on the expressions the model answered (`--limit`).
            limit = ["--limit", str(self.cfg.eval_limit)] if self.cfg.eval_limit else []
            self._run("gcmp.eval.cli", "score", "--predictions", str(merged), "--data", str(self.data),
                      "--split", *splits, "--out", str(out), *limit)
            metrics.append(out)
        self._run("gcmp.eval.cli", "report", "--metrics", *map(str, metrics), "--names", *perceptors,
                  "--out", str(self.eval / "report"), "--data", str(self.data), "--split", "test",
                  "--predictions", *(str(self.eval / f"{n}-test.jsonl") for n in perceptors))
        scores = json.loads((self.eval / "gcmp-metrics.json").read_text())
        group = scores.get("by_group", {})
        return ("GCMP mAP@0.5 simple {:.1f} / complex {:.1f}".format(
            100 * (group.get("simple", {}).get("mAP@0.5") or 0), 100 * (group.get("complex", {}).get("mAP@0.5") or 0)))

    def run_ramp(self) -> str:
        results = {}
        only = ["--only", ",".join(self.cfg.ramp_tasks)] if self.cfg.ramp_tasks else []
        for perceptor in ("oracle", "name-only", f"gcmp:{self.checkpoint}"):
            name = perceptor.split(":")[0]
            out = self.ramp / name
            self._run("ramp_lite.cli", "run", "--perceptor", perceptor, "--generator", "template",
                      "--episodes", str(self.cfg.ramp_episodes), "--seed", str(self.cfg.seed), "--out", str(out),
                      *only)
            results[name] = json.loads((out / "results.json").read_text())["summary"]
            if name != "oracle":  # perception alone on the programs' queries (the oracle answers its own)
                self._run("ramp_lite.cli", "perceive", "--perceptor", perceptor, "--episodes",
                          str(self.cfg.ramp_episodes), "--seed", str(self.cfg.seed), "--out",
                          str(self.ramp / "perceive" / name), *only)
        self._run("ramp_lite.cli", "ablate", "--episodes", str(self.cfg.ablate_episodes), "--out",
                  str(self.ramp / "ablate"), *only)
        return "average success " + ", ".join(
            f"{n} {100 * s['plain']['average']:.0f}%" for n, s in results.items() if "plain" in s)

    def run_report(self) -> str:
        from gcmp.report import write_quickstart_report

        path = write_quickstart_report(self)
        return f"wrote {path} and {path.with_suffix('.md')}"

    def run_all(self) -> None:
        """Every stage in order, skipping finished ones."""
        self.out.mkdir(parents=True, exist_ok=True)
        save_config(self.cfg, self.out / "quickstart.yaml")
        for name in STAGES:
            self.stage(name, getattr(self, f"run_{name}"))


def _last_metrics(path: Path) -> dict:
    """The last training-loss record of a metrics.jsonl."""
    last: dict = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            rec = json.loads(line)
            if "loss" in rec:
                last = rec
    return last


def versions() -> dict[str, str]:
    """Versions of the code and the libraries that produced a result."""
    import importlib.metadata as md

    out = {"gcmp": __version__, "python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("torch", "transformers", "timm", "peft", "accelerate", "datasets", "mujoco", "pycocotools"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcmp", description="gcmp: the main job and project-wide commands.")
    sub = parser.add_subparsers(dest="command", required=True)
    qs = sub.add_parser("quickstart", help="dataset -> tiny GCMP -> evaluation -> ramp_lite -> report")
    qs.add_argument("--out", default="runs/quickstart", help="output folder (default runs/quickstart)")
    qs.add_argument("--config", default=None, help="quick start config YAML (default configs/quickstart/default.yaml)")
    qs.add_argument("--smoke", action="store_true", help="a few dozen scenes and training steps (for tests)")
    qs.add_argument("--fresh", action="store_true", help="delete OUT first instead of reusing finished stages")
    qs.add_argument("overrides", nargs="*", metavar="key=value", help="quick start config overrides")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `gcmp`."""
    args = parse_args_with_overrides(build_parser(), argv)
    config = args.config or CONFIGS / ("smoke.yaml" if args.smoke else "default.yaml")
    cfg = load_config(QuickstartConfig, config, args.overrides)
    out = Path(args.out)
    if args.fresh and out.exists():
        shutil.rmtree(out)
    if out.exists() and (out / "quickstart.yaml").is_file():
        import yaml

        previous = yaml.safe_load((out / "quickstart.yaml").read_text())
        if previous != to_dict(cfg):
            raise GcmpError(f"{out} was made with another quick start config; use --fresh or another --out")
    Quickstart(cfg, out).run_all()
    print(f"report: {out / 'report.html'}")
    return 0


def cli() -> None:
    """Console-script wrapper."""
    sys.exit(run_cli(main))


if __name__ == "__main__":
    cli()
