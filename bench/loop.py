"""The loop figures of a finished quick start: perception on the dataset, on the task suite's
own queries, and task success through the planner, for the trained GCMP against name-only (and
name-only-trained, which knows only the words of the training split's objects, where the quick start ran it).

Reads the quick start's own outputs (no model runs): per test split, the predictions of
`eval/` scored per reference type (the quick start scores all test splits together), the
`ramp-lite perceive` reports and the `ramp-lite run` results. The ratios are GCMP against
the name-only baseline measured in the same quick start; `paired` counts the episodes only one
of them won and their sign test (`ramp-lite compare`, `ramp_lite.compare`), `paired_trained` the same
against name-only-trained.

    python bench/loop.py runs/quickstart          # Markdown tables, then one JSON line

docs/ramp_lite.md and docs/tiny_recipe.md quote this command's output.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SPLITS = ("test", "test_l2_combos", "test_l3_objects", "test_l4_templates", "test_suite")
TYPES = ("simple", "attribute", "spatial", "knowledge")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gcmp.report import BASELINES, TRAINED_NAME_ONLY  # noqa: E402

PERCEPTORS = ("gcmp", *BASELINES)
PAIRED = (("paired", "name-only"), ("paired_trained", TRAINED_NAME_ONLY))  # JSON key, GCMP's rival


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def split_metrics(qs: Path, perceptor: str, split: str, limit: int | None) -> dict | None:
    """Metrics of one perceptor on one test split (first `limit` expressions), or None."""
    from gcmp.eval.metrics import score_predictions
    from gcmp.eval.predictions import read_predictions
    from gcmp.eval.references import load_truth

    path = qs / "eval" / f"{perceptor}-{split}.jsonl"
    if not path.is_file():
        return None
    truths = load_truth(qs / "data", split)[:limit]
    keys = {t.key for t in truths}
    return score_predictions(truths, [p for p in read_predictions(path) if p.key in keys])


def loop_figures(qs: Path) -> dict:
    """Every figure of the loop, as a JSON-ready dict."""
    import yaml

    from gcmp.report import suite_mix_words

    cfg = yaml.safe_load((qs / "quickstart.yaml").read_text())
    data_cfg = yaml.safe_load((qs / "data" / "config.yaml").read_text())
    out: dict = {"quickstart": str(qs), "sources": data_cfg.get("sources", {"random": 1.0}),
                 "task_weights": (data_cfg.get("ramp_suite") or {}).get("task_weights") or {},
                 "moved": (data_cfg.get("ramp_suite") or {}).get("moved") or 0.0,
                 "max_moves": (data_cfg.get("ramp_suite") or {}).get("max_moves", 2),
                 "suite_mix": suite_mix_words(data_cfg.get("ramp_suite") or {}),
                 "num_scenes": data_cfg["num_scenes"], "eval_limit": cfg.get("eval_limit"),
                 "ramp_episodes": cfg.get("ramp_episodes"), "stage_seconds": {}, "perceptors": {}}
    from gcmp.quickstart import STAGES

    for stage in STAGES:  # in run order
        marker = qs / ".stages" / f"{stage}.json"
        if marker.is_file():
            out["stage_seconds"][stage] = json.loads(marker.read_text()).get("seconds")
    for name in PERCEPTORS:
        entry: dict = {"splits": {}}
        for split in SPLITS:
            m = split_metrics(qs, name, split, cfg.get("eval_limit"))
            if m is None:
                continue
            by_type, group = m["by_type"], m["by_group"]
            entry["splits"][split] = {
                "n": m["overall"]["n_expressions"],
                **{f"acc@0.5 {t}": by_type.get(t, {}).get("acc@0.5") for t in TYPES},
                **{f"mAP@0.5 {g}": group.get(g, {}).get("mAP@0.5") for g in ("simple", "complex")},
            }
        perceive = qs / "ramp" / "perceive" / name / "perception.json"
        if perceive.is_file():
            report = json.loads(perceive.read_text())
            entry["perceive"] = {**report["all"], "tasks": {t: r["hit_rate"] for t, r in report["tasks"].items()}}
        results = qs / "ramp" / name / "results.json"
        if results.is_file():
            summary = json.loads(results.read_text())["summary"]
            entry["success"] = {v: {"average": s["average"], "calls": s.get("queries"),
                                    "tasks": {t: r["success"] for t, r in s["tasks"].items()},
                                    "levels": {lv: {"average": r["average"], "episodes": r["episodes"]}
                                               for lv, r in s.get("levels", {}).items()}}
                                for v, s in summary.items() if isinstance(s, dict) and "average" in s}
        if entry["splits"] or len(entry) > 1:  # a quick start from before name-only-trained has none of it
            out["perceptors"][name] = entry
    oracle = qs / "ramp" / "oracle" / "results.json"
    if oracle.is_file():
        summary = json.loads(oracle.read_text())["summary"]
        out["oracle_success"] = {v: s["average"] for v, s in summary.items() if isinstance(s, dict) and "average" in s}
        out["oracle_levels"] = {lv: r["average"] for lv, r in summary.get("plain", {}).get("levels", {}).items()}
    from ramp_lite.compare import compare_runs, load_run, paired_counts

    gcmp = qs / "ramp" / "gcmp" / "results.json"
    ours = load_run(gcmp) if gcmp.is_file() else None
    for key, rival in PAIRED:
        other = qs / "ramp" / rival / "results.json"
        if ours is not None and other.is_file():
            out[key] = paired_counts(compare_runs(ours, load_run(other), ("gcmp", rival)))
    return out


def markdown(fig: dict) -> str:
    """The figures as the tables the docs quote."""
    names = [n for n in PERCEPTORS if n in fig["perceptors"]]
    lines = [f"`python bench/loop.py {fig['quickstart']}` ({fig['num_scenes']} scenes, sources "
             + ", ".join(f"{k} {v}" for k, v in fig["sources"].items())
             + (f" (suite scenes: {fig['suite_mix'][2:]})" if fig.get("suite_mix") else "")
             + f"; first {fig['eval_limit']} expressions per split; {fig['ramp_episodes']} episodes per task and "
             "variant)", "",
             "| perceptor | split | n | acc@0.5 simple | attribute | spatial | knowledge | mAP@0.5 simple | complex |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name in names:
        for split, s in fig["perceptors"][name]["splits"].items():
            lines.append(f"| {name} | {split} | {s['n']} | " + " | ".join(
                _pct(s[f"acc@0.5 {t}"]) for t in TYPES) + " | " + " | ".join(
                f"{s[f'mAP@0.5 {g}']:.3f}" if s[f"mAP@0.5 {g}"] is not None else "-" for g in ("simple", "complex"))
                + " |")
    lines += ["", "| perceptor | suite queries hit % | run-time calls, top box / whole answer right % (plain) "
              "| success plain % | success enriched % |", "|---|---:|---:|---:|---:|"]
    for name in names:
        e = fig["perceptors"][name]
        p = e.get("perceive")
        hit = "-" if p is None else f"{_pct(p['hit_rate'])} ({p['hits']}/{p['answerable']})"
        succ = e.get("success", {})
        calls = succ.get("plain", {}).get("calls") or {}
        at_run = f"{_pct(calls['top_hit'])} / {_pct(calls['complete'])} (n={calls['answerable']})" \
            if calls.get("answerable") else "-"
        lines.append(f"| {name} | {hit} | {at_run} | {_pct(succ.get('plain', {}).get('average'))} | "
                     f"{_pct(succ.get('enriched', {}).get('average'))} |")
    if "oracle_success" in fig:
        o = fig["oracle_success"]
        lines.append(f"| oracle | 100 (by construction) | 100 | {_pct(o.get('plain'))} | {_pct(o.get('enriched'))} |")
    levels = sorted({lv for n in names for lv in fig["perceptors"][n].get("success", {}).get("plain", {})
                     .get("levels", {})})
    if levels:
        lines += ["", "Success % per level, plain instructions (n = episodes):", "",
                  "| perceptor | " + " | ".join(levels) + " |", "|---|" + "---:|" * len(levels)]
        for name in names:
            lv = fig["perceptors"][name]["success"]["plain"]["levels"]
            lines.append(f"| {name} | " + " | ".join(
                f"{_pct(lv[x]['average'])} (n={lv[x]['episodes']})" if x in lv else "-" for x in levels) + " |")
        if fig.get("oracle_levels"):
            lines.append("| oracle | " + " | ".join(_pct(fig["oracle_levels"].get(x)) for x in levels) + " |")
    for key, b in PAIRED:
        if fig.get(key):
            lines += ["", f"Paired on the same episodes (`ramp-lite compare ramp/gcmp ramp/{b}`): " + "; ".join(
                f"{v}: only gcmp won {r['only gcmp']}, only {b} {r[f'only {b}']} of {r['episodes']} "
                f"(sign test p = {r['p_value']:.3f})" for v, r in fig[key].items()) + "."]
    misses = {n: fig["perceptors"][n]["perceive"].get("misses") for n in names if "perceive" in fig["perceptors"][n]}
    if any(misses.values()):
        lines += ["", "Missed suite queries by what the top box was (`perception.md` lists each): " + "; ".join(
            f"{n}: " + ", ".join(f"{k} {v}" for k, v in sorted(m.items())) for n, m in misses.items() if m) + "."]
    seconds = fig["stage_seconds"]
    lines += ["", "Stage times: " + ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items() if v is not None)
              + f"; total {sum(v for v in seconds.values() if v):.0f} s."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("quickstart", help="a finished `gcmp quickstart --out` folder")
    args = parser.parse_args(argv)
    qs = Path(args.quickstart)
    if not (qs / "quickstart.yaml").is_file():
        print(f"error: {qs} is not a quick start folder (no quickstart.yaml)", file=sys.stderr)
        return 2
    fig = loop_figures(qs)
    print(markdown(fig))
    g, n = fig["perceptors"].get("gcmp", {}), fig["perceptors"].get("name-only", {})
    ratios = {}
    for rival in BASELINES:
        r, tag = fig["perceptors"].get(rival, {}), rival.replace("-", "_")
        for v in ("plain", "enriched"):
            if v in g.get("success", {}) and v in r.get("success", {}):
                ratios[f"success_{v}_gcmp_minus_{tag}"] = g["success"][v]["average"] - r["success"][v]["average"]
    if "perceive" in g and "perceive" in n and n["perceive"]["hit_rate"]:
        ratios["perceive_gcmp_over_name_only"] = g["perceive"]["hit_rate"] / n["perceive"]["hit_rate"]
    print(json.dumps({**ratios, "figures": fig}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
