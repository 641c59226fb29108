"""The quick start's report: dataset, training, perception, end-to-end success, provenance.

Each section is a small function of the finished `Quickstart` returning report blocks
(Markdown text, `Table`s, `Html`; gcmp.report_page), written as `report.md` and rendered
to `report.html`. Images are linked relative to the report, so the folder can be moved or
served as it is. A new section is one more function in `SECTIONS`.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import yaml

from gcmp.config import to_dict
from gcmp.io import atomic_path, atomic_write_text
from gcmp.report_page import Block, Html, Table, render_html, render_markdown

if TYPE_CHECKING:
    from gcmp.quickstart import Quickstart

# name-only knowing only the words of the quick start's training split (`gcmp-eval baseline --known-from`,
# ramp_lite's `name-only:DATA`): the closed vocabulary of a detector trained on GCMP's data
TRAINED_NAME_ONLY = "name-only-trained"
PERCEPTORS = ("gcmp", "name-only", TRAINED_NAME_ONLY, "random-object")  # the perception stage's, in report order
BASELINES = ("name-only", TRAINED_NAME_ONLY)  # GCMP's rivals in the planner
GALLERY_PER_TYPE = 1  # right and wrong examples of each type on the main page


def _pct(value) -> str:
    return "–" if value is None else f"{100 * value:.1f}"


def plural(n: int, word: str) -> str:
    """`1 episode`, `5 episodes`."""
    return f"{n:,} {word}" if n == 1 else f"{n:,} {word}s"


def duration(seconds: float) -> str:
    """`45 s`, `3 min 05 s`, `1 h 02 min`."""
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


def training_figure(records: list[dict]):
    """Training loss, validation loss and validation accuracy of metrics.jsonl records, one axis
    each (a loss near 7 and an accuracy in [0, 1] share no scale), every axis over the whole run."""
    from matplotlib.figure import Figure

    train = [(r["step"], r["loss"]) for r in records if "loss" in r]
    val_keys = sorted({k for r in records for k in r if k.startswith("val_")})
    loss_keys = [k for k in val_keys if "loss" in k]
    score_keys = [k for k in val_keys if k not in loss_keys]
    last_step = max([r["step"] for r in records if "step" in r], default=1)
    fig = Figure(figsize=(11, 3.2))
    axes = fig.subplots(1, 3)
    if train:
        axes[0].plot(*zip(*train), color="#1f77b4")
    axes[0].set(title="training loss", ylabel="token cross-entropy")
    panels = ((axes[1], loss_keys, "validation loss", "token cross-entropy"),
              (axes[2], score_keys, "validation accuracy", "fraction right"))
    for ax, keys, title, ylabel in panels:
        for key in keys:
            points = [(r["step"], r[key]) for r in records if key in r]
            ax.plot(*zip(*points), marker="o", label=key, clip_on=False)
        if keys:
            ax.legend(fontsize=8, frameon=False)
        else:
            ax.text(0.5, 0.5, "no validation records", ha="center", va="center", transform=ax.transAxes, color="#888")
        ax.set(title=title, ylabel=ylabel)
    axes[2].set_ylim(0, 1)
    for ax in axes:
        ax.set_xlim(0, last_step * 1.05)  # a single point sits at its step, not in a range of its own
        ax.set_xlabel("optimizer step")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def training_curves(metrics_path: Path, out: Path) -> dict:
    """Plot metrics.jsonl into `out` (`training_figure`); returns the last value of each figure."""
    records = [json.loads(line) for line in metrics_path.read_text().splitlines() if line.strip()]
    with atomic_path(out) as tmp:
        training_figure(records).savefig(tmp, format="png", dpi=110)
    train = [(r["step"], r["loss"]) for r in records if "loss" in r]
    last = {"loss": train[-1][1] if train else None, "steps": train[-1][0] if train else 0}
    for key in sorted({k for r in records for k in r if k.startswith("val_")}):
        last[key] = next(r[key] for r in reversed(records) if key in r)
    return last


def _image(path: str, alt: str) -> Html:
    return Html(f"![{alt}]({path})\n", f"<p><img class='plot' src='{html.escape(path)}' alt='{html.escape(alt)}'></p>")


# --- sections -----------------------------------------------------------------------------


def _header_section(qs: "Quickstart") -> list[Block]:
    out: list[Block] = [
        "# gcmp quick start report", "",
        "Dataset generated, tiny GCMP trained on CPU, evaluated against baselines, and used as the "
        "perceptor of ramp_lite's planner in simulation — all by `gcmp quickstart`; every table names "
        "the command and the file it comes from (commands of each stage: Provenance).", ""]
    if qs.cfg.smoke:
        from gcmp.quickstart import train_steps

        text = (f"Smoke run (`gcmp quickstart --smoke`): {plural(qs.cfg.num_scenes, 'scene')} and "
                f"{plural(train_steps(qs.cfg), 'training step')} check that every stage runs. Its figures say "
                "nothing about the model; `gcmp quickstart` makes the real report.")
        from markdown_it import MarkdownIt

        out.append(Html(f"> **{text}**\n", f"<div class='banner'><b>{MarkdownIt().renderInline(text)}</b></div>"))
    return out


def _dataset_section(qs: "Quickstart") -> list[Block]:
    from gcmp.data_gen.reader import available_splits, load_coco

    rows = []
    for split in available_splits(qs.data):
        coco = load_coco(qs.data, split)
        refs = coco["refs"]
        types = {t: sum(1 for r in refs if r["type"] == t) for t in ("simple", "attribute", "spatial", "knowledge")}
        rows.append([split, str(len(coco["images"])), str(len(refs)), str(sum(1 for r in refs if not r["ann_ids"])),
                     str(sum(1 for r in refs if len(r["ann_ids"]) > 1)), *map(str, types.values())])
    return ["## Dataset", "",
            f"`gcmp-data generate` with `{qs.cfg.data_config}` "
            + " ".join(f"`{o}`" for o in qs.cfg.data_overrides)
            + f", seed {qs.cfg.seed}: folder `data/` (dataset card `data/README.md`, format in gcmp's "
            "`docs/dataset_format.md`).", "", _mix_line(qs), "",
            Table("", ["split", "scenes", "expressions", "no-target", "multi-target", "simple", "attribute",
                       "spatial", "knowledge"], rows),
            _image("data/preview.png", "dataset preview")]


def suite_mix_words(suite: dict) -> str:
    """What a data config's `ramp_suite` section (as saved) changes in the suite's scenes, as words
    to follow its tasks file: ", sweep_without_exceeding 3x as often, 50% after 1-2 random moves
    of the robot"; empty for the suite as it is."""
    words = "".join(f", {name} {f'{w:g}x as often' if w else 'never'}"
                    for name, w in (suite.get("task_weights") or {}).items())
    if suite.get("moved"):
        most = suite.get("max_moves", 2)
        words += f", {100 * suite['moved']:.0f}% after " + ("a random move" if most == 1 else f"1-{most} random moves") \
            + " of the robot"
        into = suite.get("into", 0.5)
        if into != 0.5:
            words += f" ({100 * into:.0f}% of them into a container)"
    return words


