"""Benchmark reports: `report.md` and `report.html` from one or more metrics files.

The report holds the paper's Table 6 layout (simple vs complex perception,
mAP@0.3/0.5/0.75, one row per perceptor), an overall table, per-type, per-split and
per-relation tables, a bar plot, and, given the dataset and prediction files, a
gallery of examples per reference type with ground-truth (green) and predicted (red)
boxes. Values are percentages; "–" marks a metric a subset cannot measure.
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure  # the object API renders with Agg and never needs a display
from PIL import Image, ImageDraw

from gcmp.data_gen.reader import load_split
from gcmp.data_gen.templates import TYPES
from gcmp.errors import GcmpError
from gcmp.io import read_json
from gcmp.eval.metrics import MAP_KEYS, pair_predictions, per_expression
from gcmp.eval.predictions import read_predictions
from gcmp.eval.references import RefTruth, load_truth
from gcmp.io import atomic_path, atomic_write_text

SUMMARY_KEYS = ("mAP@0.3", "mAP@0.5", "mAP@0.75", "acc@0.5", "no_target_acc", "f1_1@0.5", "point_acc")
GT_COLOR, PRED_COLOR = (40, 200, 70), (230, 40, 40)
GALLERY_SIZE = 288  # pixels of the longer image side in the gallery


@dataclass
class Table:
    """A report table: `groups` is an optional header row of (label, column span)."""

    title: str
    headers: list[str]
    rows: list[list[str]]
    groups: list[tuple[str, int]] | None = None
    note: str = ""


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f}"


def load_metrics(paths: Sequence[str | os.PathLike], names: Sequence[str] | None) -> list[tuple[str, dict]]:
    """(name, metrics) per metrics file; names default to the file stems."""
    if names is not None and len(names) != len(paths):
        raise GcmpError(f"--names has {len(names)} names for {len(paths)} metrics files")
    entries = []
    for i, path in enumerate(paths):
        path = Path(path)
        metrics = read_json(path, "metrics file")
        if "overall" not in metrics or "by_group" not in metrics:
            raise GcmpError(f"{path} is not a gcmp-eval metrics file (no 'overall' / 'by_group')")
        entries.append((names[i] if names else path.stem, metrics))
    return entries


def _bold_best(rows: list[list[str]], first_col: int) -> list[list[str]]:
    """Mark the best value of each numeric column with ** (turned into <b> in HTML)."""
    if len(rows) < 2:
        return rows
    for c in range(first_col, len(rows[0])):
        values = [float(r[c]) if r[c] not in ("–", "") else None for r in rows]
        known = [v for v in values if v is not None]
        if known and max(known) > min(known):
            for r, v in zip(rows, values):
                if v == max(known):
                    r[c] = f"**{r[c]}**"
    return rows


def table6(entries: list[tuple[str, dict]]) -> Table:
    """The paper's Table 6: simple vs complex perception at mAP@0.3/0.5/0.75."""
    rows = []
    for name, m in entries:
        row = [name]
        for group in ("simple", "complex"):
            sub = m["by_group"].get(group, {})
            row += [_pct(sub.get(k)) for k in MAP_KEYS]
        rows.append(row)
    headers = ["Perceptor"] + list(MAP_KEYS) * 2
    return Table("Simple vs complex perception (layout of the paper's Table 6)", headers,
                 _bold_best(rows, 1), groups=[("", 1), ("Simple perception", 3), ("Complex perception", 3)])


def overall_table(entries: list[tuple[str, dict]]) -> Table:
    """Every overall metric, one row per perceptor."""
    keys = [k for k in SUMMARY_KEYS if any(k in m["overall"] for _, m in entries)]
    rows = [[name, str(m["overall"]["n_expressions"])] + [_pct(m["overall"].get(k)) for k in keys]
            for name, m in entries]
    splits = sorted({s for _, m in entries for s in m.get("splits", [])})
    return Table("Overall", ["Perceptor", "n"] + keys, _bold_best(rows, 2),
                 note=f"Split(s): {', '.join(splits)}; score threshold {entries[0][1].get('score_threshold')}.")


def breakdown_table(entries: list[tuple[str, dict]], section: str, title: str, order: Sequence[str] = ()) -> Table:
    """Rows (subset, perceptor) of a breakdown section (`by_type`, `by_split`, `by_relation`)."""
    subsets = {k for _, m in entries for k in m.get(section, {})}
    names = sorted(subsets, key=lambda k: (order.index(k) if k in order else len(order), k))
    keys = ["mAP@0.3", "mAP@0.5", "mAP@0.75", "acc@0.5", "no_target_acc", "f1_1@0.5"]
    rows = []
    for subset in names:
        for name, m in entries:
            sub = m.get(section, {}).get(subset)
            if sub is not None:
                rows.append([subset, name, str(sub["n_expressions"])] + [_pct(sub.get(k)) for k in keys])
    return Table(title, ["Subset", "Perceptor", "n"] + keys, rows)


