"""Result tables of ramp_lite that other reports reuse (no simulator imports here)."""

from __future__ import annotations

from typing import Sequence

LEVELS = ("L1", "L2", "L3", "L4")


def pct(x: float | None) -> str:
    """A rate as a percentage with one decimal ('-' for none)."""
    return "-" if x is None else f"{100 * x:.1f}"


def level_table(rows: Sequence[tuple[str, str, str, dict]]) -> str:
    """The layout of the paper's Table 1: one row per (perceptor, planner, instructions, a variant's
    summary from `ramp_lite.runner.summarize`), success % per level L1..L4 and the average over the
    levels, with the episode count in each cell."""
    levels = [lv for lv in LEVELS if any(lv in s.get("levels", {}) for *_, s in rows)]
    lines = ["| perceptor | planner | instructions | " + " | ".join(levels) + " | avg |",
             "|---|---|---|" + "---:|" * (len(levels) + 1)]
    for perceptor, planner, variant, s in rows:
        cells = [f"{pct(s['levels'][lv]['average'])} (n={s['levels'][lv]['episodes']})" if lv in s["levels"] else "-"
                 for lv in levels]
        lines.append(f"| {perceptor} | {planner} | {variant} | " + " | ".join(cells)
                     + f" | **{pct(s['level_average'])}** |")
    return "\n".join(lines) + "\n"