def _mix_line(qs: "Quickstart") -> str:
    """The training mix: each scene source's share, from the dataset's saved config."""
    saved = qs.data / "config.yaml"
    cfg = yaml.safe_load(saved.read_text()) if saved.is_file() else {}
    sources = cfg.get("sources") or {"random": 1.0}
    total = sum(sources.values())
    suite = cfg.get("ramp_suite") or {}
    extras = suite_mix_words(suite)
    described = {"random": "random scenes of the scene randomizer ({w}x{h} px)".format(
                     w=cfg.get("render", {}).get("width", "?"), h=cfg.get("render", {}).get("height", "?")),
                 "ramp_suite": "scenes of the ramp_lite task suite as its environment renders them "
                               f"({suite.get('tasks_file') or 'configs/ramp/tasks.yaml'}{extras}; "
                               "test split `test_suite`)"}
    parts = [f"{100 * w / total:.0f}% {described.get(name, name)}" for name, w in sources.items() if w > 0]
    return "Training mix: " + "; ".join(parts) + "."


def _training_section(qs: "Quickstart") -> list[Block]:
    last = training_curves(qs.train / "metrics.jsonl", qs.out / "training.png")
    figures = ", ".join(f"{k} {v:.3f}" for k, v in last.items() if k != "steps" and v is not None)
    return ["## Training", "",
            f"`gcmp-train --config {qs.cfg.train_config}` "
            + " ".join(f"`{o}`" for o in qs.cfg.train_overrides)
            + f": {plural(last['steps'], 'optimizer step')}; last {figures} (`train/metrics.jsonl`). "
            "Checkpoint: `train/final/`" + (
                "; evaluation and the planner use `train/predict/`, the same weights with "
                + ", ".join(f"`{o}`" for o in qs.cfg.predict_overrides) if qs.cfg.predict_overrides else "")
            + ".", "",
            _image("training.png", "training curves")]


