"""Episodes over the task suite: planner -> program -> executor -> success, and the ablations.

`run_suite` plays `episodes` seeds of every task of each asked level (VIMA-Bench's L1-L4)
with one perceptor and a planner per level (`level_planners`: at a level without
demonstrations, L4, the codebase loses its tasks' programs), on the plain and the enriched
instructions; `summarize` gives the success rate per task, per level and on average with the
failure reasons counted, `write_results` writes `results.json` and `results.md` (with the
level table in the layout of the paper's Table 1). `ablate` repeats this for the paper's planner
variants (full RAMP, w/o CR, w/o IR, w/o SR, w/o RAMP; the λ sweep for TF-IDF, BM25
and SBERT) and adds retrieval accuracy: the share of instructions for which a
demonstration of the right task is among the k in the prompt. Episodes are
deterministic, so a program already run on an episode is not run again (the
variants often generate the same program).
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
from ramp_lite.tables import level_table, pct
from ramp_lite.tasks import LEVELS, VARIANTS, Suite, check_variants

LAMBDAS = (0.0, 0.25, 0.5, 0.75, 1.0)
RETRIEVERS = ("tfidf", "bm25", "sbert")
COMPONENT_ABLATIONS: dict[str, dict] = {
    "RAMP (full)": {},
    "w/o CR": {"coarse": False},
    "w/o IR": {"rewrite": False},
    "w/o SR": {"rerank": False},
    "w/o RAMP": {"ramp": False},
}


@dataclass
class Played:
    """One planned and executed episode: the result, its level and whether retrieval found the task."""

    result: EpisodeResult
    retrieved: bool | None  # None: no planner (oracle policies)
    demonstrations: list[str] = field(default_factory=list)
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


class EpisodeRunner:
    """Plans and executes episodes; remembers results by (task, seed, program)."""

    def __init__(self, suite: Suite, env: TabletopEnv, perceptor: Perceptor):
        self.suite, self.env, self.perceptor = suite, env, perceptor
        self._done: dict[tuple[str, int, str, str], EpisodeResult] = {}
        self.executed = 0

    def play(self, planner: Planner, task: str, seed: int, variant: str, level: str = "L1") -> Played:
        episode = self.suite.episode(task, seed, level)
        instruction = episode.instruction(variant)
        image, images = None, {}
        if not isinstance(planner.generator, TemplateGenerator):  # multimodal generators see the pictures
            images = self.suite.part_images(self.env, episode)
            self.env.reset(episode.scene)
            image = self.env.get_image()
        retrieval = planner.retrieve(instruction)
        retrieved = task in retrieval.tasks()
        demos = [p.id for p in retrieval.demonstrations]
        try:
            code = planner.plan(instruction, image, images).code
        except GenerationError as exc:
            return Played(failed(episode, variant, "generation failed", str(exc)), retrieved, demos, level)
        key = (task, level, seed, code)
        if key not in self._done:
            self._done[key] = execute(self.suite, self.env, self.perceptor, episode, code, variant)
            self.executed += 1
        result = replace(self._done[key], variant=variant, instruction=instruction)
        return Played(result, retrieved, demos, level)


def run_suite(runner: EpisodeRunner, planner: Planner | dict[str, Planner], episodes: int, seed: int = 0,
              variants: Sequence[str] = VARIANTS, tasks: Sequence[str] | None = None,
              progress: Callable[[str], None] | None = None, levels: Sequence[str] = ("L1",)) -> list[Played]:
    """`episodes` seeds (from `seed`) of every task of each level (or the level's tasks among `tasks`)
    on each instruction variant; `planner` is one planner or one per level."""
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
                    out.append(runner.play(level_planner, name, seed + k, variant, level))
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
                out.append(Played(result, retrieved=None, level=level))
            if progress is not None:
                progress(f"{level} {name} [oracle policy]: {sum(p.result.success for p in out[-episodes:])}/{episodes}")
    return out


def _task_rows(rows: Sequence[Played]) -> dict[str, dict]:
    tasks: dict[str, dict] = {}
    for name in dict.fromkeys(p.result.task for p in rows):
        mine = [p for p in rows if p.result.task == name]
        tasks[name] = {"episodes": len(mine), "success": _rate(p.result.success for p in mine),
                       "retrieval": _rate(p.retrieved for p in mine)}
    return tasks


def summarize(played: Sequence[Played]) -> dict:
    """Per variant: success per task (all levels together), the average over tasks, retrieval
    accuracy and failure reasons; per level its tasks, their average and the episode count; and
    the average over the levels (the last column of the paper's Table 1)."""
    summary: dict = {}
    for variant in dict.fromkeys(p.result.variant for p in played):
        rows = [p for p in played if p.result.variant == variant]
        tasks = _task_rows(rows)
        levels = {}
        for level in [lv for lv in LEVELS if any(p.level == lv for p in rows)]:
            mine = [p for p in rows if p.level == level]
            level_tasks = _task_rows(mine)
            levels[level] = {"tasks": level_tasks, "episodes": len(mine),
                             "average": sum(t["success"] for t in level_tasks.values()) / len(level_tasks)}
        summary[variant] = {
            "tasks": tasks,
            "average": sum(t["success"] for t in tasks.values()) / len(tasks),
            "retrieval": None if any(t["retrieval"] is None for t in tasks.values())
            else sum(t["retrieval"] for t in tasks.values()) / len(tasks),
            "levels": levels,
            "level_average": sum(v["average"] for v in levels.values()) / len(levels),
            "failures": dict(Counter(p.result.reason for p in rows if not p.result.success).most_common()),
        }
    return summary


def _rate(values) -> float | None:
    values = [v for v in values if v is not None]
    return sum(bool(v) for v in values) / len(values) if values else None


def results_markdown(summary: dict, title: str, perceptor: str = "-", planner: str = "-") -> str:
    """The level table, the success table (per task x level x variant, average) and the failure reasons."""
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
    if all(summary[v]["retrieval"] is not None for v in variants):
        lines.append("| retrieval accuracy | " + " | ".join(pct(summary[v]["retrieval"]) for v in variants) + " |")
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
    episodes = [{**p.result.to_dict(), "level": p.level, "retrieved": p.retrieved, "demonstrations": p.demonstrations}
                for p in played]
    atomic_write_json(out / "results.json", {"config": config, "summary": summary, "episodes": episodes}, indent=2)
    atomic_write_text(out / "results.md", results_markdown(summary, title, config.get("perceptor", "-"),
                                                           config.get("generator", "-")))
    return summary


# ----------------------------------------------------------------------------- ablations

def ablation_configs(base: PlannerConfig) -> list[tuple[str, str, PlannerConfig]]:
    """(table, row name, planner config) of every ablation: components, then retriever x λ."""
    rows = [("components", name, replace(base, **change)) for name, change in COMPONENT_ABLATIONS.items()]
    for retriever in RETRIEVERS:
        for lam in LAMBDAS:
            rows.append(("lambda", f"{retriever} λ={lam:g}", replace(base, retriever=retriever, lam=lam)))
    return rows


def ablate(runner: EpisodeRunner, episodes: int, base: PlannerConfig | None = None, seed: int = 0,
           variants: Sequence[str] = VARIANTS, tasks: Sequence[str] | None = None, encoder=None,
           progress: Callable[[str], None] | None = None) -> list[dict]:
    """Retrieval accuracy and success of every ablation row, per instruction variant."""
    from ramp_lite.retriever import load_encoder

    encoder = encoder or load_encoder()
    rows = []
    for table, name, cfg in ablation_configs(base or PlannerConfig()):
        start = time.monotonic()
        planner = Planner(cfg, encoder=encoder)
        summary = summarize(run_suite(runner, planner, episodes, seed, variants, tasks))
        row = {"table": table, "name": name, "config": to_dict(cfg)}
        for v, s in summary.items():
            row[v] = {"retrieval": s["retrieval"], "success": s["average"],
                      "tasks": {t: x["success"] for t, x in s["tasks"].items()}}
        rows.append(row)
        if progress is not None:
            cells = ", ".join(f"{v}: retrieval {pct(row[v]['retrieval'])} success {pct(row[v]['success'])}"
                              for v in summary)
            progress(f"{name}: {cells} ({time.monotonic() - start:.0f} s)")
    return rows


def ablation_markdown(rows: Sequence[dict], variants: Sequence[str], title: str) -> str:
    """The two ablation tables of the paper (components; retriever x λ)."""
    head = " | ".join(f"{v} retrieval % | {v} success %" for v in variants)
    lines = [f"# {title}", "", "## Components (paper Table 4)", "", f"| planner | {head} |",
             "|---|" + "---:|" * (2 * len(variants))]
    for row in rows:
        if row["table"] == "components":
            lines.append(f"| {row['name']} | " + " | ".join(
                f"{pct(row[v]['retrieval'])} | {pct(row[v]['success'])}" for v in variants) + " |")
    lines += ["", "## Coarse retriever x λ (paper Table 5): success % (retrieval %)", ""]
    for v in variants:
        lines += [f"### {v}", "", "| retriever | " + " | ".join(f"λ={lam:g}" for lam in LAMBDAS) + " |",
                  "|---|" + "---:|" * len(LAMBDAS)]
        for retriever in RETRIEVERS:
            cells = []
            for lam in LAMBDAS:
                row = next(r for r in rows if r["table"] == "lambda" and r["name"] == f"{retriever} λ={lam:g}")
                cells.append(f"{pct(row[v]['success'])} ({pct(row[v]['retrieval'])})")
            lines.append(f"| {retriever} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_ablation(out: str | Path, rows: Sequence[dict], variants: Sequence[str], config: dict, title: str) -> None:
    """Write `ablation.json` and `ablation.md`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "ablation.json", {"config": config, "rows": list(rows)}, indent=2)
    atomic_write_text(out / "ablation.md", ablation_markdown(rows, variants, title))
