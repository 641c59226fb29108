"""`gcmp quickstart`: dataset -> tiny GCMP -> evaluation -> ramp_lite -> one report.

Each stage runs the public CLI a user would run (`gcmp-data`, `gcmp-train`,
`gcmp-eval`, `ramp-lite`) in a subprocess, and marks itself done in
`OUT/.stages/<stage>.json` when it finishes (summary, wall and CPU seconds, the exact
commands), so a second run reuses finished stages and an interrupted stage resumes
(`--resume` for data and training). The last stage writes `OUT/report.md` and
`OUT/report.html`.

The terminal shows `[k/n] stage: what it does, about T`, each command in short, the
sub-commands' progress bars (their stderr) and a closing summary table; the
sub-commands' standard output goes to `OUT/logs/<stage>.log`, and their library banners
and download bars are switched off (`QUIET_ENV`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from gcmp import __version__
from gcmp.config import config_error, deep_merge, load_config, parse_args_with_overrides, parse_overrides, read_yaml, save_config, to_dict
from gcmp.errors import GcmpError, run_cli
from gcmp.io import atomic_write_json, atomic_write_text
from gcmp.report import TRAINED_NAME_ONLY, duration, plural

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs" / "quickstart"
TEST_SPLITS = ("test", "test_l2_combos", "test_l3_objects", "test_l4_templates", "test_suite")
STAGES = ("data", "train", "eval", "ramp", "report")
SCRIPTS = {"gcmp.data_gen.cli": "gcmp-data", "gcmp.train": "gcmp-train", "gcmp.eval.cli": "gcmp-eval",
           "ramp_lite.cli": "ramp-lite"}
# Sub-commands run with these unless the user's environment sets them: no "Loading weights"
# or download bars (transformers, datasets and the hub share this switch), no advisory
# warnings, no wandb banner. The sub-commands' own progress bars stay.
QUIET_ENV = {"HF_HUB_DISABLE_PROGRESS_BARS": "1", "TRANSFORMERS_VERBOSITY": "error",
             "TRANSFORMERS_NO_ADVISORY_WARNINGS": "1", "WANDB_SILENT": "true", "TOKENIZERS_PARALLELISM": "false"}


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
        predict_overrides: `model.key=value` settings of the trained model for evaluation and the
            planner, not for training (`gcmp.model.settings`): the train stage then writes
            `train/predict`, `train/final` with these in its config.json, and the later stages
            use it. For settings that change no weights (`model.pointer.crop_fact_match=true`).
        eval_limit: expressions per test split the trained model predicts (null = all).
        eval_batch_size: prediction batch size.
        eval_num_beams: beam width of the predictions.
        ramp_episodes: episodes per task, level and instruction variant for each perceptor.
        ablate_episodes: episodes per task and variant for each ablation row.
        ramp_tasks: task names to play (null = the whole suite).
        threads: CPU threads of each sub-command (`OMP_NUM_THREADS`; null = the libraries'
            default, every core). The smoke run's tiny batches gain nothing from a second thread
            but its start-up and spin-waiting.
        smoke: a pipeline check (`--smoke`): the report says its figures mean nothing.
    """

    seed: int = 0
    data_config: str = "configs/data/mix.yaml"
    num_scenes: int = 1500
    data_overrides: list[str] = field(default_factory=list)
    workers: int = 2
    train_config: str = "configs/train/tiny_cpu.yaml"
    train_overrides: list[str] = field(default_factory=list)
    predict_overrides: list[str] = field(default_factory=list)
    eval_limit: int | None = 300
    eval_batch_size: int = 32
    eval_num_beams: int = 1
    ramp_episodes: int = 2
    ablate_episodes: int = 2
    ramp_tasks: list[str] | None = None
    threads: int | None = None
    smoke: bool = False

    def validate(self) -> None:
        """Called by the config loader."""
        if self.threads is not None and self.threads < 1:
            raise config_error("threads", f"must be >= 1 or null, got {self.threads}")
        if self.predict_overrides:
            from gcmp.model.settings import with_settings

            bad = [s for s in self.predict_overrides if not s.startswith("model.")]
            if bad:
                raise config_error("predict_overrides", f"settings of the model config, model.KEY=VALUE: {bad[0]!r}")
            try:  # on the training config's model section, as the trained checkpoint will have it
                with_settings(_train_config(self).get("model") or {}, self.predict_overrides)
            except GcmpError as exc:
                raise config_error("predict_overrides", str(exc)) from None