def _perception_section(qs: "Quickstart") -> list[Block]:
    from gcmp.eval.report import breakdown_table, cards_block, gallery, load_metrics, split_table, table6
    from gcmp.data_gen.templates import TYPES

    names = [n for n in PERCEPTORS if (qs.eval / f"{n}-metrics.json").is_file()]  # a quick start before name-only-trained has 3
    entries = load_metrics([qs.eval / f"{n}-metrics.json" for n in names], names)
    limit = f" (the first {qs.cfg.eval_limit} expressions of each test split)" if qs.cfg.eval_limit else ""
    out: list[Block] = [
        "## Perception", "",
        f"`gcmp-eval score`: COCO box AP (pycocotools, each expression its own image){limit}, % "
        "(`eval/<perceptor>-metrics.json`); `name-only` knows object, color and category words and has "
        "perfect boxes, "
        + ("`name-only-trained` is the same knowing only the words of the training split's objects (not the "
           "held-out ones), " if TRAINED_NAME_ONLY in names else "")
        + "`random-object` picks a visible object. Full perception report with every "
        "breakdown and more examples: [eval/report/report.html](eval/report/report.html).", "",
        table6(entries),
        breakdown_table(entries, "by_type", "By reference type", TYPES),
        split_table(entries),
        _image("eval/report/bars.png", "mAP by type")]
    examples = gallery(entries[:1], qs.data, "test", [qs.eval / "gcmp-test.jsonl"], qs.out, GALLERY_PER_TYPE,
                       right_and_wrong=True)
    if examples:
        out += ["### GCMP examples, right and wrong", "",
                "From `test`: per reference type one expression GCMP answers exactly right and one it gets "
                "wrong, where it has one of each.", "",
                cards_block(examples)]
    return out


def _loop_section(qs: "Quickstart") -> list[Block]:
    """Each perceptor on the dataset's splits, on the task suite's own queries, and in the planner."""
    rows = []
    for name in ("gcmp", *BASELINES):
        if name == TRAINED_NAME_ONLY and not (qs.ramp / name / "results.json").is_file():
            continue  # a quick start from before it
        metrics = qs.eval / f"{name}-metrics.json"
        by_split = json.loads(metrics.read_text()).get("by_split", {}) if metrics.is_file() else {}
        perceive = qs.ramp / "perceive" / name / "perception.json"
        hit = json.loads(perceive.read_text())["all"] if perceive.is_file() else None
        results = qs.ramp / name / "results.json"
        summary = json.loads(results.read_text())["summary"] if results.is_file() else {}
        rows.append([name]
                    + [_pct(by_split.get(s, {}).get(k)) for s in ("test", "test_suite") for k in ("acc@0.5", "mAP@0.5")]
                    + ["–" if hit is None else f"{_pct(hit['hit_rate'])} ({hit['hits']}/{hit['answerable']})"]
                    + [_pct(summary.get(v, {}).get("average")) for v in ("plain", "enriched")])
    return ["## From the dataset to the planner", "",
            "The same perceptors on the dataset's `test` split (random scenes), on `test_suite` (the task "
            "suite's scenes, every kind of expression), on the object queries the planner's programs ask "
            "(`ramp-lite perceive`, first frames, hit: IoU >= 0.5) and as the planner's perceptor (task "
            "success, average over tasks); `eval/<perceptor>-metrics.json`, "
            "`ramp/perceive/<perceptor>/perception.json`, `ramp/<perceptor>/results.json`."
            + (" name-only-trained does not run `perceive`: its level-L1 queries name nothing the mix holds out of "
               "training, so it answers them as name-only." if any(r[0] == TRAINED_NAME_ONLY for r in rows) else ""), "",
            Table("", ["perceptor", "test acc@0.5", "test mAP@0.5", "test_suite acc@0.5", "test_suite mAP@0.5",
                       "suite queries hit %", "success plain %", "success enriched %"], rows)]