def split_table(entries: list[tuple[str, dict]]) -> Table:
    """Per split: from `by_split` when a file scored several splits, else the file's own split."""
    rows = []
    keys = ["mAP@0.3", "mAP@0.5", "mAP@0.75", "acc@0.5", "no_target_acc", "f1_1@0.5"]
    for name, m in entries:
        parts = m.get("by_split") or {", ".join(m.get("splits", ["?"])): m["overall"]}
        for split, sub in parts.items():
            rows.append([split, name, str(sub["n_expressions"])] + [_pct(sub.get(k)) for k in keys])
    rows.sort(key=lambda r: r[0])
    return Table("By split", ["Split", "Perceptor", "n"] + keys, rows)


def bar_plot(entries: list[tuple[str, dict]], path: Path) -> None:
    """Grouped bars: mAP@0.3/0.5/0.75 for simple and complex perception, mAP@0.5 per type."""
    fig = Figure(figsize=(11, 3.8))
    axes = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 2]})
    width = 0.8 / len(entries)
    cats = [(g, k) for g in ("simple", "complex") for k in MAP_KEYS]
    x = np.arange(len(cats))
    for i, (name, m) in enumerate(entries):
        values = [100 * (m["by_group"].get(g, {}).get(k) or 0.0) for g, k in cats]
        axes[0].bar(x + (i - (len(entries) - 1) / 2) * width, values, width, label=name)
    axes[0].set_xticks(x, [f"{g}\n{k}" for g, k in cats], fontsize=8)
    axes[0].set_title("Simple vs complex perception")
    types = [t for t in TYPES if any(t in m["by_type"] for _, m in entries)]
    xt = np.arange(len(types))
    for i, (name, m) in enumerate(entries):
        values = [100 * (m["by_type"].get(t, {}).get("mAP@0.5") or 0.0) for t in types]
        axes[1].bar(xt + (i - (len(entries) - 1) / 2) * width, values, width, label=name)
    axes[1].set_xticks(xt, types, fontsize=9)
    axes[1].set_title("mAP@0.5 by reference type")
    for ax in axes:
        ax.set_ylim(0, 100)
        ax.set_ylabel("%")
        ax.grid(axis="y", alpha=0.3)
        ax.spines[["top", "right"]].set_visible(False)
    axes[0].legend(fontsize=8, frameon=False, ncols=min(len(entries), 4), loc="upper right")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def _pick_examples(truths: list[RefTruth], per_type: int, allowed: set[int]) -> list[int]:
    """Indices (within `allowed`) of up to `per_type` expressions of each type, spread evenly."""
    chosen = []
    for t in TYPES:
        idx = [i for i, r in enumerate(truths) if r.type == t and i in allowed]
        if idx:
            chosen += [idx[int(j)] for j in np.unique(np.linspace(0, len(idx) - 1, min(per_type, len(idx))).round())]
    return chosen


def _draw(image: Image.Image, gt: Sequence[Sequence[float]], pred: Sequence[Sequence[float]]) -> Image.Image:
    scale = GALLERY_SIZE / max(image.size)
    canvas = image.convert("RGB").resize((round(image.width * scale), round(image.height * scale)), Image.NEAREST)
    draw = ImageDraw.Draw(canvas)
    # Ground truth is drawn just outside its box and predictions inside theirs, so both show when they coincide.
    for boxes, color, pad in ((gt, GT_COLOR, 3), (pred, PRED_COLOR, 0)):
        for x1, y1, x2, y2 in boxes:
            left, top = x1 * scale - pad, y1 * scale - pad  # a box under a pixel high or wide stays one pixel
            draw.rectangle([left, top, max(left, x2 * scale - 1 + pad), max(top, y2 * scale - 1 + pad)],
                           outline=color, width=3)
    return canvas


