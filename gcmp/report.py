"""The quick start's report: dataset, training, perception, end-to-end success, provenance.

Written as Markdown (`report.md`) from the stages' own outputs and rendered to
`report.html` with markdown-it, styled like `gcmp-eval report`. Images are linked
relative to the report, so the folder can be moved or served as it is.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from gcmp.config import to_dict
from gcmp.io import atomic_path, atomic_write_text

if TYPE_CHECKING:
    from gcmp.quickstart import Quickstart


def _pct(value) -> str:
    return "–" if value is None else f"{100 * value:.1f}"


def _table(headers: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(["---"] + ["---:"] * (len(headers) - 1)) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def training_curves(metrics_path: Path, out: Path) -> dict:
    """Plot training loss and validation figures from metrics.jsonl; returns the last of each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = [json.loads(line) for line in metrics_path.read_text().splitlines() if line.strip()]
    train = [(r["step"], r["loss"]) for r in records if "loss" in r]
    val_keys = sorted({k for r in records for k in r if k.startswith("val_")})
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    if train:
        axes[0].plot(*zip(*train), color="#1f77b4")
    axes[0].set(title="training loss", xlabel="optimizer step", ylabel="token cross-entropy")
    for key in val_keys:
        points = [(r["step"], r[key]) for r in records if key in r]
        axes[1].plot(*zip(*points), marker="o", label=key)
    axes[1].set(title="validation", xlabel="optimizer step")
    if val_keys:
        axes[1].legend()
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    last = {"loss": train[-1][1] if train else None, "steps": train[-1][0] if train else 0}
    for key in val_keys:
        last[key] = next(r[key] for r in reversed(records) if key in r)
    return last


def _dataset_section(qs: "Quickstart") -> list[str]:
    from gcmp.data_gen.reader import available_splits, load_coco

    rows = []
    for split in available_splits(qs.data):
        coco = load_coco(qs.data, split)
        refs = coco["refs"]
        types = {t: sum(1 for r in refs if r["type"] == t) for t in ("simple", "attribute", "spatial", "knowledge")}
        rows.append([split, len(coco["images"]), len(refs), sum(1 for r in refs if not r["ann_ids"]),
                     sum(1 for r in refs if len(r["ann_ids"]) > 1), *types.values()])
    return ["## Dataset", "",
            f"`gcmp-data generate` with `{qs.cfg.data_config}`, seed {qs.cfg.seed}: folder `data/` "
            "(dataset card `data/README.md`, format in gcmp's `docs/dataset_format.md`).", "",
            _table(["split", "scenes", "expressions", "no-target", "multi-target", "simple", "attribute",
                    "spatial", "knowledge"], rows),
            "![dataset preview](data/preview.png)", ""]


def _training_section(qs: "Quickstart") -> list[str]:
    last = training_curves(qs.train / "metrics.jsonl", qs.out / "training.png")
    figures = ", ".join(f"{k} {v:.3f}" for k, v in last.items() if k != "steps" and v is not None)
    return ["## Training", "",
            f"`gcmp-train --config {qs.cfg.train_config}` "
            + " ".join(f"`{o}`" for o in qs.cfg.train_overrides)
            + f": {last['steps']} optimizer steps; last {figures}. Checkpoint: `train/final/`.", "",
            "![training curves](training.png)", ""]


def _perception_section(qs: "Quickstart") -> list[str]:
    from gcmp.eval.report import md_table, breakdown_table, load_metrics, split_table, table6

    names = ["gcmp", "name-only", "random-object"]
    entries = load_metrics([qs.eval / f"{n}-metrics.json" for n in names], names)
    limit = f" (the first {qs.cfg.eval_limit} expressions of each test split)" if qs.cfg.eval_limit else ""
    out = ["## Perception", "",
           f"COCO box AP (pycocotools, each expression its own image){limit}; `name-only` knows object, color "
           "and category words and has perfect boxes, `random-object` picks a visible object. "
           "Full perception report with examples: [eval/report/report.html](eval/report/report.html).", ""]
    for table in (table6(entries), breakdown_table(entries, "by_type", "By reference type",
                                                   ("simple", "attribute", "spatial", "knowledge")),
                  split_table(entries)):
        out += [md_table(table).replace("## ", "### ", 1), ""]
    out += ["![mAP by type](eval/report/bars.png)", ""]
    return out


def _ramp_section(qs: "Quickstart") -> list[str]:
    summaries = {}
    for folder in sorted(p for p in qs.ramp.iterdir() if (p / "results.json").is_file()):
        summaries[folder.name] = json.loads((folder / "results.json").read_text())["summary"]
    order = [n for n in ("oracle", "name-only", "gcmp") if n in summaries]
    variants = [v for v in ("plain", "enriched") if all(v in summaries[n] for n in order)]
    headers = ["task"] + [f"{n} {v}" for n in order for v in variants]
    tasks = list(dict.fromkeys(t for n in order for v in variants for t in summaries[n][v]["tasks"]))
    rows = [[t] + [_pct(summaries[n][v]["tasks"].get(t, {}).get("success")) for n in order for v in variants]
            for t in tasks]
    rows.append(["**average**"] + [f"**{_pct(summaries[n][v]['average'])}**" for n in order for v in variants])
    rows.append(["retrieval top-1 task accuracy"] + [_pct(summaries[n][v]["retrieval_top1"]) for n in order
                                                     for v in variants])
    rows.append(["retrieval recall@k"] + [_pct(summaries[n][v]["retrieval_recall"]) for n in order for v in variants])
    out = ["## End-to-end task success (ramp_lite)", "",
           f"`ramp-lite run` with the template generator, {qs.cfg.ramp_episodes} episodes per task, level and "
           "instruction variant, success % per perceptor (oracle = simulator ground truth, name-only = "
           "closed-vocabulary perception, gcmp = the model trained above).", "",
           *_level_section(summaries, order, variants),
           "### Per task (all levels)", "", _table(headers, rows), *_perceive_section(qs)]
    ablation = qs.ramp / "ablate" / "ablation.md"
    if ablation.is_file():
        body = ablation.read_text().split("\n", 1)[1]  # drop its top-level title
        out += ["## Planner ablations (paper Tables 4–5)", "",
                f"`ramp-lite ablate`, oracle perceptor, {qs.cfg.ablate_episodes} episodes per task and variant.",
                body.replace("\n### ", "\n#### ").replace("\n## ", "\n### ")]
    return out


