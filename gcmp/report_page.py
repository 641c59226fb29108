"""Tables and pages of gcmp's reports (`gcmp-eval report`, the quick start's report).

A report is a list of blocks: Markdown text, a `Table`, or `Html` (one thing written both
ways, e.g. an image gallery). The blocks are written twice: as Markdown (`report.md`) and
as one HTML page (`report.html`) whose tables scroll sideways inside their own box instead
of widening the page, so every table stays readable in a narrow window.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass
from typing import Callable, Sequence, Union


@dataclass
class Table:
    """A report table.

    Args:
        title: heading above the table ("" for none).
        headers: column names.
        rows: cells as text; `**x**` is bold; numeric columns are right-aligned, text left.
        groups: optional header row above `headers` of (label, column span).
        note: a line of text between the heading and the table.
        fold_after: show this many rows; the rest sit behind a `<details>` toggle.
        fold_label: the toggle's text (default "N more rows").
    """

    title: str
    headers: list[str]
    rows: list[list[str]]
    groups: list[tuple[str, int]] | None = None
    note: str = ""
    fold_after: int | None = None
    fold_label: str = ""


@dataclass
class Html:
    """A block written differently in the two formats (an image gallery, a banner)."""

    markdown: str
    html: str


Block = Union[str, Table, Html]

_NUMBER = r"[-+]?\d[\d,]*(\.\d+)?( ?%| s)?"
_DURATION = r"(\d+ h )?(\d+ min )?\d+ (s|min)"
_NUMERIC_CELL = re.compile(rf"[–—-]|{_DURATION}|{_NUMBER}( \({_NUMBER}(/\d[\d,]*)?\))?")


def is_number(cell: str) -> bool:
    """A cell of a numeric column: 12.5, 1,024, 40%, 12 s, 3 min 05 s, 50.0 (2/4), 66.7 (66.7), or a dash."""
    return _NUMERIC_CELL.fullmatch(cell.strip().strip("*").strip()) is not None


def _numeric_columns(table: Table) -> list[bool]:
    return [all(is_number(r[c]) for r in table.rows if c < len(r)) and any(c < len(r) for r in table.rows)
            for c in range(len(table.headers))]


def _visible_rows(table: Table) -> tuple[list[list[str]], list[list[str]]]:
    if table.fold_after is None or len(table.rows) <= table.fold_after:
        return table.rows, []
    return table.rows[:table.fold_after], table.rows[table.fold_after:]


def _fold_label(table: Table, hidden: int) -> str:
    return table.fold_label or f"{hidden} more rows"


# --- Markdown ----------------------------------------------------------------------------


def md_table(table: Table, level: int = 2) -> str:
    """The table as Markdown (grouped headers are joined into each column's name)."""
    headers = table.headers
    if table.groups:
        expanded = [g for g, span in table.groups for _ in range(span)]
        headers = [f"{g} {h}".strip() for g, h in zip(expanded, headers)]
    numeric = _numeric_columns(table)
    align = "|" + "|".join("---:" if n else "---" for n in numeric) + "|"
    lines = [f"{'#' * level} {table.title}", ""] if table.title else []
    if table.note:
        lines += [table.note, ""]

    def body(rows: list[list[str]]) -> list[str]:
        return ["| " + " | ".join(headers) + " |", align] + ["| " + " | ".join(r) + " |" for r in rows]

    shown, hidden = _visible_rows(table)
    lines += body(shown)
    if hidden:
        lines += ["", f"<details><summary>{html.escape(_fold_label(table, len(hidden)))}</summary>", "",
                  *body(hidden), "", "</details>"]
    return "\n".join(lines) + "\n"


def markdown_blocks(markdown: str) -> list[Block]:
    """Split Markdown into text and `Table` blocks (pipe tables), so tables written by other
    tools (ramp-lite's results.md, ablation.md) render like the report's own."""
    blocks: list[Block] = []
    text: list[str] = []
    lines = markdown.splitlines()
    i, fenced = 0, False
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith("```"):
            fenced = not fenced
        is_table = (not fenced and line.lstrip().startswith("|") and i + 1 < len(lines)
                    and re.fullmatch(r"\s*\|?(\s*:?-+:?\s*\|)+\s*:?-*:?\s*", lines[i + 1]) is not None)
        if not is_table:
            text.append(line)
            i += 1
            continue
        if text:
            blocks.append("\n".join(text))
            text = []
        headers = _cells(line)
        i += 2
        rows = []
        while i < len(lines) and lines[i].lstrip().startswith("|"):
            rows.append(_cells(lines[i]))
            i += 1
        blocks.append(Table("", headers, rows))
    if text:
        blocks.append("\n".join(text))
    return blocks


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _split_text(blocks: Sequence[Block]) -> list[Block]:
    """Consecutive text blocks joined, with the pipe tables in them turned into `Table`s."""
    out: list[Block] = []
    text: list[str] = []
    for block in [*blocks, None]:
        if isinstance(block, str):
            text.append(block)
            continue
        if text:
            out += markdown_blocks("\n".join(text))
            text = []
        if block is not None:
            out.append(block)
    return out


def _render(blocks: Sequence[Block], table: Callable[[Table], str], other: Callable[[Html], str],
            text: Callable[[str], str]) -> list[str]:
    return [table(b) if isinstance(b, Table) else other(b) if isinstance(b, Html) else text(b)
            for b in _split_text(blocks)]


def render_markdown(blocks: Sequence[Block], level: int = 2) -> str:
    """The blocks as one Markdown document (`level`: heading level of table titles)."""
    parts = _render(blocks, lambda t: md_table(t, level), lambda h: h.markdown, str)
    return "\n".join(parts).rstrip() + "\n"


# --- HTML --------------------------------------------------------------------------------


def _html_cell(text: str) -> str:
    if text.startswith("**") and text.endswith("**") and len(text) > 4:
        return f"<b>{html.escape(text[2:-2])}</b>"
    return html.escape(text)


def _html_header(text: str) -> str:
    # Identifiers such as no_target_acc may break after an underscore in a narrow window.
    return html.escape(text).replace("_", "_<wbr>")


def html_table(table: Table, level: int = 2) -> str:
    """The table as HTML inside a box that scrolls sideways when the window is too narrow."""
    out = [f"<h{level}>{html.escape(table.title)}</h{level}>"] if table.title else []
    if table.note:
        out.append(f"<p class='note'>{html.escape(table.note)}</p>")
    text = [not n for n in _numeric_columns(table)]
    cls = [" class='txt'" if t else "" for t in text]

    def render(rows: list[list[str]]) -> str:
        lines = ["<div class='scroll'><table>"]
        if table.groups:
            groups = "".join(f"<th colspan='{s}' class='group'>{html.escape(g)}</th>" for g, s in table.groups)
            lines.append(f"<tr>{groups}</tr>")
        lines.append("<tr>" + "".join(f"<th{cls[c]}>{_html_header(h)}</th>" for c, h in enumerate(table.headers))
                     + "</tr>")
        for i, row in enumerate(rows):
            # A line between blocks of rows that share their first cell (subset tables).
            new_block = i > 0 and len(row) > 1 and text[0] and text[1] and row[0] != rows[i - 1][0]
            block = " class='block'" if new_block else ""
            lines.append(f"<tr{block}>" + "".join(f"<td{cls[c] if c < len(cls) else ''}>{_html_cell(v)}</td>"
                                                 for c, v in enumerate(row)) + "</tr>")
        lines.append("</table></div>")
        return "\n".join(lines)

    shown, hidden = _visible_rows(table)
    out.append(render(shown))
    if hidden:
        out.append(f"<details><summary>{html.escape(_fold_label(table, len(hidden)))}</summary>\n"
                   f"{render(hidden)}\n</details>")
    return "\n".join(out)


def render_html(blocks: Sequence[Block], title: str, level: int = 2) -> str:
    """The blocks as one HTML page; Markdown text goes through markdown-it (inline HTML allowed)."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": True})
    body = _render(blocks, lambda t: html_table(t, level), lambda h: h.html, md.render)
    return (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; color: #1d1d1f;
       max-width: 1120px; margin: 2em auto; padding: 0 1.5em; line-height: 1.45; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; }
h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #e5e5e5; padding-bottom: 0.3em; }
h3 { font-size: 1.05em; margin: 1.4em 0 0.5em; }
h4 { font-size: 0.95em; margin: 1.1em 0 0.4em; }
p.note, p.sub { color: #666; font-size: 0.9em; margin: 0.3em 0 0.8em; }
div.scroll { overflow-x: auto; max-width: 100%; margin: 0.5em 0 1em; }
table { border-collapse: collapse; font-size: 0.9em; }
th, td { padding: 5px 12px; border-bottom: 1px solid #eee; text-align: right; white-space: nowrap; }
th { white-space: normal; vertical-align: bottom; min-width: 3.5em; }  /* headers wrap, numbers do not */
th { background: #f6f7f9; font-weight: 600; }
th.group { text-align: center; border-left: 2px solid #fff; }
td.txt, th.txt { text-align: left; }
tr.block td { border-top: 1px solid #c9ced6; }
tr:hover td { background: #fafbff; }
details { margin: 0 0 1em; } details summary { cursor: pointer; color: #0b57d0; font-size: 0.9em; }
img { max-width: 100%; height: auto; }
img.plot { border: 1px solid #eee; }
pre { background: #f6f7f9; padding: 8px; overflow-x: auto; font-size: 0.85em; }
code { font-size: 0.9em; overflow-wrap: anywhere; }
.banner { background: #fff4d6; border: 1px solid #f0c36d; border-radius: 6px; padding: 10px 14px; margin: 1em 0; }
.example { display: flex; flex-wrap: wrap; gap: 14px; align-items: flex-start; margin: 0 0 14px; padding: 10px;
           border: 1px solid #eee; border-radius: 8px; background: #fcfcfd; }
.example .text { width: 240px; font-size: 0.9em; }
.example .text q { font-weight: 600; }
.panel { text-align: center; font-size: 0.8em; color: #444; }
.panel img { display: block; width: 180px; border-radius: 4px; margin-bottom: 3px; }
.cards { display: grid; grid-template-columns: repeat(auto-fill, minmax(170px, 1fr)); gap: 12px; margin: 0.5em 0 1em; }
.card { border: 1px solid #eee; border-radius: 8px; background: #fcfcfd; padding: 8px; font-size: 0.85em; }
.card img { display: block; width: 100%; border-radius: 4px; margin-bottom: 4px; }
.card q { font-weight: 600; }
.ok { color: #1a8f3c; font-weight: 600; } .bad { color: #c62828; font-weight: 600; }
.legend span { display: inline-block; width: 12px; height: 12px; vertical-align: middle; margin: 0 4px 0 10px; }
@media (max-width: 900px) { body { padding: 0 0.8em; } table { font-size: 0.85em; } th, td { padding: 4px 5px; } }
"""
