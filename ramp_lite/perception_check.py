"""Perception on the task suite's own queries: what a perceptor gets right before any action.

Task success mixes planning and perception. `check_perception` separates the second: for
each episode it plans the instruction (as `ramp-lite run` does), reads the object queries
of the program (the literal first argument of `detect` / `locate`, the reference of
`detect_same`), and on the episode's first frame compares the perceptor's top box with the
oracle's answer (the ground truth resolved by the data engine's expression programs): a hit
is IoU >= 0.5 with one of the objects the oracle returns. Queries the oracle answers with
no object are counted apart. Each miss records what was expected and what the top box was
(another object, named; a box on no object; no answer), the error table of `perception.md`.
`write_perception` writes `perception.json` and `perception.md`.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Callable, Sequence

from gcmp.eval.metrics import box_iou
from gcmp.io import atomic_write_json, atomic_write_text
from ramp_lite.env import TabletopEnv
from ramp_lite.executor import HIT_IOU, score_query
from ramp_lite.generators import GenerationError
from ramp_lite.perceptors import OraclePerceptor, Perceptor
from ramp_lite.planner import Planner
from ramp_lite.tasks import VARIANTS, Suite, check_variants

_QUERY_ARG = {"detect": 0, "locate": 0, "detect_same": 1}  # which argument is an object query


def program_queries(code: str) -> list[str]:
    """The literal object queries of a program, in order of appearance, each once."""
    try:
        tree = ast.parse(code)
    except SyntaxError:
        return []
    calls = sorted((node for node in ast.walk(tree) if isinstance(node, ast.Call)),
                   key=lambda node: (node.lineno, node.col_offset))
    out: list[str] = []
    for node in calls:
        index = _QUERY_ARG.get(node.func.id) if isinstance(node.func, ast.Name) else None
        if index is None or len(node.args) <= index:
            continue
        arg = node.args[index]
        if isinstance(arg, ast.Constant) and isinstance(arg.value, str) and arg.value not in out:
            out.append(arg.value)
    return out


def describe(obj) -> str:
    """An object by its attribute values: color, texture (unless plain), shape ("yellow swirl letter E")."""
    texture = "" if obj.texture in ("", "plain") else " " + obj.texture.replace("_", " ")
    return f"{obj.color}{texture} {obj.shape}"


def _object_at(box, graph) -> tuple[object | None, float]:
    """The scene object whose visible box overlaps `box` most, with that IoU."""
    objects = [o for o in graph.objects if o.bbox is not None]
    if not objects:
        return None, 0.0
    iou = box_iou([[box.x1, box.y1, box.x2, box.y2]], [list(o.bbox) for o in objects])[0]
    best = int(iou.argmax())
    return objects[best], float(iou[best])


def _miss(predicted, truth, graph) -> dict:
    """What a missed query wanted (`expected`) and what the perceptor's top box was (`got`)."""
    expected = sorted({describe(o) for o in (_object_at(b, graph)[0] for b in truth) if o is not None})
    if not predicted:
        return {"expected": expected, "got": "no answer", "kind": "no answer"}
    obj, iou = _object_at(predicted[0], graph)
    if obj is None or iou < HIT_IOU:
        return {"expected": expected, "got": f"no object (best IoU {iou:.2f})", "kind": "box on no object"}
    return {"expected": expected, "got": describe(obj), "kind": "another object"}


def check_perception(suite: Suite, env: TabletopEnv, planner: Planner, perceptor: Perceptor, episodes: int,
                     seed: int = 0, variants: Sequence[str] = VARIANTS, tasks: Sequence[str] | None = None,
                     progress: Callable[[str], None] | None = None) -> dict:
    """Top-1 hits of `perceptor` on the queries of the planned programs, per task and in all.

    Each (episode, query) is scored once, however many variants ask it.
    """
    check_variants(variants)
    oracle = OraclePerceptor()
    per_task: dict[str, dict] = {}
    for name in list(tasks) if tasks else suite.names:
        suite.task(name)  # an unknown task name is an error naming it
        row = {"queries": 0, "answerable": 0, "hits": 0, "failed": []}
        for k in range(episodes):
            episode = suite.episode(name, seed + k)
            queries: list[str] = []
            for variant in variants:
                try:
                    code = planner.plan(episode.instruction(variant), None).code
                except GenerationError:
                    continue
                queries += [q for q in program_queries(code) if q not in queries]
            env.reset(episode.scene)
            obs = env.observe()
            for query in queries:
                truth = oracle.detect(query, obs)
                row["queries"] += 1
                if not truth:
                    continue
                row["answerable"] += 1
                predicted = perceptor.detect(query, obs)
                if score_query("detect", query, predicted, truth)["top_hit"]:
                    row["hits"] += 1
                else:
                    row["failed"].append({"seed": seed + k, "query": query, **_miss(predicted, truth, obs.graph)})
        row["hit_rate"] = row["hits"] / row["answerable"] if row["answerable"] else None
        per_task[name] = row
        if progress is not None:
            progress(f"{name}: {row['hits']}/{row['answerable']} queries answered right")
    hits = sum(r["hits"] for r in per_task.values())
    answerable = sum(r["answerable"] for r in per_task.values())
    kinds: dict[str, int] = {}
    for r in per_task.values():
        for miss in r["failed"]:
            kinds[miss["kind"]] = kinds.get(miss["kind"], 0) + 1
    total = {"queries": sum(r["queries"] for r in per_task.values()), "answerable": answerable, "hits": hits,
             "hit_rate": hits / answerable if answerable else None, "misses": kinds}
    return {"perceptor": perceptor.name, "tasks": per_task, "all": total}


def perception_markdown(report: dict) -> str:
    """The per-task table of `check_perception`'s report."""
    lines = [f"# ramp-lite perceive: perceptor {report['perceptor']}", "",
             f"Top-1 box of `detect` against the oracle on the first frame (hit: IoU >= {HIT_IOU}).", "",
             "| task | queries | answerable | hits | hit % |", "|---|---:|---:|---:|---:|"]
    rows = [*report["tasks"].items(), ("**all**", report["all"])]
    for name, r in rows:
        rate = "-" if r["hit_rate"] is None else f"{100 * r['hit_rate']:.1f}"
        lines.append(f"| {name} | {r['queries']} | {r['answerable']} | {r['hits']} | {rate} |")
    misses = [(name, m) for name, r in report["tasks"].items() for m in r["failed"]]
    if misses:
        kinds = ", ".join(f"{kind} {n}" for kind, n in sorted(report["all"].get("misses", {}).items()))
        lines += ["", "## Misses", "", f"What the top box was where it missed ({kinds}).", "",
                  "| task | seed | query | expected | got |", "|---|---:|---|---|---|"]
        for name, m in misses:
            expected = ", ".join(m.get("expected", [])) or "-"
            lines.append(f"| {name} | {m['seed']} | {m['query']} | {expected} | {m.get('got', '-')} |")
    return "\n".join(lines) + "\n"


def write_perception(out, report: dict, config: dict) -> None:
    """`perception.json` (config and report) and `perception.md` in folder `out`, atomically."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "perception.json", {"config": config, **report}, indent=2)
    atomic_write_text(out / "perception.md", perception_markdown(report))