@dataclass
class Timing:
    """Seconds of work on the 2-core development machine, for the stage estimates
    (configs/quickstart/timing.yaml; how they were measured is written there).

    Args:
        command: start-up of one sub-command (interpreter and library imports).
        ramp_command: start-up of one `ramp-lite` command (also SentenceBERT and the simulator).
        scene: one scene with its expressions, per generator worker.
        train_fixed: a training run's own start-up, validation and checkpoints.
        train_step: one optimizer step of the training config.
        crop_step: what `model.pointer.crops` adds to one step (cutting and embedding the crops).
        crop_pretrain_step: one step of `crop_pretrain` (the crops' classes trained first).
        expression: one expression predicted by the trained model, then scored.
        episode: one ramp-lite episode (plan, simulate, check) of `run`.
        perceive_episode: one episode of `ramp-lite perceive` (plan, one frame).
        ablate_episode: one task-variant-episode of `ramp-lite ablate` (all its rows).
        report: the report stage.
    """

    command: float
    ramp_command: float
    scene: float
    train_fixed: float
    train_step: float
    crop_step: float
    crop_pretrain_step: float
    expression: float
    episode: float
    perceive_episode: float
    ablate_episode: float
    report: float


def _train_config(cfg: QuickstartConfig) -> dict:
    """The quick start's training config as a dict: its file with `train_overrides` merged in."""
    return deep_merge(read_yaml(_path(cfg.train_config)), parse_overrides(cfg.train_overrides))


def train_steps(cfg: QuickstartConfig) -> int | None:
    """Optimizer steps of the quick start's training run (its config's `max_steps`)."""
    return _train_config(cfg).get("max_steps")


def train_seconds(cfg: QuickstartConfig, t: Timing) -> float | None:
    """Estimated seconds of the training stage (None without `max_steps`): the steps, with what the
    crops add to each, and the crop pretraining steps."""
    data = _train_config(cfg)
    steps = data.get("max_steps")
    if not steps:
        return None
    crops = bool(((data.get("model") or {}).get("pointer") or {}).get("crops"))
    pretrain = int((data.get("crop_pretrain") or {}).get("steps") or 0) if crops else 0
    return (t.command + t.train_fixed + (t.train_step + (t.crop_step if crops else 0.0)) * steps
            + t.crop_pretrain_step * pretrain)


def suite_tasks(cfg: QuickstartConfig) -> list[str]:
    """The ramp_lite tasks the quick start plays."""
    return list(cfg.ramp_tasks or read_yaml(REPO / "configs" / "ramp" / "tasks.yaml")["tasks"])


def suite_task_levels(cfg: QuickstartConfig) -> int:
    """How many (task, level) pairs `ramp-lite run` plays (every level of the suite; a suite without
    levels plays each task once)."""
    suite = read_yaml(REPO / "configs" / "ramp" / "tasks.yaml")
    tasks = set(suite_tasks(cfg))
    levels = suite.get("levels") or {}
    if not levels:
        return len(tasks)
    return sum(len(tasks & set(spec["tasks"])) for spec in levels.values())


def approx(seconds: float) -> str:
    """A rounded duration for estimates: `20 s`, `3 min`, `1 h 05 min`."""
    if seconds < 90:
        return f"{max(10, round(seconds, -1)):.0f} s"
    if seconds < 3600:
        return f"{round(seconds / 60)} min"
    return f"{int(seconds // 3600)} h {round(seconds % 3600 / 60):02d} min"


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished sub-processes."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _path(p: str) -> Path:
    path = Path(p)
    return path if path.is_absolute() else REPO / path