def _level_section(summaries: dict, order: list[str], variants: list[str]) -> list[str]:
    """VIMA-Bench's levels in the layout of the paper's Table 1, one row per perceptor and variant."""
    from ramp_lite.tables import level_table

    rows = [(n, "template", v, summaries[n][v]) for n in order for v in variants if "levels" in summaries[n][v]]
    if not rows:
        return []
    return ["### Levels (layout of the paper's Table 1)", "",
            "VIMA-Bench's generalization levels: L1 placement, L2 combinations, L3 novel objects, L4 novel tasks "
            "(no demonstration of the task in the codebase); success % = mean over the level's tasks, n = episodes. "
            "The paper reports RoboMP2 89.0 / 85.9 / 86.8 / 68.0 (average 82.4) on VIMA-Bench itself.", "",
            level_table(rows), ""]


def _perceive_section(qs: "Quickstart") -> list[str]:
    reports = {}
    for name in ("name-only", "gcmp"):
        path = qs.ramp / "perceive" / name / "perception.json"
        if path.is_file():
            reports[name] = json.loads(path.read_text())
    if not reports:
        return []
    tasks = list(dict.fromkeys(t for r in reports.values() for t in r["tasks"]))
    cell = lambda r: "-" if r is None or r["hit_rate"] is None else f"{_pct(r['hit_rate'])} ({r['hits']}/{r['answerable']})"
    rows = [[t] + [cell(r["tasks"].get(t)) for r in reports.values()] for t in tasks]
    rows.append(["**all**"] + [f"**{cell(r['all'])}**" for r in reports.values()])
    return ["", "### Perception on the task suite's own queries", "",
            "`ramp-lite perceive`: the object queries of the planned programs, each perceptor's top box on the "
            "episode's first frame against the ground truth (hit: IoU >= 0.5), % (hits/queries). Task success "
            "needs every query of an episode right.", "",
            _table(["task"] + list(reports), rows)]


def _provenance_section(qs: "Quickstart") -> list[str]:
    from gcmp.quickstart import versions

    stages = {}
    for marker in sorted((qs.out / ".stages").glob("*.json")):
        stages[marker.stem] = json.loads(marker.read_text())
    rows = [[name, f"{s['seconds']:.0f}", s["summary"]] for name, s in stages.items()]
    data_cfg = (qs.data / "config.yaml").read_text() if (qs.data / "config.yaml").is_file() else ""
    train_cfg = (qs.train / "config.yaml").read_text() if (qs.train / "config.yaml").is_file() else ""
    return ["## Provenance", "", _table(["stage", "seconds", "summary"], rows),
            "Versions:", "", "```yaml", yaml.safe_dump(versions(), sort_keys=False).rstrip(), "```", "",
            "Quick start config:", "", "```yaml", yaml.safe_dump(to_dict(qs.cfg), sort_keys=False).rstrip(), "```", "",
            "<details><summary>Data config</summary>", "", "```yaml", data_cfg.rstrip(), "```", "", "</details>", "",
            "<details><summary>Training config</summary>", "", "```yaml", train_cfg.rstrip(), "```", "",
            "</details>", ""]


def write_quickstart_report(qs: "Quickstart") -> Path:
    """Write OUT/report.md and OUT/report.html from the finished stages; returns the HTML path."""
    from markdown_it import MarkdownIt

    from gcmp.eval.report import CSS

    sections = ["# gcmp quick start report", "",
                "Dataset generated, tiny GCMP trained on CPU, evaluated against baselines, and used as the "
                "perceptor of ramp_lite's planner in simulation — all by `gcmp quickstart`.", ""]
    for part in (_dataset_section, _training_section, _perception_section, _ramp_section, _provenance_section):
        sections += part(qs)
    markdown = "\n".join(sections)
    atomic_write_text(qs.out / "report.md", markdown)
    body = MarkdownIt("commonmark", {"html": True}).enable("table").render(markdown)
    page = ("<!doctype html><html><head><meta charset='utf-8'><title>gcmp quick start report</title>"
            f"<style>{CSS}\nh3 {{ text-transform: none; }} img {{ max-width: 100%; }} pre {{ background: #f6f7f9; padding: 8px; overflow-x: auto; }}"
            f"</style></head><body>\n{body}\n</body></html>\n")
    path = qs.out / "report.html"
    atomic_write_text(path, page)
    return path

