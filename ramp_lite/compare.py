"""Two `ramp-lite run` results on the same episodes, paired (`ramp-lite compare A B`).

Task success is a mean over a few episodes per task and level (the quick start plays two), so
two runs that differ by a few points may differ by two or three episodes. What decides whether
one perceptor, checkpoint or planner beats another is the episodes one wins and the other
loses: `compare_runs` counts them per instruction variant, gives the exact two-sided sign test
of those discordant episodes (McNemar's exact test: under "neither run is better" each is won
by either run with probability 1/2), the same per level, the success of both per task, and for every discordant
episode why the loser lost (its failure reason and the perception calls whose answer missed).
Plain and enriched instructions of one seed share the scene, so each variant is tested on
its own. `write_comparison` writes `comparison.json` and `comparison.md`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from gcmp.errors import GcmpError
from gcmp.io import atomic_write_json, atomic_write_text
from ramp_lite.tables import pct

RESULTS = "results.json"


def load_run(path: str | Path) -> dict:
    """The `results.json` of `ramp-lite run` at `path` (the file or the folder holding it)."""
    path = Path(path)
    file = path / RESULTS if path.is_dir() else path
    if not file.is_file():
        raise GcmpError(f"no ramp-lite run results at {path} (expected {RESULTS} from `ramp-lite run --out`)")
    try:
        data = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise GcmpError(f"{file} is not a readable JSON file: {err}") from err
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise GcmpError(f"{file} has no 'episodes' list: not the results.json of `ramp-lite run`")
    return data


def _key(episode: dict) -> tuple[str, str, int, str]:
    return episode["task"], episode.get("level", "-"), int(episode["seed"]), episode["variant"]


def _episodes(data: dict, name: str) -> dict[tuple, dict]:
    out: dict[tuple, dict] = {}
    for episode in data["episodes"]:
        try:
            key = _key(episode)
        except (KeyError, TypeError, ValueError) as err:
            raise GcmpError(f"run {name}: an episode without task, seed or variant ({err})") from err
        if key in out:
            raise GcmpError(f"run {name}: episode {_name(key)} is listed twice")
        if not isinstance(episode.get("success"), bool):
            raise GcmpError(f"run {name}: episode {_name(key)} has no success true/false")
        out[key] = episode
    return out


def _name(key: tuple) -> str:
    task, level, seed, variant = key
    return f"{task} {level} seed {seed} {variant}"


def sign_test(wins_a: int, wins_b: int) -> float:
    """Exact two-sided p-value of `wins_a` against `wins_b` discordant episodes under p = 1/2."""
    n = wins_a + wins_b
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins_a, wins_b) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def _missed(episode: dict) -> list[str]:
    """The perception calls of an episode whose answer was not the wanted objects (`score_query`)."""
    return [f"{q['call']}(\"{q['query']}\")" for q in episode.get("queries", [])
            if q.get("top_hit") is False or q.get("complete") is False]


def compare_runs(a: dict, b: dict, names: tuple[str, str]) -> dict[str, Any]:
    """Paired comparison of runs `a` and `b` (`load_run`) named `names`: per variant, the episodes
    both / only one / neither won, the sign test of the discordant ones, task-averaged success of
    each, success per task, and the discordant episodes with the loser's reason and missed calls."""
    if names[0] == names[1]:
        raise GcmpError(f"the two runs need different names, both are {names[0]!r} (--names A,B)")
    ea, eb = _episodes(a, names[0]), _episodes(b, names[1])
    if not ea:
        raise GcmpError(f"run {names[0]} has no episodes")
    only_a, only_b = sorted(set(ea) - set(eb)), sorted(set(eb) - set(ea))
    if only_a or only_b:
        first = only_a[0] if only_a else only_b[0]
        raise GcmpError(f"the runs played different episodes: {len(only_a)} only in {names[0]}, {len(only_b)} only "
                        f"in {names[1]} (first: {_name(first)}); compare runs of the same suite, levels, "
                        f"--episodes, --seed and --variants")
    variants: dict[str, dict] = {}
    for variant in dict.fromkeys(k[3] for k in ea):
        keys = [k for k in ea if k[3] == variant]
        counts = {"both": 0, f"only {names[0]}": 0, f"only {names[1]}": 0, "neither": 0}
        discordant = []
        for key in keys:
            sa, sb = bool(ea[key]["success"]), bool(eb[key]["success"])
            if sa and sb:
                counts["both"] += 1
            elif not sa and not sb:
                counts["neither"] += 1
            else:
                winner, loser = (names[0], eb[key]) if sa else (names[1], ea[key])
                counts[f"only {winner}"] += 1
                task, level, seed, _ = key
                discordant.append({"task": task, "level": level, "seed": seed, "won_by": winner,
                                   "loser_reason": loser.get("reason") or loser.get("error"),
                                   "loser_missed": _missed(loser)})
        tasks = {}
        for task in dict.fromkeys(k[0] for k in keys):
            mine = [k for k in keys if k[0] == task]
            tasks[task] = {"episodes": len(mine), **{n: sum(bool(e[k]["success"]) for k in mine) / len(mine)
                                                     for n, e in zip(names, (ea, eb))}}
        levels = {}  # the counts of each level's episodes (VIMA-Bench's L1-L4: which kind of generalization)
        for level in sorted({k[1] for k in keys}, key=str):
            mine = [k for k in keys if k[1] == level]
            wins = [sum(bool(e[k]["success"]) and not bool(o[k]["success"]) for k in mine)
                    for e, o in ((ea, eb), (eb, ea))]
            levels[level] = {"episodes": len(mine), f"only {names[0]}": wins[0], f"only {names[1]}": wins[1],
                             "p_value": sign_test(*wins)}
        # averaged over tasks, each task's episodes first, as `ramp-lite run`'s summary averages
        success = {n: sum(t[n] for t in tasks.values()) / len(tasks) for n in names}
        variants[variant] = {"episodes": len(keys), "counts": counts, "success": success,
                             "difference": success[names[0]] - success[names[1]],
                             "p_value": sign_test(counts[f"only {names[0]}"], counts[f"only {names[1]}"]),
                             "levels": levels, "tasks": tasks, "discordant": discordant}
    return {"runs": list(names), "variants": variants}