def _ramp_section(qs: "Quickstart") -> list[Block]:
    summaries = {}
    for folder in sorted(p for p in qs.ramp.iterdir() if (p / "results.json").is_file()):
        summaries[folder.name] = json.loads((folder / "results.json").read_text())["summary"]
    order = [n for n in ("oracle", *BASELINES, "gcmp") if n in summaries]
    variants = [v for v in ("plain", "enriched") if all(v in summaries[n] for n in order)]
    tasks = list(dict.fromkeys(t for n in order for v in variants for t in summaries[n][v]["tasks"]))

    def cell(task: dict | None) -> str:
        if task is None or task.get("success") is None:
            return "–"
        return f"{_pct(task['success'])} ({round(task['success'] * task['episodes'])}/{task['episodes']})"

    def total(summary: dict) -> str:
        played = [t for t in summary["tasks"].values() if t.get("success") is not None]
        wins = sum(round(t["success"] * t["episodes"]) for t in played)
        return f"{wins}/{sum(t['episodes'] for t in played)}"

    per_task = []  # one table per instruction variant, a column per perceptor (four fit 800 px this way)
    for v in variants:
        rows = [[t] + [cell(summaries[n][v]["tasks"].get(t)) for n in order] for t in tasks]
        rows.append(["**average**"] + [f"**{_pct(summaries[n][v]['average'])} ({total(summaries[n][v])})**"
                                       for n in order])
        rows.append(["retrieval top-1 task accuracy"] + [_pct(summaries[n][v]["retrieval_top1"]) for n in order])
        rows.append(["retrieval recall@k"] + [_pct(summaries[n][v]["retrieval_recall"]) for n in order])
        per_task += [f"### Per task (all levels), {v} instructions", "", Table("", ["task", *order], rows)]
    episodes = plural(qs.cfg.ramp_episodes, "episode")
    out: list[Block] = [
        "## End-to-end task success (ramp_lite)", "",
        f"`ramp-lite run` with the template generator, {episodes} per task, level and instruction variant: "
        "success % (successes/episodes) per perceptor (oracle = simulator ground truth, name-only = "
        "closed-vocabulary perception with perfect boxes, knowing every object's words, "
        + ("name-only-trained = the same knowing only the training split's, so not level L3's novel objects, "
           if TRAINED_NAME_ONLY in order else "")
        + "gcmp = the model trained above); `ramp/<perceptor>/results.json`.", "",
        *_level_section(summaries, order, variants), *per_task, *_paired_section(qs), *_perceive_section(qs)]
    ablation = qs.ramp / "ablate" / "ablation.md"
    if ablation.is_file():
        body = ablation.read_text().split("\n", 1)[1]  # drop its top-level title
        from gcmp.quickstart import suite_tasks

        n_tasks = len(suite_tasks(qs.cfg))
        out += ["## Planner ablations (paper Tables 4–5)", "",
                f"`ramp-lite ablate`, oracle perceptor, {plural(qs.cfg.ablate_episodes, 'episode')} per task and "
                f"variant: each cell averages {plural(n_tasks, 'task')} × {plural(qs.cfg.ablate_episodes, 'episode')}"
                " (`ramp/ablate/ablation.json`).",
                body.replace("\n### ", "\n#### ").replace("\n## ", "\n### ")]
    return out


def _level_section(summaries: dict, order: list[str], variants: list[str]) -> list[Block]:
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


def _paired_section(qs: "Quickstart") -> list[Block]:
    """GCMP against each name-only on the same episodes (`ramp_lite.compare`): who alone won which, the sign test."""
    from ramp_lite.compare import compare_runs, load_run

    gcmp = qs.ramp / "gcmp" / "results.json"
    rivals = [n for n in BASELINES if (qs.ramp / n / "results.json").is_file()]
    if not gcmp.is_file() or not rivals:
        return []
    rows, lost, ours = [], [], load_run(gcmp)
    for rival in rivals:
        report = compare_runs(ours, load_run(qs.ramp / rival / "results.json"), ("gcmp", rival))
        for variant, v in report["variants"].items():
            c = v["counts"]
            rows.append([rival, variant, str(v["episodes"]), _pct(v["success"]["gcmp"]), _pct(v["success"][rival]),
                         str(c["both"]), str(c["only gcmp"]), str(c[f"only {rival}"]), str(c["neither"]),
                         f"{v['p_value']:.3f}"])
            if rival == "name-only":
                lost += [[variant, d["task"], d["level"], str(d["seed"]), d["won_by"], d["loser_reason"] or "–",
                          ", ".join(d["loser_missed"]) or "–"] for d in v["discordant"]]
    return ["### GCMP against name-only, episode by episode", "",
            "The same episodes, paired (`ramp-lite compare ramp/gcmp ramp/<rival>`): how many both, only one or "
            "neither perceptor won, and the exact two-sided sign test of those only one won (p: the chance of a split "
            "at least this uneven if neither were better). Below, each episode only GCMP or only name-only won, with "
            "the loser's failure and the perception calls whose answer missed.", "",
            Table("", ["against", "instructions", "episodes", "gcmp %", "rival %", "both", "only gcmp", "only rival",
                       "neither", "p"], rows),
            Table("", ["instructions", "task", "level", "seed", "won by", "the loser's failure",
                       "the loser's missed calls"], lost, fold_after=10)]


