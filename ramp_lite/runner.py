"""Episodes over the task suite: planner -> program -> executor -> success, and the ablations.

`run_suite` plays `episodes` seeds of every task of each asked level (VIMA-Bench's L1-L4)
with one perceptor and a planner per level (`level_planners`: at a level without
demonstrations, L4, the codebase loses its tasks' programs), on the plain and the enriched
instructions. `summarize` gives the success rate per task, per level and on average with the
failure reasons counted, and retrieval two ways: top-1 task accuracy (the best-ranked
demonstration is of the episode's task) and recall@k (one of the k demonstrations in the
prompt is). `write_results` writes `results.json` and `results.md` (with the level table in
the layout of the paper's Table 1). `ablate` repeats this for the paper's planner variants
(full RAMP, w/o CR, w/o IR, w/o SR, w/o RAMP; the λ sweep for TF-IDF, BM25 and SBERT) and
for re-planning.

Re-planning (`replan=N`): when an attempt's program raised, was stopped by the sandbox, or
an action it called failed (`EpisodeResult.api_failures`), the program and that error go
back to the planner (`Planner.plan(..., attempts=...)`) for up to N more attempts. A new
attempt goes on from the scene the last one left; the episode's success is checked after
the last. A program that finished without an error the robot could see (the success check
is the simulator's, not the robot's) is not re-planned. `replan=0` is the paper's planner.

Episodes are deterministic, so a sequence of programs already run on an episode is not run
again (the variants often generate the same program).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

from gcmp.config import to_dict
from gcmp.errors import GcmpError
from gcmp.io import atomic_write_json, atomic_write_text
from ramp_lite.codebase import Codebase, load_codebase
from ramp_lite.env import TabletopEnv
from ramp_lite.executor import EpisodeResult, execute, failed
from ramp_lite.generators import Generator, GenerationError, TemplateGenerator
from ramp_lite.perceptors import Perceptor
from ramp_lite.planner import Planner, PlannerConfig
from ramp_lite.prompt import Attempt
from ramp_lite.sandbox import SandboxLimits
from ramp_lite.tables import level_table, pct
from ramp_lite.tasks import LEVELS, VARIANTS, Episode, Suite, check_variants

LAMBDAS = (0.0, 0.25, 0.5, 0.75, 1.0)
RETRIEVERS = ("tfidf", "bm25", "sbert")
COMPONENT_ABLATIONS: dict[str, dict] = {
    "RAMP (full)": {},
    "w/o CR": {"coarse": False},
    "w/o IR": {"rewrite": False},
    "w/o SR": {"rerank": False},
    "w/o RAMP": {"ramp": False},
}
ABLATION_REPLAN = 2  # attempts after the first in the ablation's re-planning row


@dataclass
class Played:
    """One planned and executed episode: the result, its level and how retrieval did."""

    result: EpisodeResult
    top1: bool | None  # the best-ranked demonstration is of the task (None: no ranking or no planner)
    recall: bool | None = None  # a demonstration of the task is among the k (None: no planner)
    demonstrations: list[str] = field(default_factory=list)
    attempts: int = 1  # programs run (more than 1 after re-planning; 0 when none could be generated)
    level: str = "L1"


def check_levels(suite: Suite, levels: Sequence[str]) -> None:
    """A clear error for a level the suite does not define."""
    for level in levels:
        if level not in LEVELS:
            raise GcmpError(f"unknown level '{level}' (choose from {', '.join(LEVELS)} or all)")
        if level != "L1" or suite.levels:
            suite.level(level)


def suite_levels(suite: Suite, levels: Sequence[str] | None) -> list[str]:
    """The asked levels (None: all the suite has; a suite without levels has L1 only)."""
    if levels is None:
        return suite.levels or ["L1"]
    check_levels(suite, levels)
    return list(levels)


def level_codebase(suite: Suite, level: str, codebase: Codebase) -> Codebase:
    """The codebase a planner gets at `level`: without the programs of its tasks at a level
    without demonstrations (L4)."""
    spec = suite.config.levels.get(level)
    if spec is None or not spec.without_demonstrations:
        return codebase
    return Codebase([p for p in codebase if p.distractor or p.task not in spec.tasks])


def level_planners(suite: Suite, levels: Sequence[str], config: PlannerConfig, generator: Generator,
                   codebase: Codebase | None = None, encoder=None) -> dict[str, Planner]:
    """One planner per level (one sentence encoder for all)."""
    codebase = codebase or load_codebase()
    planners: dict[str, Planner] = {}
    for level in levels:
        planner = Planner(config, codebase=level_codebase(suite, level, codebase), generator=generator,
                          encoder=encoder)
        encoder = encoder or planner.encoder
        planners[level] = planner
    return planners


def replan_error(result: EpisodeResult) -> str | None:
    """What a failed attempt tells the planner, or None when there is nothing to re-plan on: the
    program raised or was stopped, or an action it called failed."""
    if result.success:
        return None
    failed_actions = "; ".join(result.api_failures)
    if result.reason and result.reason.startswith(("program raised", "sandbox")):
        return f"{result.error}" + (f" (before that: {failed_actions})" if failed_actions else "")
    return f"the program finished but actions failed: {failed_actions}" if failed_actions else None


class EpisodeRunner:
    """Plans and executes episodes; remembers results by (task, level, seed, programs run in order). Each
    program runs in its own child process under `limits` (`ramp_lite.sandbox.run_program`): one that
    crashes, hangs or runs out of memory is a failed episode with its reason, and the suite goes on."""

    def __init__(self, suite: Suite, env: TabletopEnv, perceptor: Perceptor, limits: SandboxLimits | None = None):
        self.suite, self.env, self.perceptor, self.limits = suite, env, perceptor, limits
        self._done: dict[tuple[str, str, int, tuple[str, ...]], EpisodeResult] = {}
        self._state: tuple | None = None  # the (task, level, seed, programs) the environment's scene comes from
        self.executed = 0

    def play(self, planner: Planner, task: str, seed: int, variant: str, replan: int = 0,
             level: str = "L1") -> Played:
        """Plan and run one episode at `level`, re-planning up to `replan` times after errors."""
        episode = self.suite.episode(task, seed, level)
        instruction = episode.instruction(variant)
        multimodal = not isinstance(planner.generator, TemplateGenerator)  # such generators see the pictures
        images = {}
        if multimodal:
            images = self.suite.part_images(self.env, episode)
            self._state = None  # the environment now shows the last prompt picture
        retrieval = planner.retrieve(instruction)
        demos = [p.id for p in retrieval.demonstrations]
        attempts: list[Attempt] = []
        codes: list[str] = []
        result = None
        for _ in range(replan + 1):
            image = self._image(episode, codes) if multimodal else None
            try:
                code = planner.plan(instruction, image, attempts, retrieval, images=images).code
            except GenerationError as exc:
                if result is None:
                    result = failed(episode, variant, "generation failed", str(exc))
                break
            codes.append(code)
            result = self._run(episode, codes, variant)
            error = replan_error(result)
            if error is None:
                break
            attempts.append(Attempt(code, error))
        result = replace(result, variant=variant, instruction=instruction)
        return Played(result, retrieval.top1(task), retrieval.recall(task), demos, len(codes), level)

    @staticmethod
    def _key(episode: Episode, codes: list[str]) -> tuple[str, str, int, tuple[str, ...]]:
        return episode.task, episode.level, episode.seed, tuple(codes)

    def _run(self, episode: Episode, codes: list[str], variant: str) -> EpisodeResult:
        key = self._key(episode, codes)
        if key not in self._done:
            self._restore(episode, codes[:-1], variant)
            self._done[key] = execute(self.suite, self.env, self.perceptor, episode, codes[-1], variant,
                                      self.limits, reset=len(codes) == 1)
            self._state = key
            self.executed += 1
        return self._done[key]

    def _restore(self, episode: Episode, codes: list[str], variant: str) -> None:
        """Bring the environment to the scene `codes` leave (run them again if it is elsewhere)."""
        if not codes or self._state == self._key(episode, codes):
            return
        for i, code in enumerate(codes):
            execute(self.suite, self.env, self.perceptor, episode, code, variant, self.limits, reset=i == 0)
        self._state = self._key(episode, codes)

    def _image(self, episode: Episode, codes: list[str]):
        if codes:
            self._restore(episode, codes, "plain")
        else:
            self.env.reset(episode.scene)
            self._state = None
        return self.env.get_image()


def run_suite(runner: EpisodeRunner, planner: Planner | dict[str, Planner], episodes: int, seed: int = 0,
              variants: Sequence[str] = VARIANTS, tasks: Sequence[str] | None = None,
              progress: Callable[[str], None] | None = None, replan: int = 0,
              levels: Sequence[str] = ("L1",)) -> list[Played]:
    """`episodes` seeds (from `seed`) of every task of each level (or the level's tasks among `tasks`)
    on each instruction variant, re-planning up to `replan` times after errors; `planner` is one
    planner or one per level."""
    suite = runner.suite
    check_variants(variants)
    check_levels(suite, levels)
    for name in tasks or ():
        suite.task(name)
    out = []
    for level in levels:
        level_planner = planner[level] if isinstance(planner, dict) else planner
        for name in _level_tasks(suite, level, tasks):
            for variant in variants:
                for k in range(episodes):
                    out.append(runner.play(level_planner, name, seed + k, variant, replan, level))
                if progress is not None:
                    done = [p for p in out if (p.level, p.result.task, p.result.variant) == (level, name, variant)]
                    progress(f"{level} {name} [{variant}]: {sum(p.result.success for p in done)}/{len(done)}")
    return out


def _level_tasks(suite: Suite, level: str, tasks: Sequence[str] | None) -> list[str]:
    names = suite.level_tasks(level) if suite.levels else suite.names
    return [n for n in names if not tasks or n in tasks]


def run_oracle_policies(suite: Suite, env: TabletopEnv, episodes: int, seed: int = 0,
                        tasks: Sequence[str] | None = None,
                        progress: Callable[[str], None] | None = None, levels: Sequence[str] = ("L1",)) -> list[Played]:
    """The oracle policy (ground-truth world actions, no planner or perceptor) on every task of each level."""
    check_levels(suite, levels)
    out = []
    for level in levels:
        for name in _level_tasks(suite, level, tasks):
            for k in range(episodes):
                episode = suite.episode(name, seed + k, level)
                start = time.monotonic()
                ok, reason = suite.run_oracle(env, episode)
                result = EpisodeResult(name, seed + k, "plain", episode.plain, ok, reason, reason, None,
                                       steps=env.steps, seconds=time.monotonic() - start)
                out.append(Played(result, top1=None, level=level))
            if progress is not None:
                progress(f"{level} {name} [oracle policy]: {sum(p.result.success for p in out[-episodes:])}/{episodes}")
    return out


def _task_rows(rows: Sequence[Played]) -> dict[str, dict]:
    tasks: dict[str, dict] = {}
    for name in dict.fromkeys(p.result.task for p in rows):
        mine = [p for p in rows if p.result.task == name]
        tasks[name] = {"episodes": len(mine), "success": _rate(p.result.success for p in mine),
                       "retrieval_top1": _rate(p.top1 for p in mine),
                       "retrieval_recall": _rate(p.recall for p in mine)}
    return tasks


def summarize(played: Sequence[Played]) -> dict:
    """Per variant: success per task (all levels together), the average over tasks, retrieval
    top-1 task accuracy and recall@k (averages over tasks; None without a planner), programs run
    per episode and failure reasons; per level its tasks, their average and the episode count;
    and the average over the levels (the last column of the paper's Table 1)."""
    summary: dict = {}
    for variant in dict.fromkeys(p.result.variant for p in played):
        rows = [p for p in played if p.result.variant == variant]
        tasks = _task_rows(rows)
        levels = {}
        for level in [lv for lv in LEVELS if any(p.level == lv for p in rows)]:
            mine = [p for p in rows if p.level == level]
            level_tasks = _task_rows(mine)
            levels[level] = {"tasks": level_tasks, "episodes": len(mine),
                             "average": sum(t["success"] for t in level_tasks.values()) / len(level_tasks),
                             "retrieval_top1": _mean(t["retrieval_top1"] for t in level_tasks.values()),
                             "retrieval_recall": _mean(t["retrieval_recall"] for t in level_tasks.values())}
        summary[variant] = {
            "tasks": tasks,
            "average": sum(t["success"] for t in tasks.values()) / len(tasks),
            "retrieval_top1": _mean(t["retrieval_top1"] for t in tasks.values()),
            "retrieval_recall": _mean(t["retrieval_recall"] for t in tasks.values()),
            "attempts": sum(p.attempts for p in rows) / len(rows),
            "levels": levels,
            "level_average": sum(v["average"] for v in levels.values()) / len(levels),
            "failures": dict(Counter(p.result.reason for p in rows if not p.result.success).most_common()),
            "queries": query_rates(q for p in rows for q in p.result.queries),
        }
    return summary


def query_rates(records) -> dict:
    """The perception calls of the episodes (`ramp_lite.executor.score_query` records): how many were
    asked, how many the oracle answers with an object, and of those the share whose top box hit
    and whose whole answer was right (None when none was answerable)."""
    records = list(records)
    scored = [q for q in records if q["top_hit"] is not None]
    return {"asked": len(records), "answerable": len(scored),
            "top_hit": _rate(q["top_hit"] for q in scored) if scored else None,
            "complete": _rate(q["complete"] for q in scored) if scored else None}


def _mean(values) -> float | None:
    values = list(values)
    return None if not values or any(v is None for v in values) else sum(values) / len(values)


def _rate(values) -> float | None:
    values = [v for v in values if v is not None]
    return sum(bool(v) for v in values) / len(values) if values else None


def results_markdown(summary: dict, title: str, perceptor: str = "-", planner: str = "-") -> str:
    """The level table, the success table (per task x level x variant, average), retrieval, programs
    run and the failure reasons."""
    variants = list(summary)
    lines = [f"# {title}", "", "## Levels (layout of the paper's Table 1)", "",
             "Success % per level (mean over the level's tasks), n = episodes.", "",
             level_table([(perceptor, planner, v, summary[v]) for v in variants]).rstrip(), ""]
    levels = [lv for lv in LEVELS if any(lv in summary[v]["levels"] for v in variants)]
    if len(levels) > 1:
        lines += ["## Tasks per level (success %)", "",
                  "| task | " + " | ".join(f"{lv} {v}" for lv in levels for v in variants) + " |",
                  "|---|" + "---:|" * (len(levels) * len(variants))]
        names = list(dict.fromkeys(t for v in variants for lv in levels
                                   for t in summary[v]["levels"].get(lv, {}).get("tasks", {})))
        for t in names:
            cells = []
            for lv in levels:
                for v in variants:
                    row = summary[v]["levels"].get(lv, {}).get("tasks", {}).get(t)
                    cells.append("-" if row is None else pct(row["success"]))
            lines.append(f"| {t} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Tasks (all levels)", "", "| task | " + " | ".join(f"{v} success %" for v in variants) + " |",
              "|---|" + "---:|" * len(variants)]
    tasks = list(dict.fromkeys(t for v in variants for t in summary[v]["tasks"]))
    for t in tasks:
        cells = [pct(summary[v]["tasks"][t]["success"]) if t in summary[v]["tasks"] else "-" for v in variants]
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    lines.append("| **average** | " + " | ".join(f"**{pct(summary[v]['average'])}**" for v in variants) + " |")
    if all(summary[v]["retrieval_recall"] is not None for v in variants):
        lines.append("| retrieval top-1 task accuracy | " + " | ".join(pct(summary[v]["retrieval_top1"])
                                                                 for v in variants) + " |")
        lines.append("| retrieval recall@k | " + " | ".join(pct(summary[v]["retrieval_recall"])
                                                       for v in variants) + " |")
    lines.append("| programs run per episode | " + " | ".join(f"{summary[v]['attempts']:.2f}"
                                                             for v in variants) + " |")
    if all(summary[v].get("queries", {}).get("answerable") for v in variants):
        lines.append("| perception calls, top box right (all calls, at run time) | " + " | ".join(
            pct(summary[v]["queries"]["top_hit"]) for v in variants) + " |")
        lines.append("| perception calls, whole answer right | " + " | ".join(
            pct(summary[v]["queries"]["complete"]) for v in variants) + " |")
    lines += ["", "## Failure reasons", "", "| reason | " + " | ".join(variants) + " |", "|---|" + "---:|" * len(variants)]
    reasons = list(dict.fromkeys(r for v in variants for r in summary[v]["failures"]))
    for r in reasons:
        lines.append(f"| {r} | " + " | ".join(str(summary[v]["failures"].get(r, 0)) for v in variants) + " |")
    if not reasons:
        lines.append("| (none) |" + " |" * len(variants))
    return "\n".join(lines) + "\n"


def write_results(out: str | Path, played: Sequence[Played], config: dict, title: str) -> dict:
    """Write `results.json` (config, summary, every episode) and `results.md`; returns the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(played)
    episodes = [{**p.result.to_dict(), "level": p.level, "retrieval_top1": p.top1, "retrieval_recall": p.recall,
                 "demonstrations": p.demonstrations, "attempts": p.attempts} for p in played]
    atomic_write_json(out / "results.json", {"config": config, "summary": summary, "episodes": episodes}, indent=2)
    atomic_write_text(out / "results.md", results_markdown(summary, title, config.get("perceptor", "-"),
                                                           config.get("generator", "-")))
    return summary


# ----------------------------------------------------------------------------- ablations

def ablation_configs(base: PlannerConfig) -> list[tuple[str, str, PlannerConfig, int]]:
    """(table, row name, planner config, re-planning attempts) of every ablation: components (and
    full RAMP with re-planning), then retriever x λ."""
    rows = [("components", name, replace(base, **change), 0) for name, change in COMPONENT_ABLATIONS.items()]
    rows.append(("components", f"RAMP + re-planning ({ABLATION_REPLAN})", base, ABLATION_REPLAN))
    for retriever in RETRIEVERS:
        for lam in LAMBDAS:
            rows.append(("lambda", f"{retriever} λ={lam:g}", replace(base, retriever=retriever, lam=lam), 0))
    return rows


def ablate(runner: EpisodeRunner, episodes: int, base: PlannerConfig | None = None, seed: int = 0,
           variants: Sequence[str] = VARIANTS, tasks: Sequence[str] | None = None, encoder=None,
           progress: Callable[[str], None] | None = None) -> list[dict]:
    """Retrieval (top-1 task accuracy, recall@k) and success of every ablation row, per instruction variant."""
    from ramp_lite.retriever import load_encoder

    encoder = encoder or load_encoder()
    rows = []
    for table, name, cfg, replan in ablation_configs(base or PlannerConfig()):
        start = time.monotonic()
        planner = Planner(cfg, encoder=encoder)
        summary = summarize(run_suite(runner, planner, episodes, seed, variants, tasks, replan=replan))
        row = {"table": table, "name": name, "config": to_dict(cfg), "replan": replan}
        for v, s in summary.items():
            row[v] = {"retrieval_top1": s["retrieval_top1"], "retrieval_recall": s["retrieval_recall"],
                      "success": s["average"], "attempts": s["attempts"],
                      "tasks": {t: x["success"] for t, x in s["tasks"].items()}}
        rows.append(row)
        if progress is not None:
            cells = ", ".join(f"{v}: top-1 {pct(row[v]['retrieval_top1'])} recall {pct(row[v]['retrieval_recall'])} "
                              f"success {pct(row[v]['success'])}" for v in summary)
            progress(f"{name}: {cells} ({time.monotonic() - start:.0f} s)")
    return rows


def ablation_markdown(rows: Sequence[dict], variants: Sequence[str], title: str) -> str:
    """The two ablation tables of the paper (components, with re-planning; retriever x λ)."""
    head = " | ".join(f"{v} top-1 % | {v} recall@k % | {v} success %" for v in variants)
    lines = [f"# {title}", "", "## Components (paper Table 4) and re-planning", "",
             "Retrieval as top-1 task accuracy (the best-ranked demonstration is of the task) and recall@k "
             "(one of the k demonstrations in the prompt is).", "", f"| planner | {head} |",
             "|---|" + "---:|" * (3 * len(variants))]
    for row in rows:
        if row["table"] == "components":
            lines.append(f"| {row['name']} | " + " | ".join(
                f"{pct(row[v]['retrieval_top1'])} | {pct(row[v]['retrieval_recall'])} | {pct(row[v]['success'])}"
                for v in variants) + " |")
    lines += ["", "## Coarse retriever x λ (paper Table 5): success % (retrieval top-1 %)", ""]
    for v in variants:
        lines += [f"### {v}", "", "| retriever | " + " | ".join(f"λ={lam:g}" for lam in LAMBDAS) + " |",
                  "|---|" + "---:|" * len(LAMBDAS)]
        for retriever in RETRIEVERS:
            cells = []
            for lam in LAMBDAS:
                row = next(r for r in rows if r["table"] == "lambda" and r["name"] == f"{retriever} λ={lam:g}")
                cells.append(f"{pct(row[v]['success'])} ({pct(row[v]['retrieval_top1'])})")
            lines.append(f"| {retriever} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_ablation(out: str | Path, rows: Sequence[dict], variants: Sequence[str], config: dict, title: str) -> None:
    """Write `ablation.json` and `ablation.md`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "ablation.json", {"config": config, "rows": list(rows)}, indent=2)
    atomic_write_text(out / "ablation.md", ablation_markdown(rows, variants, title))