def paired_counts(report: dict) -> dict[str, dict]:
    """Per variant of a `compare_runs` report: its episodes, the both / only / neither counts and p,
    flat (what `bench/loop.py` and `bench/prediction_settings.py` print in their JSON lines)."""
    return {v: {"episodes": r["episodes"], **r["counts"], "p_value": r["p_value"]}
            for v, r in report["variants"].items()}


def run_name(data: dict, path: str | Path) -> str:
    """A run's name: its perceptor as `ramp-lite run` recorded it, else its path."""
    config = data.get("config") if isinstance(data.get("config"), dict) else {}
    return str(config.get("perceptor") or path)


def comparison_markdown(report: dict) -> str:
    """The summary per variant, success per task side by side, and the discordant episodes."""
    a, b = report["runs"]
    lines = [f"# ramp-lite compare: {a} (A) against {b} (B)", "",
             "Paired on the same episodes; success averaged over tasks as in `ramp-lite run`; p: exact two-sided "
             "sign test of the episodes only one run won.", "",
             "| variant | episodes | A % | B % | A - B (points) | both | only A | only B | neither | p |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for variant, v in report["variants"].items():
        c = v["counts"]
        lines.append(f"| {variant} | {v['episodes']} | {pct(v['success'][a])} | {pct(v['success'][b])} | "
                     f"{100 * v['difference']:+.1f} | {c['both']} | {c[f'only {a}']} | {c[f'only {b}']} | "
                     f"{c['neither']} | {v['p_value']:.3f} |")
    if any(len(v["levels"]) > 1 for v in report["variants"].values()):  # one level: the table above
        lines += ["", "## Per level", "", "| variant | level | episodes | only A | only B | p |",
                  "|---|---|---:|---:|---:|---:|"]
        for variant, v in report["variants"].items():
            for level, r in v["levels"].items():
                lines.append(f"| {variant} | {level} | {r['episodes']} | {r[f'only {a}']} | {r[f'only {b}']} | "
                             f"{r['p_value']:.3f} |")
    variants = list(report["variants"])
    lines += ["", "## Success per task (%)", "",
              "| task | " + " | ".join(f"{v} A | {v} B" for v in variants) + " |",
              "|---|" + "---:|---:|" * len(variants)]
    for task in dict.fromkeys(t for v in report["variants"].values() for t in v["tasks"]):
        cells = []
        for v in report["variants"].values():
            row = v["tasks"].get(task)
            cells += ["-", "-"] if row is None else [pct(row[a]), pct(row[b])]
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    lines += ["", "## Episodes only one run won", "",
              "| variant | task | level | seed | won by | the loser's failure | the loser's missed calls |",
              "|---|---|---|---:|---|---|---|"]
    for variant, v in report["variants"].items():
        for d in v["discordant"]:
            winner = "A" if d["won_by"] == a else "B"
            missed = ", ".join(d["loser_missed"]).replace("|", "\\|") or "-"
            lines.append(f"| {variant} | {d['task']} | {d['level']} | {d['seed']} | {winner} | "
                         f"{d['loser_reason'] or '-'} | {missed} |")
    return "\n".join(lines) + "\n"


def write_comparison(out: str | Path, report: dict, config: dict) -> None:
    """`comparison.json` (config and report) and `comparison.md` in folder `out`, atomically."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "comparison.json", {"config": config, **report}, indent=2)
    atomic_write_text(out / "comparison.md", comparison_markdown(report))