def gallery(
    entries: list[tuple[str, dict]], data_dir: str | os.PathLike, split: str,
    prediction_paths: Sequence[str | os.PathLike] | None, out_dir: Path, per_type: int,
) -> list[dict]:
    """Draw example images into `out_dir/gallery/`; returns one dict per example for the page."""
    truths = load_truth(data_dir, split)
    if prediction_paths and len(prediction_paths) != len(entries):
        raise GcmpError(f"--predictions has {len(prediction_paths)} files for {len(entries)} metrics files")
    perceptors = []
    for (name, m), path in zip(entries, prediction_paths or []):
        preds = read_predictions(path)
        threshold = m.get("score_threshold", 0.5)
        perceptors.append((name, threshold, pair_predictions(truths, preds), per_expression(truths, preds, threshold)))
    ds = load_split(data_dir, split)
    row_of = {sid: i for i, sid in enumerate(ds["scene_id"])}
    (out_dir / "gallery").mkdir(parents=True, exist_ok=True)
    for old in (out_dir / "gallery").glob("*_*_*.png"):  # drawings of an earlier report in this folder
        old.unlink()
    examples = []
    # Examples come from expressions that every perceptor answered (all of them without predictions).
    allowed = {i for i in range(len(truths)) if all(paired[i] is not None for _, _, paired, _ in perceptors)}
    for n, i in enumerate(_pick_examples(truths, per_type, allowed)):
        truth = truths[i]
        image = ds[row_of[truth.scene_id]]["image"]
        panels = []
        for p, (name, threshold, paired, outcome) in enumerate(perceptors or [("ground truth", 0.5, None, None)]):
            pred = paired[i] if paired else None
            boxes = [] if pred is None else [b for b, s in zip(pred.boxes, pred.scores) if s >= threshold]
            if pred is not None and not boxes and pred.boxes and truth.target_boxes:
                boxes = [pred.boxes[int(np.argmax(pred.scores))]]  # show the top box even below threshold
            file = f"gallery/{truth.type}_{n:03d}_{p}.png"
            with atomic_path(out_dir / file) as tmp:
                _draw(image, truth.target_boxes, boxes).save(tmp, format="PNG")
            verdict = None if outcome is None else outcome[i]["f1_exact"]
            panels.append({"name": name, "file": file, "correct": verdict})
        examples.append({"type": truth.type, "relation": truth.relation, "text": truth.text,
                         "scene": f"{truth.scene_id}#{truth.expression_index}",
                         "n_targets": len(truth.target_boxes), "panels": panels})
    return examples


def _is_number(cell: str) -> bool:
    return cell.strip("*").replace(".", "", 1).isdigit() or cell == "–"


def md_table(table: Table) -> str:
    """`table` as Markdown under its `## title` (with its note); grouped columns get the group in their header."""
    headers = table.headers
    if table.groups:
        expanded = [g for g, span in table.groups for _ in range(span)]
        headers = [f"{g} {h}".strip() for g, h in zip(expanded, headers)]
    lines = [f"## {table.title}", ""]
    if table.note:
        lines += [table.note, ""]
    lines.append("| " + " | ".join(headers) + " |")
    numeric = [all(_is_number(r[c]) for r in table.rows) for c in range(len(headers))]
    lines.append("|" + "|".join("---:" if n else "---" for n in numeric) + "|")
    lines += ["| " + " | ".join(r) + " |" for r in table.rows]
    return "\n".join(lines) + "\n"


def _html_cell(text: str) -> str:
    if text.startswith("**"):
        return f"<b>{html.escape(text.strip('*'))}</b>"
    return html.escape(text)