def _perceive_section(qs: "Quickstart") -> list[Block]:
    reports = {}
    for name in ("name-only", "gcmp"):
        path = qs.ramp / "perceive" / name / "perception.json"
        if path.is_file():
            reports[name] = json.loads(path.read_text())
    if not reports:
        return []
    tasks = list(dict.fromkeys(t for r in reports.values() for t in r["tasks"]))
    cell = lambda r: "–" if r is None or r["hit_rate"] is None else f"{_pct(r['hit_rate'])} ({r['hits']}/{r['answerable']})"
    rows = [[t] + [cell(r["tasks"].get(t)) for r in reports.values()] for t in tasks]
    rows.append(["**all**"] + [f"**{cell(r['all'])}**" for r in reports.values()])
    blocks = ["### Perception on the task suite's own queries", "",
              "`ramp-lite perceive`: the object queries of the planned programs, each perceptor's top box on the "
              "episode's first frame against the ground truth (hit: IoU >= 0.5), % (hits/queries); "
              "`ramp/perceive/<perceptor>/perception.json`. Task success needs every query of an episode right.", "",
              Table("", ["task"] + list(reports), rows)]
    misses = [(t, m) for t, r in reports.get("gcmp", {}).get("tasks", {}).items() for m in r["failed"]]
    if misses:
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(reports["gcmp"]["all"].get("misses", {}).items()))
        blocks += ["", f"GCMP's misses, what was wanted and what its top box was ({kinds}):", "",
                   Table("", ["task", "seed", "query", "expected", "got"],
                         [[t, str(m["seed"]), m["query"], ", ".join(m.get("expected", [])) or "–", m.get("got", "–")]
                          for t, m in misses], fold_after=10)]
    return blocks


def _provenance_section(qs: "Quickstart") -> list[Block]:
    from gcmp.quickstart import STAGES, versions

    stages = {name: qs.marker(name) for name in STAGES if qs.marker(name) is not None}
    cpu = lambda s: f"{s['cpu_seconds']:.0f}" if s.get("cpu_seconds") is not None else "–"
    rows = [[name, duration(s["seconds"]), cpu(s), s["summary"]] for name, s in stages.items()]
    total_cpu = [s["cpu_seconds"] for s in stages.values() if s.get("cpu_seconds") is not None]
    rows.append(["**total**", f"**{duration(sum(s['seconds'] for s in stages.values()))}**",
                 f"**{sum(total_cpu):.0f}**" if len(total_cpu) == len(stages) else "–", ""])
    commands = []
    for name, s in stages.items():
        commands += [f"# {name}"] + list(s.get("commands", []))
    data_cfg = (qs.data / "config.yaml").read_text() if (qs.data / "config.yaml").is_file() else ""
    train_cfg = (qs.train / "config.yaml").read_text() if (qs.train / "config.yaml").is_file() else ""
    fence = lambda lang, text: ["", f"```{lang}", text.rstrip(), "```", ""]
    return ["## Provenance", "",
            "Stages in run order (`.stages/<stage>.json`; this report's own stage is written after it): wall "
            "time, and CPU-seconds of the stage's commands.", "",
            Table("", ["stage", "time", "CPU-s", "summary"], rows),
            "Versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()) + ".", "",
            "<details><summary>Commands, in run order (their output: <code>logs/</code>)</summary>",
            *fence("bash", "\n".join(commands)), "</details>", "",
            "<details><summary>Quick start config (<code>quickstart.yaml</code>)</summary>",
            *fence("yaml", yaml.safe_dump(to_dict(qs.cfg), sort_keys=False)), "</details>", "",
            "<details><summary>Data config (<code>data/config.yaml</code>)</summary>", *fence("yaml", data_cfg),
            "</details>", "",
            "<details><summary>Training config (<code>train/config.yaml</code>)</summary>", *fence("yaml", train_cfg),
            "</details>", ""]


SECTIONS: tuple[Callable[["Quickstart"], list[Block]], ...] = (
    _header_section, _dataset_section, _training_section, _perception_section, _loop_section, _ramp_section,
    _provenance_section)


def write_quickstart_report(qs: "Quickstart") -> Path:
    """Write OUT/report.md and OUT/report.html from the finished stages; returns the HTML path."""
    blocks: list[Block] = []
    for section in SECTIONS:
        blocks += section(qs)
        blocks.append("")
    atomic_write_text(qs.out / "report.md", render_markdown(blocks, level=3))
    path = qs.out / "report.html"
    atomic_write_text(path, render_html(blocks, "gcmp quick start report", level=3))
    return path