class Quickstart:
    """The stages of the quick start over one output folder."""

    def __init__(self, cfg: QuickstartConfig, out: Path, log: Callable[[str], None] | None = None,
                 timing: Timing | None = None):
        self.cfg, self.out = cfg, out
        self.log = log or (lambda line: print(line, flush=True))  # flushed: sub-commands write to the same terminal
        self.timing = timing or load_config(Timing, CONFIGS / "timing.yaml")
        self.data, self.train, self.eval, self.ramp = out / "data", out / "train", out / "eval", out / "ramp"
        self.final = self.train / "final"
        # what evaluation and the planner use: the trained model, with `predict_overrides` if any
        self.checkpoint = self.train / "predict" if cfg.predict_overrides else self.final
        self._stage: str | None = None
        self._commands: list[str] = []

    # -- plumbing --------------------------------------------------------------------

    def _marker_path(self, stage: str) -> Path:
        return self.out / ".stages" / f"{stage}.json"

    def marker(self, stage: str) -> dict | None:
        """What a finished stage recorded (summary, seconds, cpu_seconds, commands), or None."""
        path = self._marker_path(stage)
        return json.loads(path.read_text()) if path.is_file() else None

    def _short(self, text: str) -> str:
        """A command argument with the output folder and the repository left out of its paths."""
        for root in (self.out, REPO):
            text = text.replace(f"{root}{os.sep}", "")
        return text

    def _run(self, module: str, *args: str) -> None:
        cmd = [sys.executable, "-m", module, *args]
        full = " ".join(["python -m " + module, *args])
        self._commands.append(full)
        self.log("  $ " + " ".join([SCRIPTS.get(module, "python -m " + module), *map(self._short, args)]))
        log = self.out / "logs" / f"{self._stage or 'commands'}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        env = {**QUIET_ENV, **os.environ}
        if module != "gcmp.train":  # only training logs to wandb; transformers prints a banner on import
            env.pop("WANDB_MODE", None)  # when WANDB_MODE=offline
        if self.cfg.threads:
            env["OMP_NUM_THREADS"] = str(self.cfg.threads)
        with log.open("a") as fh:
            fh.write(f"$ {full}\n")
            fh.flush()
            start, cpu = time.monotonic(), _cpu_seconds()
            proc = None
            try:  # its own process group, so that stopping the quick start stops the command and its workers
                proc = subprocess.Popen(cmd, stdout=fh, stdin=subprocess.DEVNULL, env=env, start_new_session=True)
                proc.wait()
            except BaseException:  # Ctrl-C, or SIGTERM / SIGHUP (`main` turns them into KeyboardInterrupt)
                if proc is not None:
                    self.log(f"  stopping {SCRIPTS.get(module, module)} ...")
                    stop_group(proc)
                    fh.write(f"# stopped after {time.monotonic() - start:.1f} s\n")
                    self.log(f"  stopped {SCRIPTS.get(module, module)}; the stage resumes on the next run")
                raise
            fh.write(f"# exit {proc.returncode}: {time.monotonic() - start:.1f} s, {_cpu_seconds() - cpu:.1f} CPU-s\n")
        if proc.returncode != 0:
            raise GcmpError(f"stage command failed (exit {proc.returncode}): {full} (its output: {log})")

    def plan(self) -> dict[str, tuple[str, float | None]]:
        """Per stage: what it does, and its estimated seconds on the 2-core development machine."""
        cfg, t = self.cfg, self.timing
        steps = train_steps(cfg)
        splits, tasks = len(TEST_SPLITS), len(suite_tasks(cfg))
        episodes = suite_task_levels(cfg) * 2 * cfg.ramp_episodes  # every level, both instruction variants
        perceived = tasks * cfg.ramp_episodes  # `perceive`: L1 episodes, both variants planned on one frame
        expressions = splits * (cfg.eval_limit or 1000)
        return {
            "data": (f"render {plural(cfg.num_scenes, 'scene')} and their referring expressions (gcmp-data)",
                     t.command + t.scene * cfg.num_scenes / max(1, min(cfg.workers, os.cpu_count() or 1))),
            "train": (f"train the tiny GCMP for {plural(steps, 'step')} on the CPU (gcmp-train)"
                      if steps else "train the tiny GCMP on the CPU (gcmp-train)",
                      train_seconds(cfg, t)),
            "eval": (f"GCMP and 3 baselines on {plural(splits, 'test split')}: predict, score, report (gcmp-eval)",
                     (4 * splits + 5) * t.command + t.expression * expressions),  # predict + 3 baselines per split
            "ramp": (f"{plural(tasks, 'task')} × 2 instruction variants × {plural(cfg.ramp_episodes, 'episode')} "
                     "with the oracle, both name-only and the GCMP perceptors; perception alone; ablations (ramp-lite)",
                     7 * t.ramp_command + 4 * t.episode * episodes + 2 * t.perceive_episode * perceived
                     + t.ablate_episode * tasks * 2 * cfg.ablate_episodes),
            "report": ("write report.md and report.html", t.report),
        }

    def stage(self, name: str, fn: Callable[[], str]) -> dict:
        """Run stage `name` and mark it done; returns its marker."""
        self._stage, self._commands = name, []
        start, cpu = time.monotonic(), _cpu_seconds()
        summary = fn()
        marker = {"summary": summary, "seconds": round(time.monotonic() - start, 1),
                  "cpu_seconds": round(_cpu_seconds() - cpu, 1), "commands": self._commands}
        atomic_write_json(self._marker_path(name), marker)
        return marker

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
        return (f"{plural(self.cfg.num_scenes, 'scene')}, {plural(sum(counts.values()), 'expression')} "
                f"in {len(counts)} splits")

    def run_train(self) -> str:
        args = ["--config", str(_path(self.cfg.train_config)), f"data_dir={self.data}",
                f"output_dir={self.train}", f"seed={self.cfg.seed}", *self.cfg.train_overrides]
        if self.train.exists():  # an interrupted stage: continue that run (from step 0 without a checkpoint)
            args.append("--resume")
        self._run("gcmp.train", *args)
        if self.cfg.predict_overrides:
            from gcmp.model.settings import copy_with_settings

            copy_with_settings(self.final, self.checkpoint, self.cfg.predict_overrides)
        last = _last_metrics(self.train / "metrics.jsonl")
        return f"{last.get('step', '?')} steps, final loss {last.get('loss', float('nan')):.3f}" + (
            f"; predicting with {', '.join(self.cfg.predict_overrides)}" if self.cfg.predict_overrides else "")

    def run_eval(self) -> str:
        self.eval.mkdir(parents=True, exist_ok=True)
        splits = [s for s in TEST_SPLITS if (self.data / "annotations" / f"{s}.json").is_file()]
        perceptors = {"gcmp": [], "name-only": [], TRAINED_NAME_ONLY: [], "random-object": []}
        known = {TRAINED_NAME_ONLY: ["--kind", "name-only", "--known-from", str(self.data)]}
        for split in splits:
            path = self.eval / f"gcmp-{split}.jsonl"
            args = ["predict", "--checkpoint", str(self.checkpoint), "--data", str(self.data), "--split", split,
                    "--out", str(path), "--batch-size", str(self.cfg.eval_batch_size),
                    "--num-beams", str(self.cfg.eval_num_beams), "--device", "cpu"]
            if self.cfg.eval_limit:
                args += ["--limit", str(self.cfg.eval_limit)]
            self._run("gcmp.eval.cli", *args)
            perceptors["gcmp"].append(path)
            for kind in ("name-only", TRAINED_NAME_ONLY, "random-object"):
                path = self.eval / f"{kind}-{split}.jsonl"
                self._run("gcmp.eval.cli", "baseline", *known.get(kind, ["--kind", kind]), "--data", str(self.data),
                          "--split", split, "--out", str(path), "--seed", str(self.cfg.seed))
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
        for name, perceptor in (("oracle", "oracle"), ("name-only", "name-only"),
                                (TRAINED_NAME_ONLY, f"name-only:{self.data}"), ("gcmp", f"gcmp:{self.checkpoint}")):
            out = self.ramp / name
            self._run("ramp_lite.cli", "run", "--perceptor", perceptor, "--generator", "template",
                      "--episodes", str(self.cfg.ramp_episodes), "--seed", str(self.cfg.seed), "--out", str(out),
                      *only)
            results[name] = json.loads((out / "results.json").read_text())["summary"]
            # perception alone on the programs' queries: the oracle answers its own, and `perceive`'s
            # level-L1 queries name no object the mix holds out of training (configs/data/mix.yaml holds
            # out only what the suite shows at L3), so both name-only answer them alike
            if name in ("name-only", "gcmp"):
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
        return f"wrote {path.name} and {path.with_suffix('.md').name}"

    def run_all(self) -> None:
        """Every stage in order, skipping finished ones, with a stage line, estimates and a summary."""
        self.out.mkdir(parents=True, exist_ok=True)
        save_config(self.cfg, self.out / "quickstart.yaml")
        plan = self.plan()
        todo = [n for n in STAGES if self.marker(n) is None]
        left = sum(plan[n][1] or 0 for n in todo)
        self.log(f"gcmp quickstart -> {self.out}: {plural(len(todo), 'stage')} to run"
                 + (f", about {approx(left)} on 2 cores" if todo else ""))
        spent = expected = 0.0  # of the stages run so far: how fast this machine is against the estimates
        for k, name in enumerate(STAGES, 1):
            what, estimate = plan[name]
            head = f"[{k}/{len(STAGES)}] {name}:"
            done = self.marker(name)
            if done is not None:
                self.log(f"{head} done before: {done['summary']}")
                continue
            pace = spent / expected if expected else 1.0
            self.log(f"{head} {what}, about {approx(estimate * pace)}" if estimate else f"{head} {what}")
            marker = self.stage(name, getattr(self, f"run_{name}"))
            todo.remove(name)
            if estimate:
                spent, expected = spent + marker["seconds"], expected + estimate
            left = sum(plan[n][1] or 0 for n in todo) * (spent / expected if expected else 1.0)
            self.log(f"  done in {duration(marker['seconds'])}: {marker['summary']}"
                     + (f"; about {approx(left)} left" if todo else ""))
        self.log(self.summary_table())

    def summary_table(self) -> str:
        """The closing table: per stage its time, CPU-seconds and result, and the totals."""
        rows = [("stage", "time", "CPU-s", "result")]
        markers = {n: self.marker(n) for n in STAGES if self.marker(n) is not None}
        cpu = [m["cpu_seconds"] for m in markers.values() if m.get("cpu_seconds") is not None]
        for name, m in markers.items():
            rows.append((name, duration(m["seconds"]), f"{m['cpu_seconds']:.0f}" if "cpu_seconds" in m else "-",
                         m["summary"]))
        rows.append(("total", duration(sum(m["seconds"] for m in markers.values())),
                     f"{sum(cpu):.0f}" if len(cpu) == len(markers) else "-", ""))
        widths = [max(len(r[c]) for r in rows) for c in range(4)]
        lines = ["", "Summary"]
        for i, r in enumerate(rows):
            lines.append("  ".join([r[0].ljust(widths[0]), r[1].rjust(widths[1]), r[2].rjust(widths[2]), r[3]]).rstrip())
            if i == 0 or i == len(rows) - 2:
                lines.append("  ".join("-" * w for w in widths))
        lines += ["", f"report: {self.out / 'report.html'} (Markdown: report.md; commands' output: logs/)"]
        return "\n".join(lines)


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
    qs.add_argument("--smoke", action="store_true", help="a few dozen scenes and training steps: checks every stage")
    qs.add_argument("--fresh", action="store_true", help="delete OUT first instead of reusing finished stages")
    qs.add_argument("overrides", nargs="*", metavar="key=value", help="quick start config overrides")
    return parser