def _html_table(table: Table) -> str:
    out = [f"<h2>{html.escape(table.title)}</h2>"]
    if table.note:
        out.append(f"<p class='note'>{html.escape(table.note)}</p>")
    out.append("<table>")
    if table.groups:
        groups = "".join(f"<th colspan='{s}' class='group'>{html.escape(g)}</th>" for g, s in table.groups)
        out.append(f"<tr>{groups}</tr>")
    text = [not all(_is_number(r[c]) for r in table.rows) for c in range(len(table.headers))]
    cls = [" class='txt'" if t else "" for t in text]
    out.append("<tr>" + "".join(f"<th{cls[c]}>{html.escape(h)}</th>" for c, h in enumerate(table.headers)) + "</tr>")
    for i, row in enumerate(table.rows):
        # A line between blocks of rows that share their first cell (subset tables).
        new_block = i > 0 and len(row) > 1 and text[0] and text[1] and row[0] != table.rows[i - 1][0]
        block = " class='block'" if new_block else ""
        out.append(f"<tr{block}>" + "".join(f"<td{cls[c]}>{_html_cell(v)}</td>" for c, v in enumerate(row)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; color: #1d1d1f;
       max-width: 1120px; margin: 2em auto; padding: 0 1.5em; line-height: 1.45; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; }
h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #e5e5e5; padding-bottom: 0.3em; }
h3 { font-size: 1.05em; margin: 1.4em 0 0.5em; text-transform: capitalize; }
p.note, p.sub { color: #666; font-size: 0.9em; margin: 0.3em 0 0.8em; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0 1em; }
th, td { padding: 5px 12px; border-bottom: 1px solid #eee; text-align: right; white-space: nowrap; }
th { white-space: normal; vertical-align: bottom; }  /* long grouped headers wrap instead of widening the table */
th { background: #f6f7f9; font-weight: 600; }
th.group { text-align: center; border-left: 2px solid #fff; }
td.txt, th.txt { text-align: left; }
tr.block td { border-top: 1px solid #c9ced6; }
tr:hover td { background: #fafbff; }
img.plot { max-width: 100%; border: 1px solid #eee; }
.example { display: flex; gap: 14px; align-items: flex-start; margin: 0 0 14px; padding: 10px;
           border: 1px solid #eee; border-radius: 8px; background: #fcfcfd; }
.example .text { width: 240px; font-size: 0.9em; }
.example .text q { font-weight: 600; }
.panel { text-align: center; font-size: 0.8em; color: #444; }
.panel img { display: block; width: 180px; border-radius: 4px; margin-bottom: 3px; }
.ok { color: #1a8f3c; font-weight: 600; } .bad { color: #c62828; font-weight: 600; }
.legend span { display: inline-block; width: 12px; height: 12px; vertical-align: middle; margin: 0 4px 0 10px; }
"""


def _html_gallery(examples: list[dict]) -> str:
    out = ["<h2>Examples</h2>",
           "<p class='legend'><span style='border:3px solid rgb(40,200,70)'></span>ground truth"
           "<span style='border:3px solid rgb(230,40,40)'></span>prediction (boxes scored at or above the "
           "threshold, else the top box) · ✓ exact: the predicted set equals the targets</p>"]
    for t in TYPES:
        chosen = [e for e in examples if e["type"] == t]
        if not chosen:
            continue
        out.append(f"<h3>{html.escape(t)}</h3>")
        for e in chosen:
            panels = []
            for p in e["panels"]:
                verdict = "" if p["correct"] is None else (
                    "<span class='ok'>✓ exact</span>" if p["correct"] else "<span class='bad'>✗</span>")
                panels.append(f"<div class='panel'><img src='{html.escape(p['file'])}' alt=''>"
                              f"{html.escape(p['name'])} {verdict}</div>")
            out.append(
                f"<div class='example'><div class='text'><q>{html.escape(e['text'])}</q>"
                f"<p class='sub'>{html.escape(e['relation'])} · {e['n_targets']} target(s) · "
                f"{html.escape(e['scene'])}</p></div>"
                + "".join(panels) + "</div>"
            )
    return "\n".join(out)


def _md_gallery(examples: list[dict]) -> str:
    lines = ["## Examples", "", "Ground truth in green, predictions in red.", ""]
    for t in TYPES:
        chosen = [e for e in examples if e["type"] == t]
        if chosen:
            lines += [f"### {t}", ""]
        for e in chosen:
            lines.append(f"- “{e['text']}” ({e['relation']}, {e['n_targets']} target(s), {e['scene']})")
            for p in e["panels"]:
                verdict = "" if p["correct"] is None else (" — exact" if p["correct"] else " — wrong")
                lines.append(f"  - {p['name']}{verdict}: ![]({p['file']})")
        if chosen:
            lines.append("")
    return "\n".join(lines)


def write_report(
    metrics_paths: Sequence[str | os.PathLike], out_dir: str | os.PathLike, names: Sequence[str] | None = None,
    data_dir: str | os.PathLike | None = None, split: str = "test",
    predictions: Sequence[str | os.PathLike] | None = None, examples_per_type: int = 3,
) -> Path:
    """Write `report.md`, `report.html`, `bars.png` and (with `data_dir`) `gallery/` into `out_dir`.

    Returns the path of `report.html`.
    """
    entries = load_metrics(metrics_paths, names)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tables = [
        table6(entries),
        overall_table(entries),
        breakdown_table(entries, "by_type", "By reference type", order=TYPES),
        split_table(entries),
        breakdown_table(entries, "by_relation", "By relation"),
    ]
    bar_plot(entries, out_dir / "bars.png")
    examples = gallery(entries, data_dir, split, predictions, out_dir, examples_per_type) if data_dir else []
    title = "GCMP perception benchmark"
    subtitle = ("Percentages. mAP@T: COCO box AP at IoU T (pycocotools, each expression its own image). "
                "acc@0.5: top-1 box on single-target expressions. no_target_acc: no box above the score threshold "
                "where nothing is referred to. f1_1@0.5: predicted set equals the targets (gRefCOCO F1 = 1).")
    md = [f"# {title}", "", subtitle, ""] + [md_table(t) for t in tables[:1]]
    md += ["![mAP bars](bars.png)", ""] + [md_table(t) for t in tables[1:]]
    if examples:
        md.append(_md_gallery(examples))
    atomic_write_text(out_dir / "report.md", "\n".join(md))
    body = [f"<h1>{title}</h1>", f"<p class='sub'>{html.escape(subtitle)}</p>", _html_table(tables[0]),
            "<img class='plot' src='bars.png' alt='mAP bar plot'>"] + [_html_table(t) for t in tables[1:]]
    if examples:
        body.append(_html_gallery(examples))
    page = (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'><title>{title}</title>"
            f"<style>{CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
    atomic_write_text(out_dir / "report.html", page)
    return out_dir / "report.html"