def stop_group(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """Stop a sub-command started in its own session and every process of its group: SIGINT, as a
    terminal's Ctrl-C would send (the commands stop cleanly on KeyboardInterrupt), then, once the
    group is gone or after `grace` seconds, SIGKILL to whatever of it is left, also when a second
    interrupt cuts the wait short."""
    try:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        deadline = time.monotonic() + grace
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=grace)
        while time.monotonic() < deadline and _group_alive(proc.pid):  # its workers, once the leader is gone
            time.sleep(0.05)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


# `kill`, a closed terminal: stop as Ctrl-C does. SIGINT is caught too, even where the shell started
# the quick start with it ignored (a background job of a script): a stage command inherits an
# ignored SIGINT and would not stop on the SIGINT `stop_group` sends it, only on the SIGKILL after.
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


def _terminated(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `gcmp`. SIGTERM and SIGHUP stop it as Ctrl-C does (and Ctrl-C does even where
    it was started with SIGINT ignored): the running command and its workers are stopped, finished
    stages stay, and the next run resumes."""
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
    handled = [getattr(signal, n) for n in STOP_SIGNALS if hasattr(signal, n)]
    if threading.current_thread() is not threading.main_thread():
        handled = []  # signal handlers can only be set from the main thread
    saved = {sig: signal.signal(sig, _terminated) for sig in handled}
    try:
        Quickstart(cfg, out).run_all()
    finally:
        for sig, handler in saved.items():
            if handler is not None:  # None: set outside Python, nothing to restore
                signal.signal(sig, handler)
    return 0


def cli() -> None:
    """Console-script wrapper."""
    sys.exit(run_cli(main))


if __name__ == "__main__":
    cli()
